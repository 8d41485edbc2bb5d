"""Alignment benchmark: speed, peak memory and accuracy of global / local / robust.

Run:  .venv/bin/python benchmarks/bench_align.py            (defaults: ~2-3 min, 2 cores)
      .venv/bin/python benchmarks/bench_align.py --samples 24 --speed-samples 5 --big-samples 2

1. Speed (side by side, one process): the plain per-candidate loop of the published local
   RANSAC (``plain_local_loop``) against the vectorised ``local``, ``robust`` and
   ``global`` on fixed synthetic samples at 640x480 and 1280x1024. Per sample: the plain
   loop once, each method ``--repeats`` times (median); reported: median time per method
   and the median over samples of (plain time / method time). ``local`` must pick the same
   candidate as the plain loop (checked, reported).
2. Peak memory (tracemalloc, one call each) at both sizes, next to the size a
   (candidates x pixels) float64 score matrix would take.
3. Accuracy on fixed synthetic suites (glassrecon_core.synthetic, 640x480, typical prior):
   easy (small glass, no return), small glass (any failure), large see-through glass,
   large mixed (see-through + missing), several panes (3-5, medium coverage); both priors
   (depth-space and disparity-space). AbsRel / delta1 over the image and over glass, and
   these five suites pooled, split easy / hard by the sensor's AbsRel (<= 0.03 easy).
   Two more suites (tests/scenes.py ``make_wall_scene``, issue 12), not pooled: a
   fronto-parallel wall dominating the valid pixels around a no-return pane with a doorway
   behind (the degenerate trap), and a flat wall with a see-through window (a truly flat
   scene: a near-constant fit is right there).
4. Ratio to the oracle, per sample: method AbsRel / oracle AbsRel, the oracle being least
   squares of scale and shift against the ground truth over its valid pixels in the
   prior's space (the best affine alignment). Mean and WORST per suite, for global, local,
   robust with its range guard off (``range_guard=False``: the method before issue 12)
   and robust, side by side on the same samples.
5. ``--ablation``: variants of ``robust`` on the same suites at 320x240 (16 samples).
6. ``--breakdown``: a hand-made affine scene with a growing see-through pane (random
   or coherent background behind it), mean relative depth error per method.
7. ``planes`` where it matters (issue 22): the prior sees through one pane
   (``SceneConfig(prior_see_through=True)``: its depth there is that of what lies behind)
   on every generator layout (rooms, multi-pane windows, curtain walls, partitions in a
   row, corners, doors with push bars, panes cut by the image border), depth prior,
   640x480, ``--planes-samples`` each: glass AbsRel (against the generator's exact pane
   depth, independent of the sensor) of ``robust`` (blind, for reference) and ``planes``,
   mean and WORST sample, the image AbsRel, and the share of panes whose plane ``planes``
   used (confident suggestions). ``--skip-planes`` leaves it out;
   ``--skip-speed --skip-accuracy`` runs it alone (~2-3 min).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import Method, Space, align, plain_local_loop
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.evaluation.metrics import depth_metrics
from glassrecon_core.evaluation.pipeline import evaluate_arrays, evaluate_method
from glassrecon_core.evaluation.table import SampleResult, summarize
from glassrecon_core.suggest import suggest_sample
from glassrecon_core.synthetic import SceneConfig, generate_sample

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the regression scenes
from tests.scenes import make_wall_scene  # noqa: E402

METHODS: tuple[Method, ...] = ("global", "local", "robust")
SPACES: tuple[Space, ...] = ("depth", "disparity")
SUITES: dict[str, dict[str, Any]] = {
    "easy (small, no return)": dict(coverage="small", failure="no_return"),
    "small glass": dict(coverage="small"),
    "large see-through": dict(coverage="large", failure="see_through"),
    "large mixed": dict(coverage="large", failure="mixed"),
    "several panes (3-5)": dict(n_panes=(3, 5), coverage="medium"),
}
#: Issue 12 (tests/scenes.py make_wall_scene kinds); reported per suite, not pooled.
WALL_SUITES: dict[str, str] = {
    "wall + doorway (no-return pane)": "door",
    "flat wall, see-through window": "window",
}
ALL_SUITES: tuple[str, ...] = (*SUITES, *WALL_SUITES)


@dataclass
class Case:
    prior_depth: np.ndarray
    prior_disp: np.ndarray
    raw: np.ndarray
    gt: np.ndarray
    mask: np.ndarray


def make_case(seed: int, config: SceneConfig) -> Case:
    s = generate_sample(seed, config=config)
    assert s.sample.gt_depth_m is not None
    return Case(s.prior_depth, s.prior_disparity, s.sample.depth_m, s.sample.gt_depth_m,
                s.sample.mask)


def suite_case(name: str, k: int, i: int, seed: int, width: int, height: int) -> Case:
    """Sample ``i`` of suite ``name`` (index ``k`` in ALL_SUITES), seeded as before."""
    s = seed + 1000 * (k + 1) + i
    if name in SUITES:
        return make_case(s, SceneConfig(width=width, height=height, **SUITES[name]))
    w = make_wall_scene(s, kind=WALL_SUITES[name], width=width, height=height)
    return Case(w.prior_depth, w.prior_disparity, w.raw_m, w.gt_m, w.glass.astype(np.int32))


def timed(f: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def peak_mib(f: Callable[[], Any]) -> float:
    tracemalloc.start()
    tracemalloc.reset_peak()
    f()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def speed(args: argparse.Namespace) -> list[str]:
    lines = ["## Speed and memory (plain loop vs vectorised, same process, same draws)", "",
             "| size | samples | plain loop | local | robust | robust, no range guard | global | "
             "plain/local | plain/robust | guard cost (robust / unguarded) | local == plain | "
             "peak MiB plain / local / robust / global | C x N float64 matrix |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|"]
    sizes = [(640, 480, args.speed_samples)]
    if args.big_samples > 0:
        sizes.append((1280, 1024, args.big_samples))
    for w, h, n in sizes:
        cfg = SceneConfig(width=w, height=h, coverage="medium")
        t_m: dict[str, list[float]] = {m: [] for m in ("plain", *METHODS, "unguarded")}
        ratio: dict[str, list[float]] = {"local": [], "robust": [], "guard": []}
        same, peaks, n_cand = [], {m: 0.0 for m in ("plain", *METHODS)}, 0
        for i in range(n):
            c = make_case(args.seed + 500 + i, cfg)
            t_plain, ref = timed(partial(plain_local_loop, c.prior_depth, c.raw, seed=i), 1)
            t_m["plain"].append(t_plain)
            n_cand = max(n_cand, ref.diagnostics.n_candidates)
            for m in METHODS:
                t, a = timed(partial(align, c.prior_depth, c.raw, m, seed=i), args.repeats)
                t_m[m].append(t)
                if m in ratio:
                    ratio[m].append(t_plain / t)
                if m == "local":
                    same.append(a.diagnostics.chosen_candidate == ref.diagnostics.chosen_candidate
                                and (a.scale, a.shift) == (ref.scale, ref.shift))
                if m == "robust":  # the same call without the range guard, right after
                    tu, _ = timed(partial(align, c.prior_depth, c.raw, m, seed=i, range_guard=False),
                                  args.repeats)
                    t_m["unguarded"].append(tu)
                    ratio["guard"].append(t / tu)
            if i == 0:
                peaks["plain"] = peak_mib(partial(plain_local_loop, c.prior_depth, c.raw))
                for m in METHODS:
                    peaks[m] = peak_mib(partial(align, c.prior_depth, c.raw, m))
            print(f"  speed {w}x{h} sample {i + 1}/{n}: plain {t_plain:.2f} s", file=sys.stderr)
        med = {m: statistics.median(v) for m, v in t_m.items()}
        mat = n_cand * w * h * 8 / 2**20
        lines.append(
            f"| {w}x{h} | {n} | {med['plain'] * 1e3:.0f} ms | {med['local'] * 1e3:.1f} ms | "
            f"{med['robust'] * 1e3:.1f} ms | {med['unguarded'] * 1e3:.1f} ms | "
            f"{med['global'] * 1e3:.1f} ms | "
            f"{statistics.median(ratio['local']):.0f}x | {statistics.median(ratio['robust']):.0f}x | "
            f"{statistics.median(ratio['guard']):.2f} | "
            f"{'yes' if all(same) else 'NO'} ({sum(same)}/{len(same)}) | "
            f"{peaks['plain']:.0f} / {peaks['local']:.0f} / {peaks['robust']:.0f} / "
            f"{peaks['global']:.0f} | {mat:,.0f} MiB |")
    return lines


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3f}"


RATIO_COLUMNS: tuple[str, ...] = ("global", "local", "robust, no range guard (before)", "robust")


def accuracy(args: argparse.Namespace) -> list[str]:
    lines: list[str] = []
    pooled: dict[str, list[SampleResult]] = {"depth": [], "disparity": []}
    per_suite: dict[tuple[str, str], list[SampleResult]] = {}
    # (suite, space, column) -> per-sample AbsRel / oracle AbsRel
    ratios: dict[tuple[str, str, str], list[float]] = {}
    for k, name in enumerate(ALL_SUITES):
        for i in range(args.samples):
            c = suite_case(name, k, i, args.seed, args.width, args.height)
            for space, prior in zip(SPACES, (c.prior_depth, c.prior_disp), strict=True):
                r = evaluate_arrays(prior, c.raw, c.gt, c.mask, methods=METHODS, space=space,
                                    stem=f"{k}_{i}", seed=i)
                per_suite.setdefault((name, space), []).append(r)
                if name in SUITES:
                    pooled[space].append(r)
                oracle = depth_metrics(align(prior, c.gt, "global", space=space).depth, c.gt).absrel
                before = align(prior, c.raw, "robust", space=space, seed=i, range_guard=False)
                got = {m: r.methods[m].all_m.absrel for m in METHODS}
                got[RATIO_COLUMNS[2]] = depth_metrics(before.depth, c.gt).absrel
                for col in RATIO_COLUMNS:
                    ratios.setdefault((name, space, col), []).append(got[col] / oracle)
        print(f"  accuracy suite {name}: {args.samples} samples", file=sys.stderr)
    for space in ("depth", "disparity"):
        lines += ["", f"## Ratio to the oracle, {space}-space prior ({args.width}x{args.height}, "
                  f"{args.samples} samples per suite): mean / WORST per-sample AbsRel / oracle "
                  "AbsRel", "",
                  "| suite | " + " | ".join(RATIO_COLUMNS) + " |",
                  "|---|" + "---:|" * len(RATIO_COLUMNS)]
        for name in (*ALL_SUITES, "all suites"):
            cells = []
            for col in RATIO_COLUMNS:
                v = ([x for n_ in ALL_SUITES for x in ratios[(n_, space, col)]]
                     if name == "all suites" else ratios[(name, space, col)])
                cells.append(f"{statistics.mean(v):.2f} / **{max(v):.2f}**")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for space in ("depth", "disparity"):
        lines += ["", f"## Accuracy per suite, {space}-space prior "
                  f"({args.width}x{args.height}, {args.samples} samples per suite)", "",
                  "| suite | hard | " + " | ".join(f"{m} AbsRel / δ1 / glass AbsRel" for m in METHODS)
                  + " |", "|---|---:|" + "---|" * len(METHODS)]
        for name in ALL_SUITES:
            res = per_suite[(name, space)]
            s = summarize(res, METHODS)
            cells = [f"{_fmt(s.methods[m]['all'].absrel)} / {_fmt(s.methods[m]['all'].delta1)} / "
                     f"{_fmt(s.methods[m]['glass'].absrel)}" for m in METHODS]
            lines.append(f"| {name} | {s.n_hard}/{s.n_samples} | " + " | ".join(cells) + " |")
        s = summarize(pooled[space], METHODS)
        lines += ["", f"The first five suites pooled, {space}-space prior, split by the sensor's AbsRel "
                  f"(easy {s.n_easy}, hard {s.n_hard}):", "",
                  "| method | All AbsRel | All δ1 | Easy AbsRel | Easy δ1 | Hard AbsRel | Hard δ1 | "
                  "Glass AbsRel | Glass δ1 |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for m in METHODS:
            g = s.methods[m]
            lines.append(f"| {m} | " + " | ".join(
                f"{_fmt(getattr(g[k], f))}" for k in ("all", "easy", "hard", "glass")
                for f in ("absrel", "delta1")) + " |")
    return lines


ABLATION: dict[str, tuple[Method, dict[str, Any], bool]] = {
    "local (published)": ("local", {}, False),
    "**robust (ours)**": ("robust", {}, False),
    "symmetric truncation (front_weight=0, plain MSAC)": ("robust", {"front_weight": 0.0}, False),
    "no refit, no polish": ("robust", {"refine_iterations": 0, "polish_iterations": 0}, False),
    "polish = ls": ("robust", {"polish": "ls"}, False),
    "tau = 0.03": ("robust", {"inlier_threshold": 0.03}, False),
    "tau = 0.10": ("robust", {"inlier_threshold": 0.10}, False),
    "published draws (4x4 x 100 x 10)": ("robust", {"rows": 4, "cols": 4, "iterations": 100,
                                                    "sample_size": 10}, False),
    "no range guard (before issue 12)": ("robust", {"range_guard": False}, False),
    "range guard: collapse band 1 tau": ("robust", {"collapse_band": 1.0}, False),
    "range guard: collapse band 3 tau": ("robust", {"collapse_band": 3.0}, False),
    "range guard: collapse ratio 0.3": ("robust", {"collapse_ratio": 0.3}, False),
    "range guard: collapse ratio 1e9 (always compare with LS)": ("robust", {"collapse_ratio": 1e9},
                                                                 False),
    "range guard: collapse ratio 0 (LS only for a negative winner; floor)":
        ("robust", {"collapse_ratio": 0.0}, False),
    "range guard: floor 1e-3 instead of 1e-4": ("robust", {}, False),
    "oracle: global LS with the true glass mask removed": ("global", {}, True),
}
#: Ablation variants that change a tolerance (glassrecon_core.tolerances) for their runs.
ABLATION_TOL: dict[str, dict[str, float]] = {
    "range guard: floor 1e-3 instead of 1e-4": {"ALIGN_RANGE_MIN_RATIO": 1e-3},
}


@contextlib.contextmanager
def tolerances(overrides: dict[str, float]) -> Iterator[None]:
    """Temporarily set tolerances (align reads them at call time)."""
    old = {k: getattr(tol, k) for k in overrides}
    try:
        for k, v in overrides.items():
            setattr(tol, k, v)
        yield
    finally:
        for k, v in old.items():
            setattr(tol, k, v)


def ablation(args: argparse.Namespace) -> list[str]:
    n, w, h = args.ablation_samples, 320, 240
    cases = {name: [suite_case(name, k, i, args.seed, w, h) for i in range(n)]
             for k, name in enumerate(ALL_SUITES)}
    print(f"  ablation: {n} samples per suite generated", file=sys.stderr)
    lines: list[str] = []
    for space in SPACES:
        oracle = {name: [depth_metrics(align(c.prior_depth if space == "depth" else c.prior_disp,
                                             c.gt, "global", space=space).depth, c.gt).absrel
                         for c in cases[name]] for name in ALL_SUITES}
        head = "| variant | " + " | ".join(ALL_SUITES) + " |"
        rule = "|---|" + "---:|" * len(ALL_SUITES)
        means, worst = [head, rule], [head, rule]
        for vname, (method, opts, use_mask) in ABLATION.items():
            c_mean, c_worst = [], []
            for name in ALL_SUITES:
                ab = []
                for i, c in enumerate(cases[name]):
                    prior = c.prior_depth if space == "depth" else c.prior_disp
                    with tolerances(ABLATION_TOL.get(vname, {})):
                        a = align(prior, c.raw, method, space=space, seed=i,
                                  mask=c.mask if use_mask else None, **opts)
                    ab.append(depth_metrics(a.depth, c.gt).absrel)
                ratio = [x / o for x, o in zip(ab, oracle[name], strict=True)]
                c_mean.append(f"{statistics.mean(ab):.3f}")
                c_worst.append(f"{statistics.mean(ratio):.2f} / {max(ratio):.2f}")
            means.append(f"| {vname} | " + " | ".join(c_mean) + " |")
            worst.append(f"| {vname} | " + " | ".join(c_worst) + " |")
        lines += ["", f"## Ablation of robust, {space}-space prior ({w}x{h}, {n} samples per "
                  "suite, mean AbsRel over the image)", "", *means,
                  "", f"Same runs, mean / worst per-sample AbsRel / oracle AbsRel ({space}):", "",
                  *worst]
    return lines


def _affine_room(h: int, w: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    a = rng.uniform(0.5, 1.5, 4)
    return np.asarray(2.0 + a[0] * u + a[1] * v + 0.4 * np.sin(6 * a[2] * u) * np.cos(4 * a[3] * v))


def breakdown(args: argparse.Namespace) -> list[str]:
    h, w, s_true, t_true = 120, 160, 0.8, 0.3
    lines: list[str] = []
    for kind, fracs in (("0.5-3 m behind, random", (0.1, 0.3, 0.4, 0.6, 0.8)),
                        ("a wall 1.5 m behind the pane", (0.3, 0.5, 0.7, 0.8, 0.9))):
        lines += ["", f"| see-through fraction ({kind}) | " + " | ".join(METHODS) + " |",
                  "|---:|" + "---:|" * len(METHODS)]
        for frac in fracs:
            errs: dict[str, list[float]] = {m: [] for m in METHODS}
            for seed in range(5):
                rng = np.random.default_rng(seed)
                true = _affine_room(h, w, seed)
                prior = (true - t_true) / s_true
                raw = true * (1 + 0.003 * rng.standard_normal(true.shape))
                cols = slice(w - int(round(w * frac)), w)
                behind = (0.5 + 2.5 * rng.random(true.shape)) if kind.startswith("0.5") else 1.5
                raw[:, cols] = (true + behind)[:, cols]
                for m in METHODS:
                    a = align(prior, raw, m, seed=seed)
                    errs[m].append(float(np.mean(np.abs(a.depth - true) / true)))
            lines.append(f"| {frac:.0%} | " + " | ".join(f"{statistics.mean(v):.3f}"
                                                        for v in errs.values()) + " |")
    return ["", "## Breakdown (120x160 affine scene, exact prior, 0.3 % noise, 5 seeds; "
            "mean relative depth error)", *lines]


#: Layouts of the ``planes`` section (the prior sees through one pane in every sample).
PLANES_LAYOUTS: dict[str, str] = {
    "rooms (separate panes)": "rooms",
    "multi-pane window": "multi_pane",
    "curtain wall": "curtain_wall",
    "partitions in a row": "partition_row",
    "two panes at a corner": "corner",
    "door with push bar": "door_bar",
    "pane cut by the border": "border_cut",
}


def planes_section(args: argparse.Namespace) -> list[str]:
    """``planes`` against ``robust`` where the prior is wrong on the glass (docstring, 7)."""
    lines = ["## `planes` where the prior is wrong on the glass (prior sees through a pane)", "",
             f"640x480, depth prior, {args.planes_samples} samples per layout, seeds "
             f"{args.seed} + 7000 + 100 k + i; glass AbsRel against the exact pane depth "
             "(mean / **worst** sample); planes † uses the glass mask.", "",
             "| layout | samples | panes | planes used | robust glass AbsRel | planes † glass AbsRel "
             "| robust AbsRel | planes † AbsRel |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    pooled: dict[str, list[float]] = {"rg": [], "pg": [], "ra": [], "pa": []}
    n_used = n_panes = 0
    for k, (name, layout) in enumerate(PLANES_LAYOUTS.items()):
        cfg = SceneConfig(prior_see_through=True, layout=layout)  # type: ignore[arg-type]
        vals: dict[str, list[float]] = {"rg": [], "pg": [], "ra": [], "pa": []}
        used = panes = 0
        for i in range(args.planes_samples):
            s = generate_sample(args.seed + 7000 + 100 * k + i, config=cfg)
            smp = s.sample
            sug = suggest_sample(smp.depth_m, smp.mask, smp.intrinsics)
            panes += len(sug.instances)
            used += sum(g.plane is not None and g.confidence >= tol.SUGGEST_CONFIDENT
                        for g in sug.instances)
            for m, key in (("robust", "r"), ("planes", "p")):
                _, r = evaluate_method(s.prior_depth, smp.depth_m, smp.gt_depth_m, smp.mask,
                                       AlignRequest(m, space="depth", seed=0),  # type: ignore[arg-type]
                                       space="depth", stem=smp.stem, intrinsics=smp.intrinsics)
                vals[key + "g"].append(r.glass.absrel)
                vals[key + "a"].append(r.all_m.absrel)
        for key in vals:
            pooled[key] += vals[key]
        n_used += used
        n_panes += panes
        lines.append(_planes_row(name, args.planes_samples, panes, used, vals))
    lines.append(_planes_row("**all layouts**", len(pooled["rg"]), n_panes, n_used, pooled))
    return [*lines, ""]


def _planes_row(name: str, n: int, panes: int, used: int, v: dict[str, list[float]]) -> str:
    def mw(xs: list[float]) -> str:
        return f"{np.mean(xs):.3f} / **{np.max(xs):.3f}**"

    return (f"| {name} | {n} | {panes} | {100 * used / max(panes, 1):.0f} % | {mw(v['rg'])} | "
            f"{mw(v['pg'])} | {np.mean(v['ra']):.3f} | {np.mean(v['pa']):.3f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10, help="samples per accuracy suite (10)")
    ap.add_argument("--speed-samples", type=int, default=3, help="640x480 speed samples (3)")
    ap.add_argument("--big-samples", type=int, default=1, help="1280x1024 speed samples (1; 0 = skip)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per method (median, 5)")
    ap.add_argument("--width", type=int, default=640, help="accuracy image width (640)")
    ap.add_argument("--height", type=int, default=480, help="accuracy image height (480)")
    ap.add_argument("--seed", type=int, default=0, help="suite seed (0)")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--ablation", action="store_true", help="also the ablation of robust")
    ap.add_argument("--ablation-samples", type=int, default=16, help="per suite (16)")
    ap.add_argument("--breakdown", action="store_true", help="also the breakdown sweep")
    ap.add_argument("--skip-planes", action="store_true", help="leave out the planes section")
    ap.add_argument("--planes-samples", type=int, default=6, help="per layout in the planes section (6)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    cmd = " ".join(sys.argv[1:] if argv is None else argv)
    out = ["# bench_align", "", f"command: `python benchmarks/bench_align.py {cmd}`".rstrip(), ""]
    if not args.skip_speed:
        out += speed(args)
    if not args.skip_accuracy:
        out += accuracy(args)
    if args.ablation:
        out += ablation(args)
    if args.breakdown:
        out += breakdown(args)
    if not args.skip_planes:
        out += planes_section(args)
    out += ["", f"total {time.perf_counter() - t0:.0f} s"]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
