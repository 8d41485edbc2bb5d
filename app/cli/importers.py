"""Recording commands: ``import rosbag`` (ROS 1 / ROS 2 bags), ``import tum`` (TUM RGB-D
folders) into the dataset layout, and ``export-bag`` (corrected depth back into a bag).
Parsing and printing only: the work is in :mod:`glassrecon_core.io.importers`."""

from __future__ import annotations

import argparse
import sys

from glassrecon_core.io.dataset import DEFAULT_DEPTH_SCALE
from glassrecon_core.io.importers.layout import ImportReport
from glassrecon_core.io.special import is_special_file

from .common import CliError, ProgressCallback, add_depth_scale, library_flags

__all__ = ["register", "run_export_bag", "run_import_realsense", "run_import_rosbag", "run_import_tum"]


def _out(*lines: str) -> None:
    print("\n".join(lines), file=sys.stdout)  # noqa: T201


def _warn(command: str, text: str) -> None:
    print(f"glassrecon {command}: warning: {text}", file=sys.stderr)  # noqa: T201


def _add_distro(parser: argparse.ArgumentParser) -> None:
    from glassrecon_core.io.importers.bagreader import DEFAULT_DISTRO, DISTROS

    parser.add_argument("--distro", choices=DISTROS, default=DEFAULT_DISTRO,
                        help="ROS distribution whose message layouts read a bag that stores no definitions "
                             f"(ROS 2 sqlite3 before Iron; RealSense .db3) (default {DEFAULT_DISTRO})")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    imp = sub.add_parser(
        "import",
        help="bring a recording into the dataset layout (rosbag: ROS 1/ROS 2 bags; tum: TUM RGB-D; "
             "realsense: RealSense SDK files)",
        description=(
            "Convert a recording into the dataset layout (images, sensor_depths, intrinsics, "
            "poses; import.json records where each frame came from). Formats: rosbag (ROS 1 .bag, "
            "ROS 2 bag folders, sqlite3 or mcap; needs the extra 'bags'), tum (TUM RGB-D folders) and "
            "realsense (Intel RealSense SDK recordings, .db3 or .bag; needs the extra 'bags')."
        ),
    )
    fmts = imp.add_subparsers(dest="format", metavar="FORMAT", title="formats")
    fmts.required = True

    r = fmts.add_parser(
        "rosbag",
        help="a ROS 1 .bag or ROS 2 bag folder (sqlite3, mcap): colour + registered depth + camera info",
        description=(
            "Pair each colour frame with the nearest registered depth frame within --max-dt and "
            "write them in the dataset layout, with intrinsics from the CameraInfo and, if asked, "
            "poses from tf or odometry (the sequence format that correct, map and plan read). "
            "Colour: Image rgb8/bgr8/rgba8/bgra8/mono8 or CompressedImage jpeg/png; depth: Image 16UC1 "
            "(mm) or 32FC1 (m), or compressedDepth png. Re-running into the same OUT skips frames "
            "already written. Needs: pip install 'glassrecon[bags]'."
        ),
    )
    r.add_argument("bag", metavar="BAG", help="ROS 1 .bag file, ROS 2 bag folder, or its bare .db3 / .mcap")
    r.add_argument("out", metavar="OUT", help="output dataset folder (new, empty, or an earlier import)")
    r.add_argument("--rgb", required=True, metavar="TOPIC", help="colour topic (Image or CompressedImage)")
    r.add_argument("--depth", required=True, metavar="TOPIC",
                   help="depth topic registered to colour (Image 16UC1/32FC1 or compressedDepth)")
    r.add_argument("--camera-info", required=True, metavar="TOPIC",
                   help="the colour camera's CameraInfo topic (a non-zero D is removed at import)")
    r.add_argument("--max-dt", type=float, default=0.02, metavar="S",
                   help="pair colour and depth within this many seconds (default 0.02 = 20 ms)")
    r.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th colour frame")
    r.add_argument("--hz", type=float, default=None, metavar="F",
                   help="keep at most F colour frames per second")
    r.add_argument("--start", type=float, default=None, metavar="S", help="seconds from the bag's start")
    r.add_argument("--end", type=float, default=None, metavar="S", help="seconds from the bag's start")
    r.add_argument("--world-frame", metavar="W",
                   help="poses from /tf and /tf_static: T_W_C at each colour stamp")
    r.add_argument("--camera-frame", metavar="C",
                   help="the camera's optical frame in tf (default: the colour images' frame_id)")
    r.add_argument("--odom", metavar="TOPIC",
                   help="poses from nav_msgs/Odometry (composed with tf to the camera)")
    r.add_argument("--intrinsics-from", choices=("K", "P"), default="K",
                   help="CameraInfo matrix to use: K (default) or P (rectified images: nothing undistorted)")
    r.add_argument("--workers", type=int, default=None, metavar="N",
                   help="threads decoding and writing frames (default: the CPU count, at most 8)")
    r.add_argument("--assume-registered", action="store_true",
                   help="accept depth whose frame_id differs from colour's (it is registered anyway)")
    _add_distro(r)
    add_depth_scale(r, source="1000 for 16UC1 (millimetres); 32FC1 meters are written at the "
                               f"layout's {DEFAULT_DEPTH_SCALE:g}")
    r.set_defaults(func=run_import_rosbag)

    t = fmts.add_parser(
        "tum",
        help="a TUM RGB-D benchmark folder (rgb.txt, depth.txt, optional groundtruth.txt)",
        description=(
            "Associate colour and depth by nearest stamp within --max-dt, copy them (depth_scale "
            "5000; undistorted when the camera is distorted) into the dataset layout with "
            "intrinsics from --intrinsics or the published "
            "Freiburg camera, and poses from groundtruth.txt."
        ),
    )
    t.add_argument("folder", metavar="DIR", help="TUM RGB-D folder")
    t.add_argument("out", metavar="OUT", help="output dataset folder (new, empty, or an earlier import)")
    t.add_argument("--camera", choices=("fr1", "fr2", "fr3"), default=None,
                   help="published Freiburg intrinsics (default: from the folder name); fr1's and fr2's "
                        "published distortion is removed at import")
    t.add_argument("--intrinsics", metavar="FILE",
                   help="camera file instead: the layout's JSON, Open3D's JSON, ROS camera_info YAML, "
                        "COLMAP cameras.txt (distortion is removed at import)")
    add_depth_scale(t, source="the intrinsics file's depth_scale, else TUM's 5000")
    t.add_argument("--max-dt", type=float, default=0.02, metavar="S",
                   help="associate within this many seconds (default 0.02)")
    t.set_defaults(func=run_import_tum)

    rs = fmts.add_parser(
        "realsense",
        help="an Intel RealSense recording: the SDK's ROS 2 .db3 (2.56+) or older ROS 1 .bag",
        description=(
            "Find the colour and depth streams of a RealSense SDK recording, read their intrinsics, the "
            "depth units and the extrinsics from the file, pair frames by stamp within --max-dt, register "
            "the depth to the colour camera (reprojection with a z-buffer) and write the dataset layout. "
            "Needs: pip install 'glassrecon[bags]' (not the SDK)."
        ),
    )
    rs.add_argument("file", metavar="FILE", help="the recording: a .db3 (ROS 2) or .bag (ROS 1)")
    rs.add_argument("out", metavar="OUT", help="output dataset folder (new, empty, or an earlier import)")
    rs.add_argument("--max-dt", type=float, default=0.02, metavar="S",
                    help="pair colour and depth within this many seconds (default 0.02)")
    rs.add_argument("--every", type=int, default=1, metavar="N", help="keep every N-th colour frame")
    _add_distro(rs)
    add_depth_scale(rs, source="the file's Depth Units, e.g. 1000 for 1 mm")
    rs.set_defaults(func=run_import_realsense)

    from .phone_importers import register_formats  # stray, scannetpp, r3d: the phone apps' formats

    register_formats(fmts)

    e = sub.add_parser(
        "export-bag",
        help="write a sequence's corrected depth as a bag (16UC1 Image + CameraInfo, original stamps)",
        description=(
            "Write the corrected depth of every frame (glassrecon correct) as sensor_msgs/Image 16UC1 "
            "(millimeters) with the original stamps and frame id from import.json, plus the "
            "CameraInfo, so a robot's stack can replay it beside the original bag. Needs the extra 'bags'."
        ),
    )
    e.add_argument("sequence", metavar="SEQUENCE", help="sequence folder (an import, after correct)")
    e.add_argument("out", metavar="OUT", help="output bag: a .bag file (ros1) or a folder (ros2)")
    e.add_argument("--topic", default="/camera/depth_corrected/image", metavar="TOPIC",
                   help="depth Image topic (default /camera/depth_corrected/image)")
    e.add_argument("--camera-info-topic", default=None, metavar="TOPIC",
                   help="CameraInfo topic (default: beside the image topic, .../camera_info)")
    e.add_argument("--format", choices=("ros1", "ros2"), default="ros1", help="bag format (default ros1)")
    e.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3",
                   help="ROS 2 storage (default sqlite3)")
    e.add_argument("--corrected-dir", default=None,
                   help="corrected depth folder (default SEQUENCE/corrected_depths)")
    e.add_argument("--frame-id", default=None, help="override the frame id of import.json")
    e.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")
    e.set_defaults(func=run_export_bag)


