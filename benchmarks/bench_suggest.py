"""Suggestion benchmark: quality and calibration of the suggested pane planes, clicks saved,
``planes`` against ``robust``, and the time per sample.

Run:  .venv/bin/python benchmarks/bench_suggest.py                 (~5-7 min on 2 cores)
      .venv/bin/python benchmarks/bench_suggest.py --samples 4 --big-samples 1   (quick)
      .venv/bin/python benchmarks/bench_suggest.py --seed-offset 50000 --big-samples 0
                                           (the tuning split: disjoint seeds, never reported)

Suites (glassrecon_core.synthetic, 640x480, typical prior, fixed seeds): small, medium
and large panes; see-through, no-return and mixed glass; several panes (3-5); angled
panes (samples with a pane turned >= 30 degrees from the line of sight; only those panes
count); panes cut by the image border (a sample cropped through its largest pane; only
the cut panes count); the prior seeing through a pane (SceneConfig.prior_see_through); and the layouts
buildings have (SceneConfig.layout, glassrecon_core.synthetic.layouts): multi-pane windows
and curtain walls (panes sharing mullions), partitions in a row, two panes meeting at a
corner, doors with a push bar or handle, and panes cut by the image border (border_cut).
Every pane of a generated sample is annotatable (the generator clicks each on >= 3 sides
of its frame, with valid sensor depth, or draws the sample again); in the crop suite a cut
pane can lose more than the cut side (2 of its 8 default samples: the frame left in view is
hidden by a cabinet, or seen on one side), so not all of its panes are annotatable.

Reliability table (all suites pooled): panes per confidence bin and the share of them
within 1 %, with the two aims of issue 22: >= 98 % of the confident panes within 1 %, and
>= 85 % of the panes within 1 % confident. Thresholds are tuned on ``--seed-offset 50000``
(a disjoint seed range), never on the default seeds reported.

Per pane: the suggestion (glassrecon_core.suggest.suggest_sample) is turned into ground
truth by the existing pipeline (groundtruth.build_ground_truth on the suggested points,
as if an annotator accepted them) and compared with the exact pane depth (the generator's
ray-plane GT on the pane): "within 1 %" = AbsRel <= 0.01 over the pane. Reported per
suite: panes, share within 1 %, median plane angle error (degrees, suggested vs true
normal), share confident (confidence >= 0.8), calibration (of the confident ones, the
share within 1 %; aim >= 95 %), of those NOT within 1 % the share flagged low (< 0.8),
and clicks saved: the share of panes an annotator could accept unchanged (within 1 %) and
the generator's clicks per pane that this saves.

Per sample: AbsRel over the image and over glass of ``robust`` and ``planes`` (depth
prior, blind robust fit as published; ``planes`` uses the glass mask), and the number of
samples where planes is worse than robust by more than 1e-4 AbsRel.

Time: suggest_sample per sample at 640x480 (the suites) and 1280x1024 (--big-samples),
wall-clock median, and the web service's POST /api/samples/{stem}/suggest path
(app.services.suggest, decoding the sample from disk, uncached and cached) at 1280x1024.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import MASK_NOTE, method_label
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.camera import Intrinsics
from glassrecon_core.evaluation.pipeline import evaluate_method
from glassrecon_core.groundtruth import build_ground_truth
from glassrecon_core.io.dataset import Sample, write_sample
from glassrecon_core.suggest import SampleSuggestions, suggest_sample
from glassrecon_core.synthetic import Pane, SceneConfig, SyntheticSample, generate_sample

SUITES: dict[str, dict[str, Any]] = {
    "small panes": dict(coverage="small"),
    "medium panes": dict(coverage="medium"),
    "large panes": dict(coverage="large"),
    "see-through glass": dict(failure="see_through"),
    "no-return glass": dict(failure="no_return"),
    "mixed glass": dict(failure="mixed"),
    "several panes (3-5)": dict(n_panes=(3, 5), coverage="medium"),
    "angled panes (>= 30 deg)": dict(n_panes=(1, 3)),
    "cut by the image border": dict(n_panes=(1, 2), coverage="medium"),
    "prior sees through a pane": dict(prior_see_through=True),
    "multi-pane window (shared mullions)": dict(layout="multi_pane"),
    "curtain wall": dict(layout="curtain_wall"),
    "partitions in a row": dict(layout="partition_row"),
    "two panes at a corner": dict(layout="corner"),
    "door with push bar / handle": dict(layout="door_bar"),
    "pane cut by the border (layout)": dict(layout="border_cut"),
}
#: Confidence bins of the reliability table (lower edges; the last bin is closed).
BINS: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 1.0)
ANGLED_DEG = 30.0


@dataclass
class Case:
    """One evaluated sample: the synthetic sample (maybe cropped), which panes count."""

    s: SyntheticSample
    panes: tuple[Pane, ...]
    seed: int = -1


@dataclass
class SuiteResult:
    within: list[bool] = field(default_factory=list)
    angle: list[float] = field(default_factory=list)
    conf: list[float] = field(default_factory=list)
    clicks: list[int] = field(default_factory=list)
    robust: list[tuple[float, float]] = field(default_factory=list)  # (all, glass) AbsRel
    planes: list[tuple[float, float]] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)  # one line per pane (--verbose)


def pane_angle_deg(p: Pane) -> float:
    """Angle between the pane's normal and the line of sight to its centre, degrees."""
    c = p.corners_m.mean(axis=0)
    return math.degrees(math.acos(min(1.0, abs(float(p.normal @ c)) / float(np.linalg.norm(c)))))


