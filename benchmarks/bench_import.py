"""Import benchmark: ``glassrecon import rosbag`` throughput and memory on generated bags.

    python benchmarks/bench_import.py [--frames 300] [--memory-sizes 100,300,1000]
                                      [--kind ros1|sqlite3|mcap] [--colour rgb8|jpeg]
    python benchmarks/bench_import.py --against /path/to/main-clone [--frames 60] [--repeat 5]

A 640x480 RGB-D recording is generated at 30 Hz (colour ``--colour``: raw rgb8 Images or
JPEG CompressedImages; depth 16UC1 4 ms after each colour frame; a CameraInfo per frame)
with rosbags' own writer, in a child process, untimed. Then:

- throughput: ``import_rosbag`` of a ``--frames`` bag in this process, frames per second
  (both passes, decoding, PNG encoding, atomic writes; best of ``--repeat`` runs, each into
  a new folder) and the bag's MB/s;
- memory: for each size in ``--memory-sizes`` one child process imports a bag of that many
  frames and reports its peak resident memory (``resource.getrusage``, ru_maxrss) and the
  peak of Python + numpy allocations (``tracemalloc``), and how far the peak RSS rose above
  the high-water mark of starting up (interpreter, numpy, OpenCV, rosbags loaded). Streaming
  means both stay flat while the bag grows tenfold: the printed ratio largest / smallest
  should be ~1.

``--formats`` instead measures every recording format the importers read, at 640x480 on
``--format-frames`` frames each (``--repeat`` imports each into a new folder; median and worst
frames/s): ROS 2 sqlite3 without stored definitions (Humble's layout, ``--distro humble``), a
bare ``.mcap`` without metadata.yaml, the RealSense SDK's ``.db3`` (written by pyrealsense2's
recorder; depth registered to colour), the RealSense ROS 1 ``.bag`` layout, a TUM folder in
millimetres with an Open3D camera file, and one with a distorted COLMAP camera (undistorted
at import). Then a hostile CompressedImage (a 1.2 MB PNG of 20000x20000 pixels): peak RSS and
time of decoding it (what the import did before checking the header) and of the import that
now refuses it from its header, each in a child process.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
W, H = 640, 480
T0 = 1_700_000_000_000_000_000
PERIOD = 33_333_333
RGB = "/camera/color/image_raw"
DEPTH = "/camera/aligned_depth_to_color/image_raw"
INFO = "/camera/color/camera_info"

_GENERATE = r"""
import sys, numpy as np, cv2
from pathlib import Path
from rosbags.typesys import Stores, get_typestore
path, kind, frames, colour = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), sys.argv[4]
W, H, T0, PERIOD = 640, 480, 1_700_000_000_000_000_000, 33_333_333
ros1 = kind == "ros1"
ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
T = ts.types
if ros1:
    from rosbags.rosbag1 import Writer
    writer = Writer(path)
