"""Temporal correction benchmark: glass depth on frames whose prior sees through the glass.

    python benchmarks/bench_temporal.py [--frames 80] [--size 320x240] [--failures 8] [--seed 0]
                                        [--methods robust,planes] [--modes causal,both]
                                        [--repeats 1] [--keep DIR]

Builds a ``synth-seq`` walk (``--prior-failures``: the frames with the most glass in view get
a prior that reads the surface behind the pane) in a temp dir, then in this one process,
side by side, corrects it with each method with and without ``--temporal`` (``--modes``,
default causal; no glass mask given to the aligner; the temporal step reads the frames'
masks, off which their sensor is the judge). Per frame: glass AbsRel against the ground truth
(``evaluation_depths``, the pane's plane) over the glass pixels; mean and WORST over the
failing frames and over the clean frames (those with glass in view). Uncertainty: mean
sigma on see-through glass (glass pixels whose sensor depth reads behind the ground truth)
over mean sigma on clean surfaces (valid non-glass pixels). Map: the share of the glass
panes' length that the occupancy grid of each run's corrected depth blocks (Open3D TSDF,
voxel 0.04 m, grid 0.05 m; ``--no-map`` skips it). Speed: frames/s from the median
per-frame time of ``correct`` (load + align + write) and of ``correct --temporal`` on the
first ``--timed`` frames, the two alternated ``--repeats`` times (the load of a shared
machine drifts between runs).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.io.dataset import load_sample, read_depth_png
from glassrecon_core.nav.sequence import correct_sequence
from glassrecon_core.nav.uncertainty import read_uncertainty
from glassrecon_core.synthetic.lobby import SequenceConfig, write_synthetic_sequence

#: "made wrong": more than this far off the ground truth (relative) with the temporal step,
#: within it without.
WRONG_REL = 0.10


def _frame_stats(root: Path, out: Path, stems: list[str],
                 alone_ok: dict[str, np.ndarray] | None = None) -> dict[str, dict[str, float]]:
    """Per frame (stem -> row): glass AbsRel, uncertainty sums, non-glass AbsRel ("ng_absrel",
    over the valid non-glass pixels, a missing depth counted 1.0) and, given ``alone_ok``
    (stem -> (H, W) bool: non-glass pixels within WRONG_REL of the ground truth without the
    temporal step; filled in when it is an empty dict), the pixels made wrong ("ng_wrong",
    with "ng_px" the valid non-glass pixels)."""
    res: dict[str, dict[str, float]] = {}
    for stem in stems:
        s = load_sample(root, stem, require_mask=True)
        assert s.gt_depth_m is not None
        d = read_depth_png(out / f"{stem}.png", s.depth_scale)
        gt = s.gt_depth_m
        glass = (s.mask > 0) & (gt > 1e-6)
        sig = read_uncertainty(root, stem, out_dir=out, shape=s.shape)
        row: dict[str, float] = {"glass_px": float(glass.sum())}
        if glass.any():
            pred = d[glass]
            err = np.where(pred > 0, np.abs(gt[glass] - pred) / gt[glass], 1.0)
            row["absrel"] = float(err.mean())
            through = glass & (s.depth_m > gt * 1.1)
            if through.any():
                row["sig_through"] = float(sig[through].mean())
                row["n_through"] = float(through.sum())
        ng = (s.mask == 0) & (gt > 1e-6)
        if ng.any():
            err_ng = np.where(d > 0, np.abs(gt - d) / np.maximum(gt, 1e-6), 1.0)
            row["ng_absrel"] = float(err_ng[ng].mean())
            row["ng_px"] = float(ng.sum())
            ok = ng & (err_ng <= WRONG_REL)
            if alone_ok is not None and stem in alone_ok:
                row["ng_wrong"] = float((alone_ok[stem] & ng & ~ok).sum())
            elif alone_ok is not None:
                alone_ok[stem] = ok
        clean = (s.mask == 0) & (s.depth_m > 0) & (d > 0)
        if clean.any():
            row["sig_clean"] = float(sig[clean].mean())
            row["n_clean"] = float(clean.sum())
        res[stem] = row
    return res


def _glass_coverage(root: Path, out: Path | None, stems: list[str]) -> float:
    """Share of the glass panes' length (door and partition, 5 cm steps along them) that the
    occupancy grid of the fused depth (``out``'s corrected depth, None: the raw sensor
    depth) blocks: an occupied cell on the pane's footprint, one cell either side."""
    from glassrecon_core.nav.mapping import FusedMap, occupancy_grid
    from glassrecon_core.nav.sequence import load_frame, load_sequence
    from glassrecon_core.synthetic.lobby import load_layout

    lay = load_layout(root)
    seq = load_sequence(root)
    fused = FusedMap(voxel_m=0.04, max_depth_m=5.0)
    for stem, pose in zip(seq.stems, seq.T_world_camera, strict=True):
        f = load_frame(root, stem, depth="raw" if out is None else "corrected", corrected_dir=out)
        fused.integrate(f.depth_m, f.intrinsics, pose)
    b = lay.bounds_xy
    grid = occupancy_grid(fused, resolution_m=0.05,
                          extent_xy=(b[0] - 0.5, b[1] - 0.5, b[2] + 0.5, b[3] + 0.5))
    hit, n = 0, 0
    for g in lay.glass:
        x0, x1 = float(g.polygon_xy[:, 0].min()), float(g.polygon_xy[:, 0].max())
        y0, y1 = float(g.polygon_xy[:, 1].min()), float(g.polygon_xy[:, 1].max())
        for x in np.arange(x0 + 0.025, x1, 0.05):
            ys = np.arange(y0 - 0.05, y1 + 0.051, 0.025)
            r, c = grid.cell_of(np.full(ys.shape, x), ys)
            ok = (r >= 0) & (r < grid.shape[0]) & (c >= 0) & (c < grid.shape[1])
            n += 1
            hit += int(bool(grid.occupied[r[ok], c[ok]].any()))
    return hit / n if n else float("nan")