def crop(s: SyntheticSample, x0: int) -> SyntheticSample:
    """The sample with columns < x0 removed (intrinsics shifted; annotation kept only for
    panes still fully inside is not needed here: dropped)."""
    smp = s.sample
    i = smp.intrinsics
    intr = Intrinsics(fx=i.fx, fy=i.fy, cx=i.cx - x0, cy=i.cy, width=i.width - x0,
                      height=i.height, depth_scale=i.depth_scale)
    gt = None if smp.gt_depth_m is None else smp.gt_depth_m[:, x0:].copy()
    new = Sample(stem=smp.stem, rgb=smp.rgb[:, x0:].copy(), depth_m=smp.depth_m[:, x0:].copy(),
                 mask=smp.mask[:, x0:].copy(), intrinsics=intr, depth_scale=smp.depth_scale,
                 annotation=None, gt_depth_m=gt)
    return dataclasses.replace(s, sample=new, prior_depth=s.prior_depth[:, x0:].copy(),
                               prior_disparity=s.prior_disparity[:, x0:].copy())


def make_cases(name: str, kw: dict[str, Any], n: int, base_seed: int) -> list[Case]:
    cfg = SceneConfig(**kw)
    cases: list[Case] = []
    seed = base_seed
    while len(cases) < n and seed < base_seed + 6 * n + 10:
        s = generate_sample(seed, config=cfg)
        seed += 1
        if name.startswith("angled"):
            panes = tuple(p for p in s.panes if pane_angle_deg(p) >= ANGLED_DEG)
            if panes:
                cases.append(Case(s, panes, seed - 1))
        elif name.startswith("cut"):
            big = max(s.panes, key=lambda p: int((s.sample.mask == p.mask_id).sum()))
            us = np.nonzero(s.sample.mask == big.mask_id)[1]
            x0 = int(np.median(us))
            if s.sample.mask.shape[1] - x0 < 160:
                continue
            c = crop(s, x0)
            cut = tuple(p for p in c.panes if (c.sample.mask[:, 0] == p.mask_id).any())
            if cut:
                cases.append(Case(c, cut, seed - 1))
        else:
            cases.append(Case(s, s.panes, seed - 1))
    return cases


def pane_absrel(gt: np.ndarray, exact: np.ndarray, region: np.ndarray) -> float:
    ok = region & (exact > 0)
    if not ok.any():
        return float("nan")
    g, e = gt[ok], exact[ok]
    if not (g > 0).all():
        return float("inf")  # part of the pane gets no depth: not acceptable
    return float(np.mean(np.abs(g - e) / e))


def run_case(case: Case, res: SuiteResult) -> None:
    s, smp = case.s, case.s.sample
    assert smp.gt_depth_m is not None
    t0, c0 = time.perf_counter(), time.process_time()
    sug = suggest_sample(smp.depth_m, smp.mask, smp.intrinsics)
    res.seconds.append(time.perf_counter() - t0)
    res.cpu.append(time.process_time() - c0)
    built = build_ground_truth(smp.depth_m, smp.mask, smp.intrinsics, sug.annotation())
    clicks = ({i.mask_id: i.points.shape[0] for i in s.sample.annotation.instances}
              if s.sample.annotation is not None else {})
    for pane in case.panes:
        sg = sug.for_mask(pane.mask_id)
        region = smp.mask == pane.mask_id
        ab = pane_absrel(built.gt_depth_m, smp.gt_depth_m, region)
        if not math.isfinite(ab) and math.isnan(ab):
            continue  # the pane has no pixel with exact depth (not in view)
        res.within.append(bool(sg is not None and sg.ok and ab <= 0.01))
        res.conf.append(0.0 if sg is None else sg.confidence)
        if sg is not None and sg.plane is not None:
            res.angle.append(math.degrees(math.acos(min(1.0, abs(float(sg.plane.normal @ pane.normal))))))
        else:
            res.angle.append(float("inf"))
        res.clicks.append(clicks.get(pane.mask_id, 6))
        res.notes.append(
            f"seed {case.seed} pane {pane.mask_id} ({pane.kind}): AbsRel {ab:.4f} confidence "
            f"{res.conf[-1]:.2f} " + ("" if sg is None else ", ".join(w.code for w in sg.warnings)))
    _compare_methods(s, sug, res)


