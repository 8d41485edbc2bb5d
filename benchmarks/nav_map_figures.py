"""Issue 24's map figures, before and after: one walk mapped four ways with the real commands.

    python benchmarks/bench_temporal.py --seed 0 --keep DIR/walk    # the walk and its corrections
    python benchmarks/nav_map_figures.py DIR

``DIR/walk`` is the 80-frame 320x240 synth-seq walk with 8 failing priors that
``bench_temporal --keep`` leaves, with ``DIR/walk_out_robust_alone`` (``correct``) and
``DIR/walk_out_robust_causal`` (``correct --temporal``) beside it. Each is mapped with
``glassrecon map`` (voxel 0.04 m, grid 0.05 m, the lobby's extent) and planned with
``glassrecon plan --scene`` (radius 0.2 m, unknown blocked): raw depth; corrected without
its uncertainty (``--uncertainty none``); corrected with it; corrected ``--temporal`` with
its own. Prints a markdown table: the share of the true glass cells (door and partition)
occupied / free / unknown (of that, unknown because only uncertain depth saw it), the
same shares over all cells, the share of depth pixels over the uncertainty cut, the path
and whether it crosses the wall through the glass door.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from app.cli import main as cli
from glassrecon_core.nav.mapping import FREE, OCCUPIED, UNKNOWN, load_occupancy_map, read_uncertain_cells
from glassrecon_core.synthetic.lobby import load_layout

EXT = ["--extent", "-0.5", "-0.5", "7.0", "8.5", "--voxel", "0.04"]


def main() -> None:
    base = Path(sys.argv[1])
    root = base / "walk"
    alone, causal = str(base / "walk_out_robust_alone"), str(base / "walk_out_robust_causal")
    runs = [("raw", ["--depth", "raw"]),
            ("corrected (robust)",
             ["--depth", "corrected", "--corrected-dir", alone, "--uncertainty", "none"]),
            ("corrected + uncertainty", ["--depth", "corrected", "--corrected-dir", alone]),
            ("corrected --temporal + uncertainty", ["--depth", "corrected", "--corrected-dir", causal])]
    lay = load_layout(root)
    rows = []
    for i, (name, args) in enumerate(runs):
        out = root / "nav" / f"figure_{i}"
        assert cli(["map", str(root), *args, *EXT, "--out", str(out)]) == 0
        cli(["plan", str(out / "map.yaml"), "--scene", str(root / "nav_scene.json")])
        g = load_occupancy_map(out / "map.yaml")
        unc = read_uncertain_cells(out / "unknown_uncertain.png", shape=g.shape)
        unc = np.zeros(g.shape, bool) if unc is None else unc
        glass = np.zeros(g.shape, bool)
        for fp in lay.glass:
            glass |= g.polygon_cells(fp.polygon_xy)
        occ, free, unk = g.data == OCCUPIED, g.data == FREE, g.data == UNKNOWN
        u = json.loads((out / "map_info.json").read_text())["uncertainty"]
        over = u["pixels_over_cut"] / u["pixels"] if u["pixels"] else 0.0
        plan = json.loads((out / "path.json").read_text())
        path, door = "no path", "-"
        if plan["found"]:
            wp = np.array(plan["waypoints_xy"])
            k = int(np.argmax(wp[:, 1] > lay.wall_y))
            a, b = wp[k - 1], wp[k]
            x = a[0] + (b[0] - a[0]) * (lay.wall_y - a[1]) / (b[1] - a[1])
            xs = lay.glass[0].polygon_xy[:, 0]
            path, door = f"{plan['length_m']:.2f} m", "yes" if xs.min() <= x <= xs.max() else "no"
        rows.append(f"| {name} | {occ[glass].mean():.2f} | {free[glass].mean():.2f} | "
                    f"{unk[glass].mean():.2f} ({unc[glass].mean():.2f}) | {occ.mean():.3f} / "
                    f"{free.mean():.3f} / {unk.mean():.3f} ({unc.mean():.3f}) | {over:.0%} | "
                    f"{path} | {door} |")
    print("| map | glass occupied | glass free | glass unknown (of it uncertain) | all cells occupied / "
          "free / unknown (uncertain) | pixels over the cut | path | through the door |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