def _summary(stats: dict[str, dict[str, float]], failing: set[str]) -> dict[str, Any]:
    def agg(names: list[str]) -> tuple[float, float]:
        v = [stats[n]["absrel"] for n in names if "absrel" in stats[n]]
        return (float(np.mean(v)), float(np.max(v))) if v else (float("nan"), float("nan"))

    fail = [s for s in stats if s in failing]
    clean = [s for s in stats if s not in failing and "absrel" in stats[s]]
    thr = sum(r.get("sig_through", 0) * r.get("n_through", 0) for r in stats.values())
    n_thr = sum(r.get("n_through", 0) for r in stats.values())
    cl = sum(r.get("sig_clean", 0) * r.get("n_clean", 0) for r in stats.values())
    n_cl = sum(r.get("n_clean", 0) for r in stats.values())
    fm, fw = agg(fail)
    cm, cw = agg(clean)
    # uncertainty on the failing frames' glass alone (where the prior saw through)
    thr_f = sum(stats[s].get("sig_through", 0) * stats[s].get("n_through", 0) for s in fail)
    n_thr_f = sum(stats[s].get("n_through", 0) for s in fail)
    ng = [r["ng_absrel"] for r in stats.values() if "ng_absrel" in r]
    n_ng = sum(r.get("ng_px", 0) for r in stats.values())
    wrong = [(r["ng_wrong"] / r["ng_px"], s) for s, r in stats.items() if "ng_wrong" in r and r["ng_px"]]
    worst_ng = max(stats, key=lambda s: stats[s].get("ng_absrel", -1.0))
    return {"fail_mean": fm, "fail_worst": fw, "clean_mean": cm, "clean_worst": cw,
            "ng_mean": float(np.mean(ng)) if ng else float("nan"),
            "ng_worst": float(np.max(ng)) if ng else float("nan"), "ng_worst_frame": worst_ng,
            "made_wrong": (sum(r.get("ng_wrong", 0) for r in stats.values()) / n_ng
                           if wrong and n_ng else float("nan")),
            "made_wrong_worst": max(wrong)[0] if wrong else float("nan"),
            "made_wrong_frame": max(wrong)[1] if wrong and max(wrong)[0] > 0 else None,
            "unc_ratio": (thr / n_thr) / (cl / n_cl) if n_thr and n_cl else float("nan"),
            "unc_ratio_failing": (thr_f / n_thr_f) / (cl / n_cl) if n_thr_f and n_cl else float("nan"),
            "n_fail": len(fail), "n_clean": len(clean)}


def _pct(x: float) -> str:
    return "-" if x != x else f"{100 * x:.2f} %"