def _compare_methods(s: SyntheticSample, sug: SampleSuggestions, res: SuiteResult) -> None:
    smp = s.sample
    out = {}
    for m in ("robust", "planes"):
        _, r = evaluate_method(s.prior_depth, smp.depth_m, smp.gt_depth_m, smp.mask,
                               AlignRequest(m, space="depth", seed=0),  # type: ignore[arg-type]
                               space="depth", stem=smp.stem, intrinsics=smp.intrinsics)
        out[m] = (r.all_m.absrel, r.glass.absrel)
    res.robust.append(out["robust"])
    res.planes.append(out["planes"])


def _pct(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{100 * x:.0f} %"


def _share(xs: list[bool]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def summary_row(name: str, r: SuiteResult) -> dict[str, Any]:
    conf = np.array(r.conf)
    within = np.array(r.within, dtype=bool)
    confident = conf >= tol.SUGGEST_CONFIDENT
    ang = [a for a in r.angle if math.isfinite(a)]
    rob = np.array(r.robust)
    pla = np.array(r.planes)
    worse = int(np.sum(pla[:, 0] > rob[:, 0] + 1e-4)) if rob.size else 0
    return {
        "suite": name, "samples": len(r.robust), "panes": len(r.within),
        "within": _share(list(within)),
        "angle": statistics.median(ang) if ang else float("nan"),
        "confident": _share(list(confident)),
        "calibration": _share(list(within[confident])),
        "flagged": _share(list(~confident[~within])),
        "accept": _share(list(within)),
        "clicks_saved": float(np.mean(np.where(within, r.clicks, 0))) if r.clicks else float("nan"),
        "robust_all": float(np.nanmean(rob[:, 0])), "planes_all": float(np.nanmean(pla[:, 0])),
        "robust_glass": float(np.nanmean(rob[:, 1])), "planes_glass": float(np.nanmean(pla[:, 1])),
        "worse": worse, "n_conf": int(confident.sum()), "n_not_within": int((~within).sum()),
    }


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| suite | samples | panes | within 1 % | median angle err | confident (>= 0.8) "
            "| calibration: confident within 1 % | not within 1 %: flagged low "
            "| accept unchanged | clicks saved / pane "
            f"| robust AbsRel all / glass | {method_label('planes')} AbsRel all / glass "
            "| planes worse (samples) |")
    lines = [head, "|---|" + "---:|" * 12]
    for r in rows:
        lines.append(
            f"| {r['suite']} | {r['samples']} | {r['panes']} | {_pct(r['within'])} | "
            f"{r['angle']:.2f}° | {_pct(r['confident'])} | {_pct(r['calibration'])} "
            f"(n={r['n_conf']}) | {_pct(r['flagged'])} (n={r['n_not_within']}) | "
            f"{_pct(r['accept'])} | {r['clicks_saved']:.1f} | "
            f"{r['robust_all']:.4f} / {r['robust_glass']:.4f} | "
            f"{r['planes_all']:.4f} / {r['planes_glass']:.4f} | {r['worse']} |")
    return "\n".join(lines)


def reliability(r: SuiteResult) -> str:
    """The reliability table: confidence bins against the share within 1 %."""
    conf = np.array(r.conf)
    within = np.array(r.within, dtype=bool)
    lines = ["| confidence | panes | within 1 % |", "|---|---:|---:|"]
    for i, lo in enumerate(BINS[:-1]):
        hi = BINS[i + 1]
        sel = (conf >= lo) & ((conf < hi) if hi < 1.0 else (conf <= hi))
        lines.append(f"| {lo:.1f} - {hi:.1f}{']' if hi >= 1.0 else ')'} | {int(sel.sum())} | "
                     f"{_pct(_share(list(within[sel])))} |")
    confident = conf >= tol.SUGGEST_CONFIDENT
    n_c, n_w = int(confident.sum()), int(within.sum())
    lines.append("")
    lines.append(f"confident (>= {tol.SUGGEST_CONFIDENT}) panes within 1 %: "
                 f"{int((within & confident).sum())} of {n_c} ({_pct(_share(list(within[confident])))}; "
                 f"aim >= 98 %); panes within 1 % that are confident: {int((within & confident).sum())} "
                 f"of {n_w} ({_pct(_share(list(confident[within])))}; aim >= 85 %); "
                 f"panes within 1 %: {n_w} of {within.size} ({_pct(_share(list(within)))})")
    return "\n".join(lines)


def time_big(n: int, repeats: int) -> tuple[list[float], list[float], list[float], list[float]]:
    """suggest_sample at 1280x1024 (wall and CPU seconds, median of ``repeats`` per
    sample), and the service path (load from disk + suggest, uncached; then cached)."""
    cfg = SceneConfig(width=1280, height=1024)
    core, core_cpu, service_cold, service_hot = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        stems = []
        for i in range(n):
            s = generate_sample(9000 + i, config=cfg, stem=f"big_{i}")
            smp = s.sample
            ts, cs = [], []
            for _ in range(repeats):
                t, c = time.perf_counter(), time.process_time()
                suggest_sample(smp.depth_m, smp.mask, smp.intrinsics)
                ts.append(time.perf_counter() - t)
                cs.append(time.process_time() - c)
            core.append(statistics.median(ts))
            core_cpu.append(statistics.median(cs))
            write_sample(root, dataclasses.replace(smp, annotation=None, gt_depth_m=None))
            stems.append(smp.stem)
        try:
            from app.services.samples import SampleStore
            from app.services.suggest import SuggestService
        except ImportError:  # the app layer is not there: core timings only
            return core, core_cpu, service_cold, service_hot
        for stem in stems:
            svc = SuggestService(SampleStore(root), root / ".glassrecon")
            t = time.perf_counter()
            svc.suggest(stem)
            service_cold.append(time.perf_counter() - t)
            t = time.perf_counter()
            svc.suggest(stem)
            service_hot.append(time.perf_counter() - t)
    return core, core_cpu, service_cold, service_hot


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=8, help="samples per suite (default 8)")
    ap.add_argument("--big-samples", type=int, default=3, help="1280x1024 samples timed (default 3)")
    ap.add_argument("--repeats", type=int, default=3, help="timing repeats at 1280x1024 (default 3)")
    ap.add_argument("--suites", nargs="*", help="only these suites (names as printed)")
    ap.add_argument("--seed-offset", type=int, default=0,
                    help="added to every suite's seeds (50000: the tuning split; default 0, reported)")
    ap.add_argument("--verbose", action="store_true", help="one line per pane")
    args = ap.parse_args()

    t_all = time.perf_counter()
    rows = []
    pooled = SuiteResult()
    for k, (name, kw) in enumerate(SUITES.items()):
        if args.suites and name not in args.suites:
            continue
        res = SuiteResult()
        for case in make_cases(name, kw, args.samples, 1000 * (k + 1) + args.seed_offset):
            run_case(case, res)
        rows.append(summary_row(name, res))
        for f in dataclasses.fields(SuiteResult):
            getattr(pooled, f.name).extend(getattr(res, f.name))
        print(f"  {name}: {len(res.robust)} samples, {len(res.within)} panes", flush=True)
        if args.verbose:
            for line in res.notes:
                print(f"    {line}", flush=True)
    rows.append(summary_row("**all suites**", pooled))
    print()
    print(table(rows))
    print()
    print(reliability(pooled))
    print()
    print(f"{MASK_NOTE}. Within 1 %: AbsRel <= 0.01 over the pane between the GT the suggested "
          "points give (groundtruth.build_ground_truth) and the exact pane depth. Confidence "
          f"threshold {tol.SUGGEST_CONFIDENT}. AbsRel of the depth prior aligned by robust (blind) "
          "and by planes, averaged over samples.")
    t640 = pooled.seconds
    print()
    print(f"suggest_sample at 640x480: median {1000 * statistics.median(t640):.0f} ms wall, "
          f"{1000 * statistics.median(pooled.cpu):.0f} ms CPU per sample "
          f"(max {1000 * max(t640):.0f} ms wall, n={len(t640)})")
    if args.big_samples > 0:
        core, core_cpu, cold, hot = time_big(args.big_samples, args.repeats)
        print(f"suggest_sample at 1280x1024: median {1000 * statistics.median(core):.0f} ms wall, "
              f"{1000 * statistics.median(core_cpu):.0f} ms CPU per sample "
              f"(max {1000 * max(core):.0f} ms wall, n={len(core)})")
        if cold:
            print(f"service (POST /api/samples/{{stem}}/suggest path) at 1280x1024: uncached median "
                  f"{1000 * statistics.median(cold):.0f} ms (max {1000 * max(cold):.0f} ms, decoding the "
                  f"sample included), cached median {1000 * statistics.median(hot):.1f} ms")
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
