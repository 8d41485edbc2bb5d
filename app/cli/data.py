"""Dataset commands: ``groundtruth`` (planes from clicks -> GT depth) and ``export-ply``."""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path
from typing import Any

from app.executor import TaskError, add_executor_arguments, executor_options, run_tasks
from glassrecon_core.errors import GlassReconError
from glassrecon_core.groundtruth import build_ground_truth, write_ground_truth
from glassrecon_core.io import dataset as ds
from glassrecon_core.io.ply import write_ply
from glassrecon_core.pointcloud import depth_to_point_cloud

from .common import (
    CliError,
    add_depth_scale,
    clean_temps,
    existing_dir,
    list_samples,
    output_file,
    output_folder,
)

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "groundtruth",
        help="build ground-truth depth from annotations (planes through clicked frame points)",
        description=(
            "For every sample with annotations/<stem>.json: fit each pane's plane from its "
            "clicked frame points and write evaluation_depths/depths_npy/<stem>.npy (GT, meters) "
            "and completed_depths/<stem>.npy, plus a diagnostics report "
            "groundtruth_report.json."
        ),
    )
    p.add_argument("dataset", help="dataset folder (design layout)")
    p.add_argument("--out", help="write GT into this folder (same layout) instead of DATASET")
    add_depth_scale(p)
    p.add_argument("--stems", nargs="*", help="only these samples")
    add_executor_arguments(p)
    p.set_defaults(func=_groundtruth)

    e = sub.add_parser(
        "export-ply",
        help="export a sample's raw or ground-truth depth as a coloured PLY point cloud",
    )
    e.add_argument("dataset", help="dataset folder")
    e.add_argument("stem", help="sample name (file stem)")
    e.add_argument("--depth", choices=("raw", "gt", "completed"), default="gt",
                   help="which depth to back-project (default: gt)")
    e.add_argument("--out", required=True, help="output .ply file")
    e.add_argument("--stride", type=int, default=1, help="keep every N-th row/column")
    add_depth_scale(e)
    e.set_defaults(func=_export_ply)


def _groundtruth_one(root: Path, out: Path, depth_scale: float | None, stem: str) -> dict[str, Any]:
    """One sample, wherever the executor runs it: write its GT under ``out`` and return
    ``{"diag", "planes", "warnings": [(mask_id, message)]}``, or ``{"error": why}``."""
    try:
        sample = ds.load_sample(root, stem, depth_scale=depth_scale)
        assert sample.annotation is not None
        gt = build_ground_truth(sample.depth_m, sample.mask, sample.intrinsics,
                                sample.annotation)
        write_ground_truth(out, stem, gt)
    except GlassReconError as exc:
        return {"error": str(exc)}
    diag = gt.to_json()
    unannotated = sorted(set(sample.instance_ids) - {f.mask_id for f in gt.instances if f.ok})
    diag["unannotated_instances"] = unannotated
    return {"diag": diag, "planes": sum(f.usable for f in gt.instances),
            "warnings": [(f.mask_id, w.message) for f in gt.instances for w in f.warnings]}


def _groundtruth(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset).absolute()
    out = output_folder(args.out, "--out").absolute() if args.out else root
    clean_temps(out)
    stems = list_samples(root, command="groundtruth")
    if args.stems:
        unknown = sorted(set(args.stems) - set(stems))
        if unknown:
            raise CliError(f"unknown sample(s): {', '.join(unknown)} (not in {root / ds.IMAGES})")
        stems = [s for s in stems if s in set(args.stems)]
    todo = [s for s in stems if ds.sample_paths(root, s).annotation.exists()]
    if not todo:
        which = f"of {', '.join(stems)} " if args.stems else ""
        raise CliError(f"no sample {which}in {root} has an annotation (annotations/<stem>.json)")
    report: dict[str, Any] = {"samples": {}, "failed": {}}
    n_planes = n_warn = 0
    work = functools.partial(_groundtruth_one, root, out, args.depth_scale)
    opts = executor_options(args, shared=(root,), writes=(out,))
    for stem, r in run_tasks(work, todo, desc="ground truth", options=opts):
        if isinstance(r, TaskError):
            r = {"error": f"worker failed: {r}"}
        if "error" in r:
            report["failed"][stem] = r["error"]
            print(f"skipped {stem}: {r['error']}", file=sys.stderr)  # noqa: T201
            continue
        report["samples"][stem] = r["diag"]
        n_planes += r["planes"]
        for mask_id, message in r["warnings"]:
            n_warn += 1
            print(f"warning {stem} instance {mask_id}: {message}",  # noqa: T201
                  file=sys.stderr)
    ds.write_json(out / "groundtruth_report.json", report)
    done = len(report["samples"])
    print(  # noqa: T201
        f"ground truth for {done}/{len(todo)} samples ({n_planes} planes, {n_warn} warnings) "
        f"written to {out / ds.GT_DIR}; report: {out / 'groundtruth_report.json'}"
    )
    return 0 if done else 1


def _export_ply(args: argparse.Namespace) -> int:
    root = existing_dir(args.dataset)
    if args.stride < 1:
        raise CliError("--stride must be >= 1")
    out_path = output_file(args.out, "--out")
    sample = ds.load_sample(root, args.stem, depth_scale=args.depth_scale, require_mask=False)
    paths = ds.sample_paths(root, args.stem)
    if args.depth == "raw":
        depth = sample.depth_m
    elif args.depth == "gt":
        if sample.gt_depth_m is None:
            raise CliError(f"{paths.gt}: no ground truth (run 'glassrecon groundtruth' first)")
        depth = sample.gt_depth_m
    else:
        if not paths.completed.exists():
            raise CliError(f"{paths.completed}: no completed depth (run 'glassrecon groundtruth')")
        depth = ds.read_gt(paths.completed)
    points, colours = depth_to_point_cloud(depth, sample.intrinsics, rgb=sample.rgb,
                                           stride=args.stride)
    out = write_ply(out_path, points, colours)
    print(f"wrote {len(points)} points to {out}")  # noqa: T201
    return 0

