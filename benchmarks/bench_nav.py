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
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from glassrecon_core.nav.mapping import FusedMap, occupancy_grid
from glassrecon_core.nav.planning import plan_path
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--sizes", default="160x120,320x240,640x480")
    ap.add_argument("--voxels", default="0.04,0.02")
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    voxels = [float(v) for v in args.voxels.split(",")]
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