def _summary(kind: str, rep: ImportReport) -> None:
    i = rep.intrinsics
    _out(f"imported {rep.kept} frames ({len(rep.written)} written, {len(rep.present)} already there) "
         f"into {rep.out}: {i.width}x{i.height}, fx {i.fx:.1f} fy {i.fy:.1f}, depth_scale {rep.depth_scale:g}"
         + (f", {rep.kept - len(rep.unposed)} with poses" if rep.poses else ""),
         f"{kind}: {rep.colour_frames} colour / {rep.depth_frames} depth frames; "
         f"{rep.thinned} thinned or cut, {rep.unpaired} unpaired, {len(rep.skipped)} skipped"
         + (f", {len(rep.unposed)} without a pose" if rep.poses else "")
         + f" (details in {rep.out}/import.json)",
         f"next: glassrecon serve {rep.out} (annotate); glassrecon prior {rep.out} --model M.onnx "
         f"--preset P --name NAME, then glassrecon correct {rep.out} --prior NAME")
    for stem, reason in rep.skipped[:5]:
        _warn("import", f"skipped {stem}: {reason}")
    for text in rep.warnings:
        _warn("import", text)


def run_import_rosbag(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.rosbag import import_rosbag
    from glassrecon_core.io.importers.rosmsg import require_rosbags

    require_rosbags()
    with ProgressCallback("import rosbag (messages)") as bar, library_flags(
            args, rgb_topic="rgb", depth_topic="depth", camera_info_topic="camera_info", max_dt_s="max_dt",
            start_s="start", end_s="end", odom_topic="odom"):
        rep = import_rosbag(
            args.bag, args.out, rgb_topic=args.rgb, depth_topic=args.depth,
            camera_info_topic=args.camera_info,
            max_dt_s=args.max_dt, every=args.every, hz=args.hz, start_s=args.start, end_s=args.end,
            world_frame=args.world_frame, camera_frame=args.camera_frame, odom_topic=args.odom,
            assume_registered=args.assume_registered, intrinsics_from=args.intrinsics_from,
            depth_scale=args.depth_scale, distro=args.distro, workers=args.workers, on_progress=bar)
    _summary("bag", rep)
    return 0


def run_import_tum(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.tum import import_tum

    with ProgressCallback("import tum") as bar, library_flags(args, max_dt_s="max_dt"):
        rep = import_tum(args.folder, args.out, camera=args.camera, intrinsics=args.intrinsics,
                         depth_scale=args.depth_scale, max_dt_s=args.max_dt, on_progress=bar)
    _summary("tum", rep)
    return 0


def run_import_realsense(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.realsense import import_realsense
    from glassrecon_core.io.importers.rosmsg import require_rosbags

    require_rosbags()
    with ProgressCallback("import realsense (messages)") as bar, library_flags(args, max_dt_s="max_dt"):
        rep = import_realsense(args.file, args.out, max_dt_s=args.max_dt, every=args.every,
                               depth_scale=args.depth_scale, distro=args.distro, on_progress=bar)
    _summary("realsense", rep)
    return 0


def run_export_bag(args: argparse.Namespace) -> int:
    from glassrecon_core.io.importers.bagexport import export_depth_bag
    from glassrecon_core.io.importers.rosmsg import require_rosbags

    require_rosbags()
    if is_special_file(args.out):  # never unlink or rename onto /dev/null, a FIFO, /dev/stdout
        raise CliError(f"OUT {args.out} is a device, FIFO or descriptor, not a file: a bag is written "
                       "to a file (or folder) and renamed into place; give a new .bag path")
    with ProgressCallback("export-bag") as bar, library_flags(args, fmt="format"):
        rep = export_depth_bag(args.sequence, args.out, topic=args.topic,
                               camera_info_topic=args.camera_info_topic,
                               fmt=args.format, storage=args.storage, corrected_dir=args.corrected_dir,
                               frame_id=args.frame_id, overwrite=args.overwrite, on_progress=bar)
    _out(f"wrote {len(rep.written)} frames of corrected depth to {rep.out} ({rep.format}"
         f"{'' if rep.format == 'ros1' else ', ' + rep.storage}): {rep.topic} (16UC1, mm) and "
         f"{rep.camera_info_topic}")
    if rep.missing:
        _warn("export-bag", f"{len(rep.missing)} frames have no corrected depth and were left out "
              f"(first: {rep.missing[0]})")
    return 0
