"""Phone recordings under ``glassrecon import``: ``stray`` (Stray Scanner folders), ``scannetpp``
(ScanNet++ iPhone folders) and ``r3d`` (Record3D ``.r3d`` files). Parsing and printing only: the
work is in :mod:`glassrecon_core.io.importers` (``stray``, ``scannetpp``, ``record3d``, ``lidar``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from glassrecon_core.io.importers.layout import ImportReport

from .common import CliError, ProgressCallback, library_flags

__all__ = ["register_formats", "run_import_r3d", "run_import_scannetpp", "run_import_stray"]

_COMMON = (
    "Low-resolution LiDAR depth is brought to the colour image (nearest source reading, none where "
    "the readings around a pixel differ by more than 5 %: never an average across a depth edge), or "
    "with --resolution depth the colour is downscaled to the depth; intrinsics are scaled to match. "
    "Depth is written in millimetres (depth_scale 1000), poses as poses/<stem>.txt (the sequence "
    "format of correct, map and plan). Re-running into the same OUT skips frames already written."
)


def _out(*lines: str) -> None:
    print("\n".join(lines), file=sys.stdout)  # noqa: T201


def _warn(text: str) -> None:
    print(f"glassrecon import: warning: {text}", file=sys.stderr)  # noqa: T201


def _frames_options(p: argparse.ArgumentParser, *, confidence: bool) -> None:
    p.add_argument("out", metavar="OUT", help="output dataset folder (new, empty, or an earlier import)")
    p.add_argument(
        "--resolution",
        choices=("color", "depth"),
        default="color",
        help="color (default): depth brought to the colour image; depth: colour downscaled to the depth map",
    )
    if confidence:
        p.add_argument(
            "--min-confidence",
            type=int,
            choices=(0, 1, 2),
            default=1,
            help="depth readings of lower ARKit confidence become no reading (default 1, as "
            "StrayVisualizer; 0 keeps all, 2 only high)",
        )
    p.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th frame")
    p.add_argument("--max-frames", type=int, default=None, metavar="M", help="at most M frames (the first)")


def register_formats(fmts: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``stray``, ``scannetpp`` and ``r3d`` to the formats of ``glassrecon import``."""
    s = fmts.add_parser(
        "stray",
        help="a Stray Scanner folder (rgb.mp4, depth/, confidence/, camera_matrix.csv, odometry.csv)",
        description="Import a Stray Scanner (iPhone/iPad LiDAR app) folder. " + _COMMON,
    )
    s.add_argument("folder", metavar="DIR", help="Stray Scanner folder")
    _frames_options(s, confidence=True)
    s.set_defaults(func=run_import_stray)

    n = fmts.add_parser(
        "scannetpp",
        help="a ScanNet++ iPhone folder (rgb.mkv, depth.bin, pose_intrinsic_imu.json)",
        description="Import the iPhone data of a ScanNet++ scene (the scene's iphone/ folder, or the scene "
        "folder holding it). " + _COMMON,
    )
    n.add_argument("folder", metavar="DIR", help="ScanNet++ scene folder or its iphone/ folder")
    _frames_options(n, confidence=False)
    n.add_argument(
        "--pose",
        choices=("aligned_pose", "pose"),
        default="aligned_pose",
        help="aligned_pose (default: in the laser scan's frame) or pose (ARKit's own)",
    )
    n.set_defaults(func=run_import_scannetpp)

    r = fmts.add_parser(
        "r3d",
        help="a Record3D .r3d file (zip: metadata, rgbd/N.jpg, N.depth, N.conf)",
        description="Import a Record3D .r3d export (needs the lzfse package: pip install "
        "'glassrecon[phones]'). " + _COMMON,
    )
    r.add_argument("file", metavar="FILE", help="Record3D .r3d file")
    _frames_options(r, confidence=True)
    r.set_defaults(func=run_import_r3d)


def _summary(kind: str, rep: ImportReport) -> None:
    i = rep.intrinsics
    _out(
        f"imported {rep.kept} frames ({len(rep.written)} written, {len(rep.present)} already there) into "
        f"{rep.out}: {i.width}x{i.height}, fx {i.fx:.1f} fy {i.fy:.1f}, depth_scale {rep.depth_scale:g}"
        + (f", {rep.kept - len(rep.unposed)} with poses" if rep.poses else ""),
        f"{kind}: {rep.colour_frames} colour / {rep.depth_frames} depth frames; {rep.thinned} thinned, "
        f"{len(rep.skipped)} skipped (details in {rep.out}/import.json)",
        f"next: glassrecon serve {rep.out} (annotate); glassrecon prior {rep.out} --model M.onnx --preset P "
        f"--name NAME, then glassrecon correct {rep.out} --prior NAME",
    )
    for stem, reason in rep.skipped[:5]:
        _warn(f"skipped {stem}: {reason}")
    for text in rep.record.get("warnings", []):
        _warn(str(text))


def _run(kind: str, importer: Callable[..., ImportReport], args: argparse.Namespace, source: str,
         **options: Any) -> int:
    """``glassrecon import KIND``: the options every phone format shares (OUT, --resolution,
    --every, --max-frames) checked and passed with ``options`` (the format's own) to
    ``importer(source, out, ...)``, a progress bar, the library's errors in the flags' words,
    the summary."""
    if args.every < 1:
        raise CliError(f"--every must be a whole number >= 1, got {args.every}")
    if args.max_frames is not None and args.max_frames < 1:
        raise CliError(f"--max-frames must be a whole number >= 1, got {args.max_frames}")
    with ProgressCallback(f"import {kind}") as bar, library_flags(args, pose_key="pose"):
        rep = importer(source, args.out, resolution=args.resolution, every=args.every,
                       max_frames=args.max_frames, on_progress=bar, **options)
    _summary(kind, rep)
    return 0


def run_import_stray(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.stray import import_stray

    return _run("stray", import_stray, args, args.folder, min_confidence=args.min_confidence)


def run_import_scannetpp(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.scannetpp import import_scannetpp

    return _run("scannetpp", import_scannetpp, args, args.folder, pose_key=args.pose)


def run_import_r3d(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.record3d import import_r3d

    return _run("r3d", import_r3d, args, args.file, min_confidence=args.min_confidence)