def _frame(stem: str | None) -> str:
    return f" ({stem})" if stem else ""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--failures", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="robust,planes")
    ap.add_argument("--repeats", type=int, default=3,
                    help="speed: runs of each configuration, alternated, on --timed frames (medians)")
    ap.add_argument("--timed", type=int, default=30, help="speed: the first N frames (default 30)")
    ap.add_argument("--keep", help="build the walk here (kept) instead of a temp dir")
    ap.add_argument("--no-map", action="store_true", help="skip the maps' glass coverage (needs Open3D)")
    ap.add_argument("--json", help="also write the rows as JSON here")
    ap.add_argument("--modes", default="causal", help="temporal modes beside the run alone: causal, both")
    a = ap.parse_args()
    modes = [m for m in a.modes.split(",") if m]
    w, h = (int(v) for v in a.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.keep) if a.keep else Path(tmp) / "walk"
        if not (root / "images").exists():
            write_synthetic_sequence(root, frames=a.frames, seed=a.seed,
                                     config=SequenceConfig(width=w, height=h, prior_failures=a.failures))
        info = json.loads((root / "priors" / "synthetic-depth" / "prior.json").read_text())
        failing = set(info.get("prior_failures") or info.get("extra", {}).get("prior_failures", []))
        stems = sorted(p.stem for p in (root / "images").iterdir())
        rows = []
        for method in a.methods.split(","):
            alone_ok: dict[str, np.ndarray] = {}  # filled by the run alone, read by the temporal one
            for temporal in (None, *modes):
                out = root.parent / f"{root.name}_out_{method}_{temporal or 'alone'}"
                rep = correct_sequence(root, prior="synthetic-depth", out_dir=out,
                                       request=AlignRequest(method=method, space="auto"),  # type: ignore[arg-type]
                                       temporal=temporal)  # type: ignore[arg-type]
                stats = _frame_stats(root, out, stems, alone_ok)
                row = {"method": method, "temporal": temporal or "-", **_summary(stats, failing),
                       "refit": sum(1 for f in rep.temporal if f["refit"]),
                       "replaced_frames": sum(1 for f in rep.temporal if f["pixels_replaced"]),
                       "map_glass": float("nan") if a.no_map else _glass_coverage(root, out, stems),
                       "worst_frame": max((s for s in stats if s in failing and "absrel" in stats[s]),
                                          key=lambda s: stats[s]["absrel"], default=None)}
                rows.append(row)
        # speed: both configurations alternated (the machine's load drifts), per-frame medians
        for method in a.methods.split(","):
            secs: dict[str, list[float]] = {"-": [], **{m: [] for m in modes}}
            for _ in range(a.repeats):
                for temporal in (None, *modes):
                    rep = correct_sequence(root, prior="synthetic-depth", stems=stems[:a.timed],
                                           out_dir=root.parent / f"{root.name}_timing",
                                           request=AlignRequest(method=method, space="auto"),  # type: ignore[arg-type]
                                           temporal=temporal)  # type: ignore[arg-type]
                    secs[temporal or "-"] += list(rep.seconds)
            for r in rows:
                if r["method"] == method:
                    r["fps"] = 1.0 / statistics.median(secs[r["temporal"]])
                    r["worst_ms"] = max(secs[r["temporal"]]) * 1e3
        print(f"walk: {a.frames} frames {w}x{h}, seed {a.seed}, prior failures {sorted(failing)}")  # noqa: T201
        if not a.no_map:
            print(f"map (voxel 0.04 m, grid 0.05 m): glass length blocked with raw depth "  # noqa: T201
                  f"{_glass_coverage(root, None, stems):.0%}")
        print("| method | temporal | failing glass AbsRel mean | worst | clean glass AbsRel mean | worst "  # noqa: T201
              "| uncertainty see-through / clean (all; failing frames) | frames/s (median) "
              "| slowest frame ms "
              "| re-fitted | frames w/ replaced px | map: glass length blocked "
              "| non-glass AbsRel mean | worst frame | non-glass made >10 % wrong: walk | worst frame |")
        print("| --- " * 16 + "|")  # noqa: T201
        for r in rows:
            print(f"| {r['method']} | {r['temporal']} | {r['fail_mean']:.3f} | {r['fail_worst']:.3f} "  # noqa: T201
                  f"| {r['clean_mean']:.3f} | {r['clean_worst']:.3f} | {r['unc_ratio']:.1f}x; "
                  f"{r['unc_ratio_failing']:.1f}x | {r['fps']:.1f} | {r['worst_ms']:.0f} | {r['refit']} "
                  f"| {r['replaced_frames']} | {r['map_glass']:.0%} | {r['ng_mean']:.3f} "
                  f"| {r['ng_worst']:.3f} ({r['ng_worst_frame']}) | {_pct(r['made_wrong'])} "
                  f"| {_pct(r['made_wrong_worst'])}{_frame(r['made_wrong_frame'])} |")
        base = {r["method"]: r["fps"] for r in rows if r["temporal"] == "-"}
        for r in rows:
            if r["temporal"] != "-":
                print(f"{r['method']}: temporal at {r['fps'] / base[r['method']]:.2f}x the frame rate "  # noqa: T201
                      f"of correct alone; worst failing frame {r['worst_frame']}")
        if a.json:
            Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