else:
    from rosbags.rosbag2 import StoragePlugin, Writer
    writer = Writer(path, version=9,
                    storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
def header(t):
    sec, nsec = divmod(t, 1_000_000_000)
    st = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    if ros1:
        return T["std_msgs/msg/Header"](seq=0, stamp=st, frame_id="camera_color_optical_frame")
    return T["std_msgs/msg/Header"](stamp=st, frame_id="camera_color_optical_frame")
rng = np.random.default_rng(0)
yy, xx = np.mgrid[0:H, 0:W]
colours, depths = [], []
for k in range(8):  # a few distinct frames, cycled (generation is not what is measured)
    rgb = np.stack([(xx + 9 * k) % 256, (yy + 5 * k) % 256, ((xx ^ yy) + k) % 256], -1).astype(np.uint8)
    rgb = np.clip(rgb.astype(int) + rng.integers(-8, 9, rgb.shape), 0, 255).astype(np.uint8)
    mm = (800 + 3 * xx + 2 * yy + 40 * k + rng.integers(-5, 6, xx.shape)).astype(np.uint16)
    mm[rng.random(mm.shape) < 0.05] = 0
    if colour == "jpeg":
        ok, buf = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
        colours.append(("sensor_msgs/msg/CompressedImage", buf.tobytes()))
    else:
        colours.append(("sensor_msgs/msg/Image", rgb.reshape(-1)))
    depths.append(mm.view(np.uint8).reshape(-1))
roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
k = np.array([525.0, 0, 319.5, 0, 525.0, 239.5, 0, 0, 1])
arrays = {"D": np.zeros(5), "K": k, "R": np.eye(3).reshape(-1), "P": np.r_[k[:3], 0, k[3:6], 0, k[6:], 0]}
kw = {(n if ros1 else n.lower()): v for n, v in arrays.items()}
with writer:
    c_rgb = writer.add_connection(RGB := "/camera/color/image_raw", colours[0][0], typestore=ts)
    c_d = writer.add_connection("/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image",
                                typestore=ts)
    c_i = writer.add_connection("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
    for i in range(frames):
        t = T0 + i * PERIOD
        typ, data = colours[i % len(colours)]
        if typ.endswith("CompressedImage"):
            m = T[typ](header=header(t), format="rgb8; jpeg compressed bgr8", data=np.frombuffer(data,
                                                                                                 np.uint8))
        else:
            m = T[typ](header=header(t), height=H, width=W, encoding="rgb8", is_bigendian=0, step=3 * W,
                       data=data)
        writer.write(c_rgb, t, ser(m, typ))
        d = T["sensor_msgs/msg/Image"](header=header(t + 4_000_000), height=H, width=W, encoding="16UC1",
                                       is_bigendian=0, step=2 * W, data=depths[i % len(depths)])
        writer.write(c_d, t + 4_000_000, ser(d, "sensor_msgs/msg/Image"))
        info = T["sensor_msgs/msg/CameraInfo"](header=header(t), height=H, width=W,
                                               distortion_model="plumb_bob", binning_x=0, binning_y=0,
                                               roi=roi, **kw)
        writer.write(c_i, t, ser(info, "sensor_msgs/msg/CameraInfo"))
"""

_MEASURE = r"""
import json, resource, sys, time, tracemalloc
from pathlib import Path
import cv2, numpy, rosbags.highlevel, rosbags.image
from glassrecon_core.io.importers.rosbag import import_rosbag
bag, out, trace = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if trace:
    tracemalloc.start()
t0 = time.perf_counter()
rep = import_rosbag(bag, out, rgb_topic="/camera/color/image_raw",
                    depth_topic="/camera/aligned_depth_to_color/image_raw",
                    camera_info_topic="/camera/color/camera_info")
secs = time.perf_counter() - t0
peak = tracemalloc.get_traced_memory()[1] if trace else None
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"frames": len(rep.written), "seconds": secs, "maxrss_kb": rss, "base_kb": base,
                  "traced_peak": peak}))
"""


def _env(repo: Path | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(repo or REPO)  # that tree's glassrecon_core, never another one's
    return env


def generate(path: Path, kind: str, frames: int, colour: str) -> float:
    """Write a bag in a child process; its size in MB."""
    subprocess.run([sys.executable, "-c", _GENERATE, str(path), kind, str(frames), colour], check=True,
                   env=_env())
    files = [path] if path.is_file() else list(path.iterdir())
    return sum(f.stat().st_size for f in files) / 1e6


def measure(bag: Path, out: Path, *, trace: bool, repo: Path | None = None) -> dict[str, float]:
    res = subprocess.run([sys.executable, "-c", _MEASURE, str(bag), str(out), "1" if trace else "0"],
                         check=True, capture_output=True, text=True, env=_env(repo))
    return json.loads(res.stdout.strip().splitlines()[-1])


_HOSTILE = r"""
import json, resource, struct, sys, time, zlib
import numpy as np
mode, root = sys.argv[1], sys.argv[2]
w = h = 20000
z = zlib.compressobj(9)
row = b"\x00" + bytes(3 * w)  # RGB
raw = b"".join(z.compress(row) for _ in range(h)) + z.flush()  # streamed: 1.2 GB never held
def chunk(k, d):
    return struct.pack(">I", len(d)) + k + d + struct.pack(">I", zlib.crc32(k + d))
