"""Navigation benchmark: per-frame cost of ``correct`` and ``map`` on a synthetic sequence.

    python benchmarks/bench_nav.py [--frames 24] [--sizes 160x120,320x240,640x480] [--voxels 0.04,0.02]

For each image size a glass-lobby sequence is generated (not timed) and then, in this one
process, side by side:

- correct: robust alignment of the synthetic-depth prior + writing the uint16 PNG, per
  frame (``correct_sequence``'s own per-frame timings);
- map: Open3D TSDF integration of one frame (``FusedMap.integrate``, raw and corrected
  depth), per frame;
- grid: the occupancy grid (free-space carving of every frame + surface binning), per
  frame of the sequence;
- plan: one shortest path on the corrected grid (radius 0.2 m).

Medians in ms per frame (plan: ms per plan). Also prints whether the result holds (raw
path through the glass door, corrected path not).

    python benchmarks/bench_nav.py --uncertainty [--failures 8] [--sizes 320x240] [--frames 80]

Issue 24, the map with per-pixel uncertainty: per size (first voxel), the corrected walk
is mapped three ways, side by side: ``corrected`` (robust, as above), ``see-through`` (in
the ``--failures`` frames with the most glass the corrected depth reads through the glass,
as a prior that sees through it gives; tests/synth_uncertainty.py, until ``correct
--temporal`` is merged), and ``see-through + sigma`` (the same depth with its uncertainty
maps: 0.5 m on those pixels, 1 % of depth elsewhere; the map's cut, 0.1 m). For each: the
glass footprint coverage (share of the true glass's cells that are occupied / free /
unknown-because-uncertain), the grid's unknown and unknown-because-uncertain cells, the
path and whether it crosses the door, and the TSDF integration time per frame.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.synth_uncertainty

from glassrecon_core.nav.mapping import FusedMap, occupancy_grid
from glassrecon_core.nav.planning import PlanningError, plan_path
from glassrecon_core.nav.sequence import correct_sequence, load_frame, load_sequence
from glassrecon_core.synthetic.lobby import SequenceConfig, load_layout, write_synthetic_sequence


def _median_ms(xs: list[float]) -> float:
    return statistics.median(xs) * 1e3


def run(size: tuple[int, int], frames: int, voxels: list[float], root: Path) -> list[dict[str, object]]:
    w, h = size
    seq_dir = root / f"seq_{w}x{h}"
    write_synthetic_sequence(seq_dir, frames=frames, seed=0, config=SequenceConfig(width=w, height=h))
    rep = correct_sequence(seq_dir, prior="synthetic-depth", method="robust")
    seq = load_sequence(seq_dir)
    lay = load_layout(seq_dir)
    loaded = {d: [load_frame(seq_dir, s, depth=d) for s in seq.stems] for d in ("raw", "corrected")}
    rows = []
    for vox in voxels:
        row: dict[str, object] = {"size": f"{w}x{h}", "voxel": vox, "correct": _median_ms(list(rep.seconds))}
        through = {}
        for depth in ("raw", "corrected"):
            fm = FusedMap(voxel_m=vox, max_depth_m=5.0)
            ts = []
            for f, t in zip(loaded[depth], seq.T_world_camera, strict=True):
                t0 = time.perf_counter()
                fm.integrate(f.depth_m, f.intrinsics, t, rgb=f.rgb)
                ts.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            grid = occupancy_grid(fm, resolution_m=0.05)
            t_grid = time.perf_counter() - t0
            t0 = time.perf_counter()
            plan = plan_path(grid, lay.start_xy, lay.goal_xy, radius_m=0.2)
            t_plan = time.perf_counter() - t0
            door = grid.polygon_cells(lay.glass[0].polygon_xy)
            through[depth] = plan.found and bool(door[plan.cells[:, 0], plan.cells[:, 1]].any())
            row[f"map_{depth}"] = _median_ms(ts)
            row[f"grid_{depth}"] = t_grid / len(ts) * 1e3
            row[f"plan_{depth}"] = t_plan * 1e3
            row[f"len_{depth}"] = plan.length_m if plan.found else float("nan")
        row["total_corrected"] = sum(float(row[k]) for k in ("correct", "map_corrected", "grid_corrected"))  # type: ignore[arg-type]
        row["ok"] = through["raw"] and not through["corrected"]
        rows.append(row)
    return rows


def run_uncertainty(size: tuple[int, int], frames: int, voxel: float, failures: int,
                    root: Path) -> list[dict[str, object]]:
    """The three maps of issue 24 (see the module docstring), one row each."""
    from glassrecon_core.io.dataset import load_sample
    from glassrecon_core.nav.mapping import read_uncertainty_file
    from tests.synth_uncertainty import UNCERTAINTY_DIR, write_see_through_uncertainty

    w, h = size
    base = root / f"unc_{w}x{h}"
    write_synthetic_sequence(base, frames=frames, seed=0, config=SequenceConfig(width=w, height=h))
    correct_sequence(base, prior="synthetic-depth", method="robust")
    seq = load_sequence(base)
    glass_px = {s: int((load_sample(base, s, require_mask=False).mask > 0).sum()) for s in seq.stems}
    worst = sorted(seq.stems, key=lambda s: -glass_px[s])[:failures]
    see = root / f"unc_{w}x{h}_see"
    shutil.copytree(base, see)
    failed = write_see_through_uncertainty(see, frames=worst)
    lay = load_layout(base)
    rows = []
    for name, folder, sigma in (("corrected", base, False), ("see-through", see, False),
                                ("see-through + sigma", see, True)):
        fm = FusedMap(voxel_m=voxel, max_depth_m=5.0)
        ts = []
        for stem, t in zip(seq.stems, seq.T_world_camera, strict=True):
            f = load_frame(folder, stem, depth="corrected")
            npy = folder / UNCERTAINTY_DIR / f"{stem}.npy"
            s = read_uncertainty_file(npy, shape=f.depth_m.shape) if sigma else None
            t0 = time.perf_counter()
            fm.integrate(f.depth_m, f.intrinsics, t, rgb=f.rgb, sigma_m=s)
            ts.append(time.perf_counter() - t0)
        grid = occupancy_grid(fm, resolution_m=0.05, extent_xy=(-0.5, -0.5, 7.0, 8.5))
        glass = np.zeros(grid.shape, dtype=bool)
        for fp in lay.glass:
            glass |= grid.polygon_cells(fp.polygon_xy)
        door = grid.polygon_cells(lay.glass[0].polygon_xy)
        unc = grid.uncertain if grid.uncertain is not None else np.zeros(grid.shape, dtype=bool)
        try:
            plan = plan_path(grid, lay.start_xy, lay.goal_xy, radius_m=0.2)
            found, cells, length = plan.found, plan.cells, plan.length_m
        except PlanningError:  # a short walk: the start or goal itself unknown
            found, cells, length = False, np.zeros((0, 2), dtype=np.int64), 0.0
        rows.append({
            "size": f"{w}x{h}", "map": name, "failures": len(failed) if folder == see else 0,
            "glass_occ": float(grid.occupied[glass].mean()), "glass_free": float(grid.free[glass].mean()),
            "glass_unc": float(unc[glass].mean()), "unknown": int(grid.unknown.sum()),
            "unknown_unc": int(unc.sum()), "len": length if found else float("nan"),
            "door": found and bool(door[cells[:, 0], cells[:, 1]].any()),
            "map_ms": _median_ms(ts), "map_ms_worst": max(ts) * 1e3})
    return rows


def main_uncertainty(args: argparse.Namespace, sizes: list[tuple[int, ...]], voxel: float) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for size in sizes:
            rows += run_uncertainty((size[0], size[1]), args.frames, voxel, args.failures, Path(tmp))
    print(f"{args.frames} frames per sequence, voxel {voxel:g} m, grid 0.05 m, cut 0.1 m; glass: the true "
          "door and partition cells (occupied / free / unknown-because-uncertain share); map: TSDF ms per "
          "frame, median (worst)")
    head = (f"{'size':>8} {'map':>20} {'see-thr':>7} {'glass occ':>9} {'free':>5} {'unc':>5} {'unknown':>8} "
            f"{'unk unc':>7} {'path':>7} {'door?':>5} {'map ms':>13}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['size']:>8} {r['map']:>20} {r['failures']:>7} {r['glass_occ']:>9.2f} "
              f"{r['glass_free']:>5.2f} {r['glass_unc']:>5.2f} {r['unknown']:>8} {r['unknown_unc']:>7} "
              f"{r['len']:>6.2f}m "
              f"{'yes' if r['door'] else 'no':>5} {r['map_ms']:>6.1f} ({r['map_ms_worst']:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--sizes", default="160x120,320x240,640x480")
    ap.add_argument("--voxels", default="0.04,0.02")
    ap.add_argument("--uncertainty", action="store_true", help="the issue-24 table instead (see above)")
    ap.add_argument("--failures", type=int, default=8, help="see-through frames (--uncertainty)")
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    voxels = [float(v) for v in args.voxels.split(",")]
    if args.uncertainty:
        main_uncertainty(args, sizes, voxels[0])
        return
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for size in sizes:
            rows += run((size[0], size[1]), args.frames, voxels, Path(tmp))
    print(f"{args.frames} frames per sequence; medians, ms per frame (plan: ms per plan); "
          "total = correct + map + grid with corrected depth")
    head = (f"{'size':>8} {'voxel':>6} {'correct':>8} {'map raw':>8} {'map cor':>8} {'grid':>6} "
            f"{'total':>7} {'plan':>6} {'path raw':>9} {'path cor':>9}  result")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['size']:>8} {r['voxel']:>6.2f} {r['correct']:>8.1f} {r['map_raw']:>8.1f} "
              f"{r['map_corrected']:>8.1f} {r['grid_corrected']:>6.1f} {r['total_corrected']:>7.1f} "
              f"{r['plan_corrected']:>6.1f} {r['len_raw']:>8.2f}m {r['len_corrected']:>8.2f}m  "
              f"{'raw through glass, corrected around' if r['ok'] else 'NOT SHOWN'}")


if __name__ == "__main__":
    main()
