"""Navigation commands: ``synth-seq`` (a synthetic glass-lobby sequence), ``correct``
(corrected depth per frame), ``map`` (TSDF map, PLY and a ROS map_server occupancy grid)
and ``plan`` (shortest path for a round robot, drawn over the map). Parsing and printing
only: the work is in :mod:`glassrecon_core.nav.sequence`, :mod:`~glassrecon_core.nav.mapping`,
:mod:`~glassrecon_core.nav.planning` and :mod:`~glassrecon_core.synthetic.lobby`."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np

from app.executor import add_executor_arguments, executor_options, map_ordered
from glassrecon_core.alignment import DEFAULT_METHOD, METHODS
from glassrecon_core.alignment.request import AlignRequest, mask_statement, parse_option
from glassrecon_core.io.dataset import write_json
from glassrecon_core.io.special import is_special_file, own_descriptor
from glassrecon_core.nav.mapping import (
    UNCERTAIN_CELLS,
    read_uncertain_cells,
    write_uncertain_cells,
)
from glassrecon_core.nav.sequence import CORRECTED_DIR, NAV_DIR, correct_sequence, load_frame, load_sequence
from glassrecon_core.nav.temporal import temporal_report_path
from glassrecon_core.nav.uncertainty import UNCERTAINTY_DIR, uncertainty_dir
from glassrecon_core.synthetic import DEPTH_PRIOR_NAME

from .common import (
    CliError,
    add_depth_scale,
    existing_dir,
    list_samples,
    output_dir,
    output_file,
    output_folder,
    progress,
)

__all__ = ["register", "run_correct", "run_map", "run_plan", "run_synth_seq"]

UP_AXES = ("+z", "-z", "+y", "-y", "+x", "-x")


def _out(*lines: str) -> None:
    print("\n".join(lines), file=sys.stdout)  # noqa: T201


def _say_err(*lines: str) -> None:
    print("\n".join(lines), file=sys.stderr)  # noqa: T201


def _tick(bar: Any) -> None:
    next(bar, None)


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    s = sub.add_parser(
        "synth-seq",
        help="generate a synthetic RGB-D sequence (a glass lobby walk, with poses)",
        description=(
            "Render a camera walking through a lobby split by a wall with a glass door, a glass "
            "partition and a real opening. Writes the frames in the dataset layout, the priors "
            f"{DEPTH_PRIOR_NAME} and synthetic-disparity, TUM groundtruth.txt + rgb.txt and "
            "nav_scene.json (glass footprints, start and goal)."
        ),
    )
    s.add_argument("out", metavar="OUT", help="output sequence folder (must be empty or new)")
    s.add_argument("--frames", type=int, required=True, help="number of frames")
    s.add_argument("--seed", type=int, required=True, help="random seed (same seed, same files)")
    s.add_argument("--width", type=int, default=160, help="image width, pixels (default 160)")
    s.add_argument("--height", type=int, default=120, help="image height, pixels (default 120)")
    s.add_argument("--failure", choices=("see_through", "no_return", "mixed"), default="see_through",
                   help="sensor behaviour on glass (default see_through)")
    s.add_argument("--prior-quality", choices=("good", "typical", "poor"), default="typical",
                   help="how badly the synthetic priors err (default typical)")
    s.add_argument("--no-noise", action="store_true", help="no sensor noise, holes or dropouts")
    s.add_argument("--prior-failures", type=int, default=0, metavar="K",
                   help="K frames (those with the most glass in view) whose priors see through the "
                   "glass, reading the surface behind the pane (default 0)")
    s.add_argument("--overwrite", action="store_true", help="write into a non-empty OUT")
    s.set_defaults(func=run_synth_seq)

    c = sub.add_parser(
        "correct",
        help="write corrected depth for every frame of a sequence (same uint16 units)",
        description=(
            "Align prior NAME to each frame's sensor depth and write the aligned depth as uint16 "
            "PNG in the frame's own depth_scale (default SEQUENCE/corrected_depths/<stem>.png), "
            "so any RGB-D SLAM or mapping system can read it instead of the sensor depth."
        ),
    )
    c.add_argument("sequence", metavar="SEQUENCE", help="sequence folder (dataset layout)")
    c.add_argument("--prior", required=True, metavar="NAME", help="prior name (priors/NAME)")
    c.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help=f"alignment method (default {DEFAULT_METHOD}; planes: robust, then the "
                   "suggested pane planes, always uses the glass masks)")
    c.add_argument("--space", choices=("auto", "depth", "disparity"), default="auto",
                   help="prior space (default auto: priors/NAME/prior.json)")
    c.add_argument("--out", help=f"output folder (default SEQUENCE/{CORRECTED_DIR})")
    c.add_argument("--keep-raw", action="store_true",
                   help="keep the sensor depth where it is not behind the aligned prior by more than "
                   "15%% (sharper maps; glass still gets the prior)")
    c.add_argument("--use-mask", action="store_true",
                   help="give the glass masks to the aligner (default: blind, as published)")
    c.add_argument("--temporal", nargs="?", const="causal", choices=("causal", "both"), default=None,
                   help="check and fix each frame against the earlier frames fused with the poses "
                   "(causal, the default of a bare --temporal) or the earlier and later ones (both); "
                   "writes temporal_report.json. Frames without a pose or whose pose jumps are "
                   "corrected alone (said so)")
    c.add_argument("--seed", type=int, default=0, help="random seed of local / robust (default 0)")
    c.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="an option of the alignment method, e.g. iterations=32 (repeatable)")
    add_depth_scale(c, per="frame")
    add_executor_arguments(c)
    c.set_defaults(func=run_correct)

    m = sub.add_parser(
        "map",
        help="fuse a sequence into a TSDF map, export PLY and a ROS occupancy grid",
        description=(
            "Integrate every posed frame (Open3D TSDF), write mesh.ply and cloud.ply (world frame, "
            "meters), and a 2-D occupancy grid of the height band as map.pgm + map.yaml "
            "(ROS map_server format), map.png and map_info.json."
        ),
    )
    m.add_argument("sequence", metavar="SEQUENCE", help="sequence folder (dataset layout + poses)")
    m.add_argument("--depth", choices=("raw", "corrected"), default="raw",
                   help="fuse the sensor depth or the corrected depth (default raw)")
    m.add_argument("--out", help=f"output folder (default SEQUENCE/{NAV_DIR}/<depth>)")
    m.add_argument("--corrected-dir", help=f"corrected depth folder (default SEQUENCE/{CORRECTED_DIR})")
    m.add_argument("--voxel", type=float, default=0.02, help="TSDF voxel size, meters (default 0.02)")
    m.add_argument("--trunc", type=float, default=None, help="TSDF truncation, meters (default 4 voxels)")
    m.add_argument("--max-depth", type=float, default=5.0,
                   help="ignore depth beyond this, meters (default 5)")
    m.add_argument("--min-weight", type=float, default=1.0,
                   help="surface voxels need a TSDF weight above this (default 1: seen twice)")
    m.add_argument("--band", type=float, nargs=2, default=(0.1, 1.8), metavar=("LOW", "HIGH"),
                   help="height band above the floor, meters (default 0.1 1.8)")
    m.add_argument("--resolution", type=float, default=0.05, help="grid cell size, meters (default 0.05)")
    m.add_argument("--floor", default="0",
                   help="floor height along the up axis, meters, or 'auto' (default 0)")
    m.add_argument("--up", choices=UP_AXES, default="+z", help="world up axis (default +z)")
    m.add_argument("--extent", type=float, nargs=4, default=None, metavar=("XMIN", "YMIN", "XMAX", "YMAX"),
                   help="fix the grid's extent, map meters (default: what was observed)")
    m.add_argument("--device", default="CPU:0", help="Open3D device (default CPU:0; CUDA:0 on a GPU)")
    m.add_argument("--uncertainty", metavar="DIR|none", default=None,
                   help="per-pixel uncertainty of the corrected depth (<stem>.npy, meters, one sigma; "
                   f"default: where correct wrote them, SEQUENCE/{UNCERTAINTY_DIR}, or beside "
                   "--corrected-dir (its ../uncertainty under SEQUENCE, else DIR/uncertainty), "
                   "when it exists; --depth corrected only): "
                   "pixels over --max-sigma are not fused and leave their cells unknown, never free; "
                   "'none' maps without it")
    m.add_argument("--max-sigma", type=float, default=None, metavar="M",
                   help="uncertainty cut, meters (default max(--resolution, 0.2 m robot radius) / 2)")
    add_depth_scale(m, per="frame")
    m.set_defaults(func=run_map)

    p = sub.add_parser(
        "plan",
        help="shortest collision-free path on occupancy grids, drawn over the map",
        description=(
            "Plan the shortest path for a round robot (obstacles inflated by --radius) on each "
            "map_server map (MAP.yaml); print its length and write path.png, path.json and path.csv "
            "next to each map. Exit code 1 when some map has no path."
        ),
    )
    p.add_argument("maps", nargs="+", metavar="MAP.yaml", help="map_server YAML file(s)")
    p.add_argument("--start", type=float, nargs=2, metavar=("X", "Y"), help="start, map meters")
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="goal, map meters")
    p.add_argument("--scene", help="nav_scene.json of a synthetic sequence: draws the true glass and "
                   "opening, and gives the default start and goal")
    p.add_argument("--radius", type=float, default=0.2, help="robot radius, meters (default 0.2)")
    p.add_argument("--unknown", choices=("blocked", "free"), default="blocked",
                   help="unknown cells are obstacles (default) or free")
    p.add_argument("--no-smooth", action="store_true", help="keep the raw 8-connected grid path")
    p.add_argument("--out", help="path PNG (one map only; default path.png beside MAP.yaml)")
    p.add_argument("--compare", help="also write all maps with their paths side by side to this PNG")
    p.add_argument("--scale", type=int, default=4, help="PNG pixels per cell (default 4)")
    p.set_defaults(func=run_plan)


# ----------------------------------------------------------------------------- synth-seq


def run_synth_seq(args: argparse.Namespace) -> int:
    from glassrecon_core.synthetic.lobby import SequenceConfig, write_synthetic_sequence

    if args.frames < 1:
        raise CliError(f"--frames must be at least 1, got {args.frames}")
    if args.seed < 0:
        raise CliError(f"--seed must be non-negative, got {args.seed}")
    if not 0 <= args.prior_failures <= args.frames:
        raise CliError(f"--prior-failures must be in [0, --frames {args.frames}], got {args.prior_failures}")
    out = output_dir(args.out, overwrite=args.overwrite)
    config = SequenceConfig(width=args.width, height=args.height, failure=args.failure,
                            noise=not args.no_noise, prior_quality=args.prior_quality,
                            prior_failures=args.prior_failures)
    bar = iter(progress(range(args.frames), desc="synth-seq", total=args.frames))
    seq = write_synthetic_sequence(out, frames=args.frames, seed=args.seed, config=config,
                                   on_progress=lambda done, total: _tick(bar))
    next(bar, None)
    lay = seq.layout
    b = lay.bounds_xy
    ext = f"--extent {b[0] - 0.5:.1f} {b[1] - 0.5:.1f} {b[2] + 0.5:.1f} {b[3] + 0.5:.1f}"
    sx, sy = lay.start_xy
    gx, gy = lay.goal_xy

    def q(p: Path) -> str:  # the next commands copy-paste into a shell, spaces and all
        return shlex.quote(str(p))

    nav = out / NAV_DIR
    failing = [f.sample.stem for f in seq.frames if f.prior_failure]
    _out(f"wrote {len(seq.frames)} frames ({args.width}x{args.height}) with poses to {out}",
         f"glass: {', '.join(g.name for g in lay.glass)}; opening at x "
         f"{lay.openings[0].polygon_xy[:, 0].min():.2f}..{lay.openings[0].polygon_xy[:, 0].max():.2f} m; "
         f"start ({sx:.2f}, {sy:.2f}), goal ({gx:.2f}, {gy:.2f}) (world x east, y north, z up)",
         *([f"priors that see through the glass: {', '.join(failing)} (priors/*/prior.json: "
            "prior_failures)"] if failing else []),
         f"next: glassrecon correct {q(out)} --prior {DEPTH_PRIOR_NAME}"
         + (" --temporal" if args.prior_failures else ""),
         f"      glassrecon map {q(out)} --depth raw {ext}; glassrecon map {q(out)} --depth corrected {ext}",
         f"      glassrecon plan {q(nav / 'raw' / 'map.yaml')} {q(nav / 'corrected' / 'map.yaml')} "
         f"--scene {q(out / 'nav_scene.json')} --compare {q(nav / 'compare.png')}")
    return 0


# ----------------------------------------------------------------------------- correct


def correct_request(args: argparse.Namespace) -> AlignRequest:
    """The alignment request of ``correct``: --method, --space, --seed, --use-mask and the
    --option NAME=VALUE words."""
    options = {}
    for word in args.option:
        name, eq, text = word.partition("=")
        if not (eq and name):
            raise CliError(f"--option {word!r}: write NAME=VALUE (e.g. iterations=32)")
        options[name] = parse_option(args.method, name, text)
    return AlignRequest(method=args.method, space=args.space, seed=args.seed, use_mask=args.use_mask,
                        options=options)


def run_correct(args: argparse.Namespace) -> int:
    root = existing_dir(args.sequence, "sequence").absolute()
    request = correct_request(args)
    if args.out:
        output_folder(args.out, "--out")
    stems = list_samples(root, command="correct")
    if not stems:
        raise CliError(f"{root}: no frames in images/")
    out_arg = args.out and Path(args.out).absolute()
    opts = executor_options(args, shared=(root,), writes=(Path(args.out or root / CORRECTED_DIR),
                                                          uncertainty_dir(root, out_arg)))
    bar: Any = None
    on_progress = None
    if args.temporal:  # one process, in walk order: the progress is counted here
        bar = iter(progress(range(len(stems)), desc="correct --temporal", total=len(stems)))
        on_progress = lambda done, total: _tick(bar)  # noqa: E731
    rep = correct_sequence(root, prior=args.prior, out_dir=args.out and Path(args.out).absolute(),
                           stems=stems, keep_raw=args.keep_raw, depth_scale=args.depth_scale,
                           request=request, temporal=args.temporal, on_progress=on_progress,
                           map_frames=lambda fn, items: map_ordered(fn, items, desc="correct", options=opts))
    if bar is not None:
        next(bar, None)
    if not rep.written:
        raise CliError(f"no frame could be corrected: {rep.failed[0][0]}: {rep.failed[0][1]}")
    ms = sorted(rep.seconds)[len(rep.seconds) // 2] * 1e3
    _out(f"corrected {len(rep.written)} of {len(stems)} frames with prior {rep.prior} "
         f"({rep.method}, {rep.space}{', keep-raw' if args.keep_raw else ''}; median {ms:.1f} ms/frame) "
         f"into {rep.out_dir}; seed {request.seed}, "
         f"{mask_statement(request.use_mask, method=request.method)}")
    _out(f"uncertainty (one sigma, meters) per frame in {uncertainty_dir(root, out_arg)}")
    if args.temporal:
        t = rep.temporal
        _out(f"temporal ({args.temporal}): {sum(1 for f in t if f['refit'])} frames re-fitted, "
             f"{sum(1 for f in t if f['pixels_replaced'])} with pixels replaced from the fused scene "
             f"({sum(int(f['pixels_replaced']) for f in t)} pixels), {len(rep.alone)} corrected alone; "
             f"report {temporal_report_path(root, out_arg)}")
        for stem, why in rep.alone:
            print(f"glassrecon correct: warning: {stem}: corrected alone ({why})", file=sys.stderr)  # noqa: T201
    for stem, err in rep.failed:
        print(f"glassrecon correct: warning: {stem}: {err}", file=sys.stderr)  # noqa: T201
    return 0


# ----------------------------------------------------------------------------- map


def _floor(value: str) -> float | Literal["auto"]:
    if value == "auto":
        return "auto"
    try:
        return float(value)
    except ValueError:
        raise CliError(f"--floor must be a number or 'auto', got {value!r}") from None


def map_uncertainty_dir(args: argparse.Namespace, root: Path) -> Path | None:
    """The uncertainty folder ``map`` uses (None: map without): --uncertainty DIR, 'none', or
    the default folder when it exists and the depth is the corrected one."""
    if args.uncertainty == "none":
        return None
    if args.uncertainty is None:
        d = uncertainty_dir(root, args.corrected_dir)  # correct's rule: where it wrote them
        return d if args.depth == "corrected" and d.is_dir() else None
    if args.depth != "corrected":
        raise CliError("--uncertainty is the corrected depth's: use it with --depth corrected")
    return existing_dir(args.uncertainty, "--uncertainty")


def run_map(args: argparse.Namespace) -> int:
    import time

    from glassrecon_core.nav.mapping import (
        FusedMap,
        max_sigma_for,
        occupancy_grid,
        read_uncertainty_file,
        render_occupancy,
        require_open3d,
        write_occupancy_map,
    )
    from glassrecon_core.nav.planning import write_png

    require_open3d()  # first: a missing library (or the nav extra) is named before any work
    root = existing_dir(args.sequence, "sequence")
    floor = _floor(args.floor)
    unc_dir = map_uncertainty_dir(args, root)
    if args.max_sigma is not None and not args.max_sigma > 0:
        raise CliError(f"--max-sigma must be a positive number of meters, got {args.max_sigma:g}")
    cut = args.max_sigma if args.max_sigma is not None else max_sigma_for(args.resolution)
    seq = load_sequence(root)
    if unc_dir is not None:  # every frame's map, before any work: one line naming the first missing
        for stem in seq.stems:
            if not (unc_dir / f"{stem}.npy").is_file():
                raise CliError(f"{unc_dir / (stem + '.npy')}: no uncertainty for frame '{stem}' "
                               "(re-run glassrecon correct, or map with --uncertainty none)")
    out = output_folder(args.out if args.out else root / NAV_DIR / args.depth, "--out")
    fused = FusedMap(voxel_m=args.voxel, trunc_m=args.trunc, max_depth_m=args.max_depth,
                     device=args.device, min_weight=args.min_weight, max_sigma_m=cut)
    t0 = time.perf_counter()
    for stem, pose in progress(zip(seq.stems, seq.T_world_camera, strict=True), desc=f"map {args.depth}",
                               total=len(seq)):
        f = load_frame(root, stem, depth=args.depth, depth_scale=args.depth_scale,
                       corrected_dir=args.corrected_dir)
        sigma = (None if unc_dir is None
                 else read_uncertainty_file(unc_dir / f"{stem}.npy", shape=f.depth_m.shape))
        fused.integrate(f.depth_m, f.intrinsics, pose, rgb=f.rgb, sigma_m=sigma)
    t_fuse = time.perf_counter() - t0
    grid = occupancy_grid(fused, resolution_m=args.resolution, band_m=tuple(args.band), floor_z=floor,
                          up=args.up, extent_xy=tuple(args.extent) if args.extent else None)
    if not len(fused.surface_points()[0]):  # else Open3D fails to write an empty mesh.ply
        raise CliError(f"no surface in the fused map of {len(seq)} frame(s): no voxel was seen "
                       f"often enough (TSDF weight above --min-weight {args.min_weight:g}); fuse "
                       "more overlapping frames or lower --min-weight (0: seen once)")
    out.mkdir(parents=True, exist_ok=True)
    fused.write_ply(out / "mesh.ply", kind="mesh")
    fused.write_ply(out / "cloud.ply", kind="points")
    pgm, yml = write_occupancy_map(grid, out / "map.yaml")
    write_png(out / "map.png", render_occupancy(grid, scale=4))
    uncertain = grid.uncertain if grid.uncertain is not None else np.zeros(grid.shape, dtype=bool)
    if unc_dir is not None:  # the cells plan and the nav page draw darker (map.pgm has them unknown)
        write_uncertain_cells(out / UNCERTAIN_CELLS, uncertain)
    else:
        (out / UNCERTAIN_CELLS).unlink(missing_ok=True)  # an earlier map's
    t_all = time.perf_counter() - t0
    info = {**grid.info, "sequence": str(root.resolve()), "depth": args.depth,
            "resolution_m": grid.resolution_m, "origin": list(grid.origin),
            "size": [grid.shape[1], grid.shape[0]],
            "unposed_frames": list(seq.unposed),
            "corrected_dir": (str(Path(args.corrected_dir).resolve()) if args.corrected_dir
                              and args.depth == "corrected" else None),
            "cells": {"occupied": int(grid.occupied.sum()), "free": int(grid.free.sum()),
                      "unknown": int(grid.unknown.sum()), "unknown_uncertain": int(uncertain.sum())},
            "uncertainty": {"dir": str(unc_dir.resolve()) if unc_dir else None, "max_sigma_m": cut,
                            "pixels": fused.sigma_pixels[0], "pixels_over_cut": fused.sigma_pixels[1]},
            "seconds": {"fuse": round(t_fuse, 3), "total": round(t_all, 3)}}
    write_json(out / "map_info.json", info)
    h, w = grid.shape
    _out(f"fused {len(seq)} frames ({args.depth} depth, voxel {args.voxel:g} m) in {t_fuse:.2f} s "
         f"({t_fuse / max(len(seq), 1) * 1e3:.0f} ms/frame)"
         + (f"; {len(seq.unposed)} frames without a pose skipped" if seq.unposed else ""),
         f"occupancy grid {w}x{h} cells at {grid.resolution_m:g} m, "
         f"band {args.band[0]:g}..{args.band[1]:g} m "
         f"above floor {grid.info['floor_z']:.3f} m: {info['cells']['occupied']} occupied, "
         f"{info['cells']['free']} free, {info['cells']['unknown']} unknown"
         + (f" ({int(uncertain.sum())} of them only seen by depth over the {cut:g} m uncertainty cut; "
            f"{fused.sigma_pixels[1]} of {fused.sigma_pixels[0]} pixels not fused)" if unc_dir else ""),
         f"wrote {yml}, {pgm}, {out / 'map.png'}, "
         + (f"{out / UNCERTAIN_CELLS}, " if unc_dir else "") + f"{out / 'mesh.ply'}, {out / 'cloud.ply'}")
    return 0


# ----------------------------------------------------------------------------- plan


def run_plan(args: argparse.Namespace) -> int:
    from glassrecon_core.nav.mapping import load_occupancy_map
    from glassrecon_core.nav.planning import (
        PlanningError,
        compose_side_by_side,
        draw_plan,
        plan_path,
        require_scikit_image,
        write_plan,
        write_png,
    )

    require_scikit_image()  # first: a missing nav extra is named before any work
    if args.out and len(args.maps) > 1:
        raise CliError("--out names one path PNG: give one map, or use --compare for several")
    if not 1 <= args.scale <= 32:
        raise CliError(f"--scale must be in 1..32, got {args.scale}")
    # before planning: a wrong path fails now, in one line ('-': stdout)
    out_png = output_file(args.out, "--out") if args.out else None
    compare_png = output_file(args.compare, "--compare") if args.compare else None
    # a PNG on stdout ('-'): the summary lines go to stderr
    say = _out if 1 not in (own_descriptor(p) for p in (out_png, compare_png) if p) else _say_err
    overlays: list[tuple[Any, str]] = []
    start, goal = args.start, args.goal
    if args.scene:
        from glassrecon_core.synthetic.lobby import load_layout

        lay = load_layout(args.scene)
        overlays = [(g.polygon_xy, "glass") for g in lay.glass]
        overlays += [(o.polygon_xy, "opening") for o in lay.openings]
        start = start or list(lay.start_xy)
        goal = goal or list(lay.goal_xy)
    if start is None or goal is None:
        raise CliError("give --start X Y and --goal X Y (or --scene with a start and goal)")
    images = []
    missing = 0
    for ym in args.maps:
        yp = Path(ym)
        if not yp.is_file():
            raise CliError(f"map not found: {yp}")
        grid = load_occupancy_map(yp)
        # map's unknown-because-uncertain cells (unknown in map.pgm, so --unknown decides): drawn darker
        grid = dataclasses.replace(grid, uncertain=read_uncertain_cells(yp.parent / UNCERTAIN_CELLS,
                                                                        shape=grid.shape))
        try:
            plan = plan_path(grid, (start[0], start[1]), (goal[0], goal[1]), radius_m=args.radius,
                             unknown=args.unknown, smooth=not args.no_smooth)
        except PlanningError as exc:  # several maps: say which one
            raise CliError(f"{yp}: {exc}") from None
        label = yp.parent.name or yp.stem
        img = draw_plan(grid, plan, scale=args.scale, title=label, overlays=overlays)
        png = out_png if out_png is not None else yp.parent / "path.png"
        write_png(png, img)
        if is_special_file(png):  # /dev/null, a FIFO, stdout: no PATH.json / PATH.csv beside it
            files: list[Path] = []
        else:
            files = write_plan(plan, png.with_suffix(".json"), csv_path=png.with_suffix(".csv"),
                               extra={"map": str(yp)})
        images.append(img)
        if plan.found:
            wrote = ", ".join(map(str, [png, *files]))
            say(f"{label}: path {plan.length_m:.2f} m ({plan.cells.shape[0]} cells, "
                f"radius {args.radius:g} m, unknown {args.unknown}); wrote {wrote}")
        else:
            missing += 1
            say(f"{label}: no path ({plan.reason}); wrote {', '.join(map(str, [png, *files[:1]]))}")
    if compare_png is not None:
        cp = write_png(compare_png, compose_side_by_side(images))
        say(f"wrote {cp}")
    return 1 if missing else 0