png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
       + chunk(b"IDAT", raw) + chunk(b"IEND", b""))
from rosbags.image import compressed_image_to_cvimage
from rosbags.typesys import Stores, get_typestore
from glassrecon_core.io.importers.rosmsg import check_encoded_size
T = get_typestore(Stores.ROS2_HUMBLE).types
msg = T["sensor_msgs/msg/CompressedImage"](
    header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="c"),
    format="rgb8; png compressed bgr8", data=np.frombuffer(png, np.uint8))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
if mode == "decode":  # before: rosbags-image decoded the message, then the size was compared
    img = compressed_image_to_cvimage(msg)
    err = f"decoded {img.shape}"
else:
    try:
        check_encoded_size(png, topic="/camera/color/image_raw", what="colour image",
                           expect_size=(640, 480))
        err = "accepted"
    except Exception as exc:
        err = str(exc)
secs = time.perf_counter() - t0
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"png_mb": len(png) / 1e6, "seconds": secs, "rss_mb": rss / 1024,
                  "above_mb": (rss - base) / 1024, "result": err[:90]}))
"""


def _tum_folder(root: Path, frames: int, *, camera: str) -> Path:
    """A TUM folder at 640x480, depth in millimetres, with a camera file of ``camera`` (open3d:
    Open3D's JSON with depth_scale; colmap: COLMAP cameras.txt, OPENCV with distortion)."""
    import cv2
    import numpy as np

    src = root / f"tum_{camera}"
    (src / "rgb").mkdir(parents=True)
    (src / "depth").mkdir()
    yy, xx = np.mgrid[0:H, 0:W]
    rgb_l, dep_l = [], []
    for i in range(frames):
        t = 1305031102.0 + i / 30
        cv2.imwrite(str(src / "rgb" / f"{t:.6f}.png"),
                    np.stack([(xx + i) % 256, yy % 256, (xx ^ yy) % 256], -1).astype(np.uint8))
        cv2.imwrite(str(src / "depth" / f"{t:.6f}.png"), (1500 + xx + yy).astype(np.uint16))
        rgb_l.append(f"{t:.6f} rgb/{t:.6f}.png")
        dep_l.append(f"{t:.6f} depth/{t:.6f}.png")
    (src / "rgb.txt").write_text("\n".join(rgb_l) + "\n")
    (src / "depth.txt").write_text("\n".join(dep_l) + "\n")
    if camera == "open3d":
        k = [525, 0, 0, 0, 525, 0, 319.5, 239.5, 1]  # Open3D: column-major
        (src / "camera.json").write_text(json.dumps({"width": W, "height": H, "depth_scale": 1000.0,
                                                     "intrinsic_matrix": k}))
        return src
    (src / "cameras.txt").write_text(f"1 OPENCV {W} {H} 525 525 320 240 -0.1 0.02 0.001 0.0\n")
    return src


def bench_formats(root: Path, frames: int, repeat: int) -> None:
    """Frames/s of every format the importers read (median and worst of ``repeat``)."""
    import statistics

    sys.path.insert(0, str(REPO))
    from glassrecon_core.io.importers.realsense import import_realsense
    from glassrecon_core.io.importers.rosbag import import_rosbag
    from glassrecon_core.io.importers.tum import import_tum
    from tests.bags import legacy_sqlite3
    from tests.realsense import write_ros1_bag, write_sdk_db3

    def rosbag(p: Path, **kw: object) -> object:
        return lambda out: import_rosbag(p, out, rgb_topic=RGB, depth_topic=DEPTH, camera_info_topic=INFO,
                                         **kw)

    cases = []
    r1 = root / "src.bag"
    generate(r1, "ros1", frames, "rgb8")
    cases.append(("baseline: ROS 1 .bag (rgb8 + 16UC1, as before)", "rosbags ROS 1 writer", rosbag(r1)))
    src = root / "src_sqlite3"
    generate(src, "sqlite3", frames, "rgb8")
    legacy = legacy_sqlite3(src, root / "humble", distro="humble")
    cases.append(("ROS 2 sqlite3, no stored definitions (Humble layout)", "rosbag2 schema, rosbags CDR",
                  rosbag(legacy, distro="humble")))
    mc = root / "src_mcap"
    generate(mc, "mcap", frames, "rgb8")
    (mc / "metadata.yaml").unlink()
    cases.append(("bare .mcap, no metadata.yaml", "rosbags mcap writer", rosbag(next(mc.glob("*.mcap")))))
    try:
        rs_db3 = write_sdk_db3(root / "rs.db3", frames=frames, size=(W, H)).path
        cases.append(("RealSense .db3 (SDK 2.59), registered", "pyrealsense2 recorder",
                      lambda out: import_realsense(rs_db3, out)))
    except ImportError:
        print("  (pyrealsense2 not installed: RealSense .db3 skipped)")
    rs_bag = write_ros1_bag(root / "rs.bag", frames=frames, size=(W, H)).path
    cases.append(("RealSense ROS 1 .bag, registered", "rosbags, the SDK's ROS 1 layout",
                  lambda out: import_realsense(rs_bag, out)))
    t_o3d = _tum_folder(root, frames, camera="open3d")
    cases.append(("TUM mm + Open3D camera JSON", "cv2 PNGs, Open3D JSON layout",
                  lambda out: import_tum(t_o3d, out, intrinsics=t_o3d / "camera.json")))
    t_col = _tum_folder(root, frames, camera="colmap")
    cases.append(("TUM + COLMAP OPENCV (undistorted)", "cv2 PNGs, cameras.txt",
                  lambda out: import_tum(t_col, out, intrinsics=t_col / "cameras.txt", depth_scale=1000.0)))
    print(f"formats: {frames} frames {W}x{H} each, {repeat} imports each, {os.cpu_count()} CPUs")
    print(f"  {'format':<54} {'median fps':>10} {'worst fps':>10}")
    for name, _writer, run in cases:
        fps = []
        for r in range(repeat):
            out = root / f"fmt_out_{r}"
            t0 = time.perf_counter()
            rep = run(out)
            secs = time.perf_counter() - t0
            assert len(rep.written) == frames, (name, len(rep.written))
            fps.append(frames / secs)
            shutil.rmtree(out)
        print(f"  {name:<54} {statistics.median(fps):>10.1f} {min(fps):>10.1f}")
    bench_hostile(root)


def bench_hostile(root: Path) -> None:
    """Peak RSS and time of the 20000x20000 PNG: decoded (before) vs refused from its header."""
    print("hostile CompressedImage (20000x20000 RGB PNG), one child process each:")
    for mode in ("decode", "check"):
        res = subprocess.run([sys.executable, "-c", _HOSTILE, mode, str(root)], check=True,
                             capture_output=True, text=True, env=_env())
        m = json.loads(res.stdout.strip().splitlines()[-1])
        label = "before: decode, then compare" if mode == "decode" else "now: header checked first"
        print(f"  {label:<30} {m['png_mb']:.1f} MB PNG: {m['seconds']:.3f} s, peak RSS {m['rss_mb']:.0f} MB "
              f"(+{m['above_mb']:.0f} MB); {m['result']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300, help="frames of the throughput bag (default 300)")
    ap.add_argument("--memory-sizes", default="100,300,1000", help="frames of the memory bags")
    ap.add_argument("--kind", choices=("ros1", "sqlite3", "mcap"), default="ros1")
    ap.add_argument("--colour", choices=("rgb8", "jpeg"), default="rgb8")
    ap.add_argument("--repeat", type=int, default=2, help="throughput runs (best is reported)")
    ap.add_argument("--workers", type=int, default=None, help="import threads (default: the CPU count)")
    ap.add_argument("--tmp", default=None, help="folder for the bags (default: a temporary folder)")
    ap.add_argument("--formats", action="store_true", help="measure every format instead (see above)")
    ap.add_argument("--format-frames", type=int, default=30, help="frames per format (default 30)")
    ap.add_argument("--hostile", action="store_true", help="only the hostile-PNG measurement")
    ap.add_argument("--against", metavar="DIR", default=None,
                    help="another checkout (e.g. a clone of main): the throughput bag imported by it and "
                         "by this tree in turn, --repeat times each (child processes), median and worst")
    args = ap.parse_args()
    if args.against:
        bench_against(Path(args.against).resolve(), args)
        return
    if args.hostile:
        bench_hostile(REPO)
        return
    if args.formats:
        root = Path(tempfile.mkdtemp(prefix="bench_formats_", dir=args.tmp))
        try:
            bench_formats(root, args.format_frames, max(1, args.repeat))
        finally:
            shutil.rmtree(root, ignore_errors=True)
        return
    sys.path.insert(0, str(REPO))
    from glassrecon_core.io.importers.rosbag import import_rosbag

    root = Path(tempfile.mkdtemp(prefix="bench_import_", dir=args.tmp))
    ext = ".bag" if args.kind == "ros1" else ""
    try:
        bag = root / f"tp{ext}"
        mb = generate(bag, args.kind, args.frames, args.colour)
        print(f"throughput: {args.frames} frames {W}x{H} ({args.colour} + 16UC1, {args.kind}, {mb:.0f} MB), "
              f"{os.cpu_count()} CPUs, workers {args.workers or 'default'}")
        best = float("inf")
        for r in range(args.repeat):
            out = root / f"tp_out{r}"
            t0 = time.perf_counter()
            rep = import_rosbag(bag, out, rgb_topic=RGB, depth_topic=DEPTH, camera_info_topic=INFO,
                                workers=args.workers)
            secs = time.perf_counter() - t0
            assert len(rep.written) == args.frames, rep
            best = min(best, secs)
            shutil.rmtree(out)
        print(f"  {args.frames / best:.1f} frames/s ({best:.2f} s, {mb / best:.0f} MB/s of bag; "
              f"best of {args.repeat})")
        shutil.rmtree(bag) if bag.is_dir() else bag.unlink()

        sizes = [int(s) for s in args.memory_sizes.split(",") if s]
        print(f"memory: one child process per bag ({args.colour} + 16UC1, {args.kind})")
        print(f"  {'frames':>6} {'bag MB':>7} {'frames/s':>9} {'peak RSS MB':>12} {'above startup':>16} "
              f"{'tracemalloc peak MB':>20}")
        rows = []
        for n in sizes:
            b = root / f"m{n}{ext}"
            mb = generate(b, args.kind, n, args.colour)
            plain = measure(b, root / f"m{n}_out", trace=False)
            shutil.rmtree(root / f"m{n}_out")
            traced = measure(b, root / f"m{n}_out_t", trace=True)
            shutil.rmtree(root / f"m{n}_out_t")
            shutil.rmtree(b) if b.is_dir() else b.unlink()
            rss = plain["maxrss_kb"] / 1024
            tm = traced["traced_peak"] / 1e6
            rows.append((n, rss, tm))
            extra = (plain["maxrss_kb"] - plain["base_kb"]) / 1024
            fps = plain["frames"] / plain["seconds"]
            print(f"  {n:>6} {mb:>7.0f} {fps:>9.1f} {rss:>12.1f} {extra:>16.1f} {tm:>20.1f}")
        if len(rows) > 1:
            (n0, r0, t0_), (n1, r1, t1_) = rows[0], rows[-1]
            print(f"  {n1} vs {n0} frames: peak RSS x{r1 / r0:.2f} ({r1 - r0:+.1f} MB), "
                  f"tracemalloc peak x{t1_ / t0_:.2f} ({t1_ - t0_:+.1f} MB)")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def bench_against(other: Path, args: argparse.Namespace) -> None:
    """The same bag imported by ``other``'s tree and this one, alternately (ABAB..., so that
    a change of the machine's load falls on both), each run a child process."""
    import statistics

    root = Path(tempfile.mkdtemp(prefix="bench_against_", dir=args.tmp))
    ext = ".bag" if args.kind == "ros1" else ""
    try:
        bag = root / f"ab{ext}"
        mb = generate(bag, args.kind, args.frames, args.colour)
        print(f"{args.frames} frames {W}x{H} ({args.colour} + 16UC1, {args.kind}, {mb:.0f} MB), "
              f"{os.cpu_count()} CPUs; {other} (baseline) vs {REPO} (this tree), alternating")
        fps: dict[str, list[float]] = {"baseline": [], "this tree": []}
        for r in range(max(1, args.repeat)):
            for name, repo in (("baseline", other), ("this tree", REPO)):
                m = measure(bag, root / f"out_{r}_{len(fps[name])}_{name[0]}", trace=False, repo=repo)
                assert m["frames"] == args.frames, m
                fps[name].append(m["frames"] / m["seconds"])
        for name, v in fps.items():
            print(f"  {name:>9}: median {statistics.median(v):.1f} frames/s, worst {min(v):.1f} "
                  f"({', '.join(f'{x:.1f}' for x in v)})")
        ratio = statistics.median(fps["this tree"]) / statistics.median(fps["baseline"])
        print(f"  this tree / baseline (medians): x{ratio:.2f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


# ---------------------------------------------------------------- phone recordings
# python benchmarks/bench_import.py --phones [--phone-frames 30] [--repeat 3] [--size 1920x1440]
# Writes a Stray Scanner folder, a ScanNet++ iPhone folder (LZ4 depth.bin) and a Record3D .r3d
# of the same frames (a textured image; LiDAR depth 256x192 in mm with a step edge; confidence 2;
# a moving pose), untimed, then imports each with --resolution color and depth, --repeat times
# into new folders: frames/s, median and worst of the repeats.


def _phone_frames(n: int, size: tuple[int, int]):  # noqa: ANN202 - a benchmark helper
    import numpy as np

    rng = np.random.default_rng(0)
    w, h = size
    tex = rng.integers(0, 255, (h // 8 + 1, w // 8 + 1, 3), dtype=np.uint8)
    for i in range(n):
        img = np.ascontiguousarray(np.roll(np.kron(tex, np.ones((8, 8, 1), np.uint8))[:h, :w], i * 4, axis=1))
        mm = np.full((192, 256), 2500 + 10 * i, np.uint16)
        mm[:, 128:] = 1200
        pose = np.eye(4)
        pose[0, 3] = 0.01 * i
        yield img, mm, pose


def _write_phone_recordings(root: Path, n: int, size: tuple[int, int]) -> dict[str, Path]:
    import zipfile

    import cv2
    import lz4.block
    import lzfse
    import numpy as np

    sys.path.insert(0, str(REPO))
    from glassrecon_core.io.importers.lidar import ARKIT_TO_OPENCV
    from glassrecon_core.nav.sequence import matrix_to_quaternion

    w, h = size
    k = np.array([[w * 0.75, 0, (w - 1) / 2], [0, w * 0.75, (h - 1) / 2], [0, 0, 1.0]])
    stray, snpp, r3d = root / "stray", root / "scannetpp" / "iphone", root / "rec.r3d"
    for d in (stray / "depth", stray / "confidence", snpp):
        d.mkdir(parents=True)
    v1 = cv2.VideoWriter(str(stray / "rgb.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 60, size)
    v2 = cv2.VideoWriter(str(snpp / "rgb.mkv"), cv2.VideoWriter_fourcc(*"FFV1"), 60, size)
    odo = ["timestamp, frame, x, y, z, qx, qy, qz, qw"]
    meta, poses = {}, []
    conf = np.full((192, 256), 2, np.uint8)
    with (snpp / "depth.bin").open("wb") as dbin, zipfile.ZipFile(r3d, "w") as z:
        for i, (img, mm, pose) in enumerate(_phone_frames(n, size)):
            v1.write(img)
            v2.write(img)
            cv2.imwrite(str(stray / "depth" / f"{i:06d}.png"), mm)
            cv2.imwrite(str(stray / "confidence" / f"{i:06d}.png"), conf)
            q = matrix_to_quaternion(pose[:3, :3])
            odo.append(f"{100 + i / 60}, {i:06d}, " + ", ".join(f"{v:g}" for v in (*pose[:3, 3], *q)))
            gl = pose @ ARKIT_TO_OPENCV
            meta[f"frame_{i:06d}"] = {"timestamp": 100 + i / 60, "intrinsic": k.tolist(), "pose": gl.tolist(),
                                      "aligned_pose": gl.tolist()}
            block = lz4.block.compress(mm.astype("<u2").tobytes(), store_size=False)
            dbin.write(len(block).to_bytes(4, "little") + block)
            poses.append([*matrix_to_quaternion(gl[:3, :3]).tolist(), *gl[:3, 3].tolist()])
            jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])[1]
            z.writestr(f"rgbd/{i}.jpg", jpg.tobytes())
            z.writestr(f"rgbd/{i}.depth", lzfse.compress((mm.astype(np.float32) / 1000).tobytes()))
            z.writestr(f"rgbd/{i}.conf", lzfse.compress(conf.tobytes()))
        z.writestr("metadata", json.dumps({"w": w, "h": h, "dw": 256, "dh": 192, "fps": 60,
                                           "K": k.T.reshape(-1).tolist(), "poses": poses}))
    v1.release()
    v2.release()
    (stray / "odometry.csv").write_text("\n".join(odo) + "\n")
    (stray / "camera_matrix.csv").write_text("\n".join(", ".join(f"{v:g}" for v in row) for row in k))
    (snpp / "pose_intrinsic_imu.json").write_text(json.dumps(meta))
    return {"stray": stray, "scannetpp": snpp.parent, "r3d": r3d}


def phone_main() -> None:
    """Import throughput of the phone formats (stray, scannetpp, r3d)."""
    ap = argparse.ArgumentParser(description="phone import throughput")
    ap.add_argument("--phones", action="store_true")
    ap.add_argument("--phone-frames", type=int, default=30, help="frames per recording (default 30)")
    ap.add_argument("--size", default="1920x1440", help="colour size (default the iPhone's 1920x1440)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per format and resolution (default 3)")
    ap.add_argument("--tmp", default=None, help="folder for the recordings (default: a temporary folder)")
    args, _ = ap.parse_known_args()
    sys.path.insert(0, str(REPO))
    import statistics

    from glassrecon_core.io.importers.record3d import import_r3d
    from glassrecon_core.io.importers.scannetpp import import_scannetpp
    from glassrecon_core.io.importers.stray import import_stray

    size = tuple(int(v) for v in args.size.lower().split("x"))
    importers = {"stray": import_stray, "scannetpp": import_scannetpp, "r3d": import_r3d}
    root = Path(tempfile.mkdtemp(prefix="bench_import_phones_", dir=args.tmp))
    try:
        recs = _write_phone_recordings(root, args.phone_frames, size)  # type: ignore[arg-type]
        print(f"phones: {args.phone_frames} frames, colour {size[0]}x{size[1]}, LiDAR 256x192, "
              f"{os.cpu_count()} CPUs; frames/s median and worst of {args.repeat}")
        print(f"  {'format':<10} {'resolution':<10} {'median':>8} {'worst':>8}")
        for fmt, rec in recs.items():
            for res in ("color", "depth"):
                rates = []
                for r in range(args.repeat):
                    out = root / f"out_{fmt}_{res}_{r}"
                    t0 = time.perf_counter()
                    rep = importers[fmt](rec, out, resolution=res)
                    secs = time.perf_counter() - t0
                    assert len(rep.written) == args.phone_frames, rep.skipped
                    rates.append(args.phone_frames / secs)
                    shutil.rmtree(out)
                print(f"  {fmt:<10} {res:<10} {statistics.median(rates):>8.1f} {min(rates):>8.1f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    phone_main() if "--phones" in sys.argv[1:] else main()
