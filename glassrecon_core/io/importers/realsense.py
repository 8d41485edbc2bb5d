"""Intel RealSense recordings to the dataset layout, in stages: open, find the streams, read
the device description, pair, convert (undistort colour, register depth), write.

Two files the SDK writes: the ROS 2 ``.db3`` of librealsense 2.56+ (bare sqlite3, no
metadata.yaml, no stored message definitions: read with a distribution's typestore) and the
ROS 1 ``.bag`` of older versions, with one topic scheme::

    /device_0/sensor_S/Depth_0/image/data[/compressedDepth]   depth (Image mono16 / 16UC1, compressedDepth)
    /device_0/sensor_S/Color_0/image/data[/compressed]        colour (Image rgb8..., CompressedImage png/jpeg)
    /device_0/sensor_S/<stream>/image/camera_info (ROS 2), .../info/camera_info (ROS 1)   intrinsics
    /device_0/sensor_S/option/Depth_Units/value (ROS 2 String), .../Depth Units/value (ROS 1 Float32)
    /tf_static (ROS 2: T_ref_stream per stream frame), or per stream .../tf/ref_N (ROS 2
    String) / .../tf/N (ROS 1 Transform): the extrinsics reference -> stream (X_s = R X_ref + t)

Streams are found without topic flags; depth is in the file's depth units; colour and depth
intrinsics come from the camera_info; depth is registered to the colour camera by
reprojection with a z-buffer (:mod:`.register`) unless it was recorded aligned.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import CameraFile, Intrinsics
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import list_stems

from .bagreader import DEFAULT_DISTRO, BagInfo, bag_info, deserializer, open_bag, resolve_bag_path
from .layout import (
    ImportReport,
    RecordingError,
    check_import_output,
    frame_present,
    output_errors,
    stamp_stem,
    write_frame,
    write_import_record,
)
from .pairing import associate, thin
from .register import DepthToColour, depth_rays, register_depth
from .rosmsg import CAMERA_INFO, COMPRESSED, IMAGE, decode_colour, decode_depth, header_stamp_ns
from .transforms import pose_matrix
from .undistort import Undistorter, undistorter
from .units import depth_scale_warning

__all__ = ["RealSenseFile", "RealSenseStreams", "find_streams", "import_realsense", "read_device"]

_STREAM = re.compile(
    r"^(/device_\d+/sensor_\d+)/(Depth|Color)_(\d+)/image/data(/compressedDepth|/compressed)?$")
# the SDK's names of its distortion models -> OpenCV's (the inverse and modified Brown-Conrady
# project like OpenCV's radial-tangential when the tangential terms are zero)
_RS_MODELS = {"none": "", "brown conrady": "plumb_bob", "plumb_bob": "plumb_bob",
              "inverse brown conrady": "plumb_bob", "modified brown conrady": "plumb_bob",
              "kannala brandt4": "equidistant", "equidistant": "equidistant"}


@dataclass(frozen=True)
class RealSenseStreams:
    """The topics of one recording: colour and depth image data, their camera_info, the depth
    sensor's Depth Units option, and each stream's extrinsics topic (may be None)."""

    colour: str
    depth: str
    colour_info: str
    depth_info: str
    depth_units: str | None
    colour_tf: str | None
    depth_tf: str | None


@dataclass(frozen=True)
class RealSenseFile:
    """What the device description says: both cameras (depth with its distortion), the
    depth units (meters per unit), the depth-to-colour extrinsics and where they came from."""

    colour: CameraFile
    depth: CameraFile
    depth_units_m: float
    registration: DepthToColour
    extrinsics_from: str


def find_streams(info: BagInfo) -> RealSenseStreams:
    """The colour and depth streams of a RealSense recording (the first of each), found by the
    SDK's topic scheme. RecordingError listing the topics when it is not one."""
    found: dict[str, str] = {}
    for topic, (typ, _n) in sorted(info.topics.items()):
        m = _STREAM.match(topic)
        if m and typ in (IMAGE, COMPRESSED):
            found.setdefault(m.group(2), topic)
    if "Depth" not in found or "Color" not in found:
        what = " and ".join(k for k in ("Depth", "Color") if k not in found)
        raise RecordingError(f"{info.path}: not a RealSense recording with colour and depth (no {what} "
                             f"image stream /device_N/sensor_N/{{Depth,Color}}_0/image/data); its topics: "
                             f"{info.listing()}")

    def prefix(topic: str) -> str:
        return topic.split("/image/data")[0]

    def one(candidates: list[str], types: tuple[str, ...]) -> str | None:
        return next((c for c in candidates if info.topics.get(c, ("", 0))[0] in types), None)

    infos = {}
    for kind, topic in found.items():
        p = prefix(topic)
        t = one([f"{p}/image/camera_info", f"{p}/info/camera_info"], (CAMERA_INFO,))
        if t is None:
            raise RecordingError(f"{info.path}: stream {topic} has no camera_info ({p}/image/camera_info)")
        infos[kind] = t
    sensor = prefix(found["Depth"]).rsplit("/", 1)[0]
    units = one([f"{sensor}/option/Depth_Units/value", f"{sensor}/option/Depth Units/value"],
                ("std_msgs/msg/String", "std_msgs/msg/Float32"))

    def tf_topic(topic: str) -> str | None:
        p = prefix(topic)
        return next((t for t in sorted(info.topics) if re.match(re.escape(p) + r"/tf/(ref_)?\d+$", t)), None)

    return RealSenseStreams(found["Color"], found["Depth"], infos["Color"], infos["Depth"], units,
                            tf_topic(found["Color"]), tf_topic(found["Depth"]))


def _camera(msg: Any, *, topic: str) -> CameraFile:
    """A camera_info message as a camera file (K, size, distortion in OpenCV's terms)."""
    k = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), dtype=np.float64).reshape(-1)
    d = tuple(float(x) for x in np.asarray(getattr(msg, "d", getattr(msg, "D", [])), dtype=np.float64))
    if k.size != 9 or not k.any():
        raise RecordingError(f"{topic}: camera info is uncalibrated (K is all zeros)")
    model = str(msg.distortion_model).strip()
    cv_model = _RS_MODELS.get(model.lower())
    if cv_model is None and any(d):
        raise RecordingError(f"{topic}: distortion model '{model}' cannot be removed")
    if model.lower() in ("inverse brown conrady", "modified brown conrady") and len(d) >= 4 and any(d[2:4]):
        raise RecordingError(f"{topic}: '{model}' with tangential terms is not OpenCV's model")
    try:
        intr = Intrinsics.from_matrix(k, int(msg.width), int(msg.height))
    except GlassReconError as exc:
        raise RecordingError(f"{topic}: {exc}") from None
    return CameraFile(intr, cv_model or "", d if any(d) else (), "camera_info")


def _units(msg: Any, *, topic: str) -> float:
    try:
        v = float(str(msg.data).strip())
    except ValueError:
        raise RecordingError(f"{topic}: Depth Units is not a number ({msg.data!r})") from None
    if not (math.isfinite(v) and 0 < v < 1):
        raise RecordingError(f"{topic}: Depth Units must be meters per unit in (0, 1), got {v}")
    return v


def _extrinsic_string(text: str, *, topic: str) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The SDK's ``rotation=r0,...,r8;translation=x,y,z`` (rotation column-major) as (R, t)."""
    parts = dict(p.split("=", 1) for p in str(text).split(";") if "=" in p)
    try:
        rot = np.asarray([float(x) for x in parts["rotation"].split(",")], dtype=np.float64)
        t = np.asarray([float(x) for x in parts["translation"].split(",")], dtype=np.float64)
    except (KeyError, ValueError):
        raise RecordingError(f"{topic}: not the SDK's extrinsics string ({str(text)[:80]!r})") from None
    if rot.size != 9 or t.size != 3:
        raise RecordingError(f"{topic}: extrinsics need 9 rotation and 3 translation numbers")
    return rot.reshape(3, 3).T, t


def _transform_rt(tf: Any) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    q, t = tf.rotation, tf.translation
    m = pose_matrix([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])
    return m[:3, :3], m[:3, 3].copy()


def _first(reader: Any, deser: Callable[[Any, str], Any], topics: set[str]) -> dict[str, list[Any]]:
    """Every message of the small topics (camera_info only its first), by topic."""
    conns = [c for c in reader.connections if c.topic in topics]
    got: dict[str, list[Any]] = {t: [] for t in topics}
    for conn, _t, raw in reader.messages(connections=conns):
        if conn.msgtype == CAMERA_INFO and got[conn.topic]:
            continue
        got[conn.topic].append(deser(raw, conn.msgtype))
    return got


def read_device(reader: Any, info: BagInfo, streams: RealSenseStreams) -> RealSenseFile:
    """Cameras, depth units and extrinsics of a RealSense recording (its static messages)."""
    deser = deserializer(reader, {c.msgtype: c.topic for c in reader.connections})
    small = {streams.colour_info, streams.depth_info} | {t for t in (streams.depth_units, streams.colour_tf,
                                                                     streams.depth_tf) if t}
    if "/tf_static" in info.topics:
        small.add("/tf_static")
    got = _first(reader, deser, small)
    colour = _camera(got[streams.colour_info][0], topic=streams.colour_info)
    depth = _camera(got[streams.depth_info][0], topic=streams.depth_info)
    if streams.depth_units is None or not got[streams.depth_units]:
        raise RecordingError(f"{info.path}: no Depth Units option of the depth sensor (the depth's scale); "
                             "a RealSense recording stores it as .../option/Depth_Units/value")
    units = _units(got[streams.depth_units][-1], topic=streams.depth_units)
    c_frame = _frame_name(streams.colour)
    d_frame = _frame_name(streams.depth)
    statics = {tr.child_frame_id: tr for m in got.get("/tf_static", []) for tr in m.transforms}
    if c_frame in statics and d_frame in statics \
            and statics[c_frame].header.frame_id == statics[d_frame].header.frame_id:
        # T_ref_stream (ROS): X_ref = R X_stream + t; depth -> colour = T_ref_c^-1 T_ref_d
        rc, tc = _transform_rt(statics[c_frame].transform)
        rd, td = _transform_rt(statics[d_frame].transform)
        r, t, src = rc.T @ rd, rc.T @ (td - tc), "/tf_static"
    elif streams.colour_tf and streams.depth_tf and got[streams.colour_tf] and got[streams.depth_tf]:
        # the SDK's per-stream extrinsics reference -> stream: X_s = R X_ref + t
        ec, ed = got[streams.colour_tf][0], got[streams.depth_tf][0]
        rc, tc = (_extrinsic_string(ec.data, topic=streams.colour_tf) if hasattr(ec, "data")
                  else _transform_rt(ec))
        rd, td = (_extrinsic_string(ed.data, topic=streams.depth_tf) if hasattr(ed, "data")
                  else _transform_rt(ed))
        r, t, src = rc @ rd.T, tc - rc @ rd.T @ td, f"{streams.colour_tf}, {streams.depth_tf}"
    else:
        raise RecordingError(f"{info.path}: no extrinsics between depth and colour (/tf_static or "
                             f"{streams.colour}/../tf/ref_N); cannot register the depth to the colour camera")
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4):
        raise RecordingError(f"{info.path}: the depth-to-colour rotation ({src}) is not a rotation")
    reg = DepthToColour(depth, colour.intrinsics, r, t)
    return RealSenseFile(colour, depth, units, reg, src)


def _frame_name(topic: str) -> str:
    """The tf frame the SDK names a stream by: ``Depth``, ``Color``."""
    m = _STREAM.match(topic)
    return m.group(2) if m else ""


@dataclass
class _Stamps:
    stamps: list[int] = dataclasses.field(default_factory=list)
    bag_ns: list[int] = dataclasses.field(default_factory=list)


def _stamps(reader: Any, streams: RealSenseStreams, cdr: bool,
            deser: Callable[[Any, str], Any]) -> tuple[_Stamps, _Stamps]:
    """Header stamps (ns) and bag times of every colour and depth message, in read order."""
    colour, depth = _Stamps(), _Stamps()
    conns = [c for c in reader.connections if c.topic in (streams.colour, streams.depth)]
    for conn, t_bag, raw in reader.messages(connections=conns):
        s = colour if conn.topic == streams.colour else depth
        st = header_stamp_ns(raw, cdr=cdr)
        if st is None:
            m = deser(raw, conn.msgtype)
            st = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
        s.stamps.append(st)
        s.bag_ns.append(int(t_bag))
    return colour, depth


def _depth_units_raw(msg: Any, msgtype: str, topic: str, size: tuple[int, int]) -> npt.NDArray[np.uint16]:
    """The depth message's raw uint16 units: Image Z16 / mono16 / 16UC1, or compressedDepth png
    (its header checked against the depth camera_info's size before it is decoded)."""
    if msgtype == IMAGE and str(msg.encoding).lower() in ("mono16", "z16", "16uc1"):
        msg = dataclasses.replace(msg, encoding="16UC1")
    d = decode_depth(msg, msgtype=msgtype, topic=topic, units_per_m=1.0, expect_size=size)
    if d.encoding != "16UC1":
        raise RecordingError(f"{topic}: RealSense depth must be 16-bit units, got {d.encoding}")
    if d.size != size:
        raise RecordingError(f"{topic}: depth is {d.size[0]}x{d.size[1]}, its camera_info "
                             f"{size[0]}x{size[1]}")
    return np.asarray(np.round(d.depth_m), dtype=np.uint16)


@dataclass(frozen=True)
class _Convert:
    """Everything converting one frame needs (fixed per recording)."""

    streams: RealSenseStreams
    device: RealSenseFile
    colour_type: str
    depth_type: str
    und: Undistorter | None
    rays: tuple[npt.NDArray[np.float64], ...] | None
    scale: float  # the source's (and the written) units per meter

    @property
    def units_m(self) -> float:
        """Meters per raw depth unit (1 / scale)."""
        return 1.0 / self.scale

    def frame(self, cmsg: Any, dmsg: Any) -> tuple[bytes, str, npt.NDArray[np.float32]]:
        """(colour file bytes, extension, depth meters in the colour camera) of one pair."""
        cam = self.device.colour.intrinsics
        c = decode_colour(cmsg, msgtype=self.colour_type, topic=self.streams.colour,
                          expect_size=(cam.width, cam.height))
        if c.size != (cam.width, cam.height):
            raise RecordingError(f"colour is {c.size[0]}x{c.size[1]}, its camera_info "
                                 f"{cam.width}x{cam.height}")
        di = self.device.depth.intrinsics
        raw = _depth_units_raw(dmsg, self.depth_type, self.streams.depth, (di.width, di.height))
        if self.rays is None:
            depth_m = (raw.astype(np.float64) * self.units_m).astype(np.float32)
        else:
            depth_m = register_depth(raw, self.device.registration, depth_units_m=self.units_m,
                                     rays=self.rays)
        if self.und is None:
            data, ext = c.file_bytes()
        else:
            import cv2

            ok, buf = cv2.imencode(".png", self.und.colour(c.image))
            if not ok:  # pragma: no cover - cv2 failure
                raise RecordingError("could not encode a colour image as PNG")
            data, ext = buf.tobytes(), ".png"
        return data, ext, depth_m


def _check_out(out_p: Path, path: Path) -> dict[str, Any] | None:
    """The existing import record of OUT (None when new or empty); RecordingError when OUT
    holds something else."""
    src = str(path.resolve())
    return check_import_output(out_p, lambda r: r.get("source") == "realsense" and r.get("bag") == src)


def import_realsense(
    recording: str | Path,
    out: str | Path,
    *,
    max_dt_s: float = 0.02,
    every: int = 1,
    depth_scale: float | None = None,
    distro: str = DEFAULT_DISTRO,
    on_progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import a RealSense recording (the SDK's ROS 2 ``.db3`` or ROS 1 ``.bag``) into ``out``.

    Colour and depth streams, their intrinsics, the depth units and the extrinsics are read
    from the file. Each colour frame (every ``every``-th) is paired with the nearest depth
    frame within ``max_dt_s`` (header stamps, one to one); the depth is registered to the
    colour camera (reprojection with a z-buffer) unless recorded aligned, the colour
    undistorted when its camera_info has distortion. ``depth_scale``: the depth's units per
    meter, stated (default: the file's, 1 / Depth Units), read and written at it. Stems are
    the colour stamps. ``out`` must be new, empty or an earlier import of the same file."""
    if not (math.isfinite(max_dt_s) and max_dt_s >= 0):
        raise RecordingError(f"max_dt must be >= 0 seconds, got {max_dt_s}")
    if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
        raise RecordingError(f"depth scale must be a positive number of units per meter, "
                             f"got {depth_scale}")
    thin(np.zeros(0), every=every, hz=None)
    path = resolve_bag_path(recording)
    with open_bag(path, distro=distro) as reader:
        info = bag_info(reader, path)
        streams = find_streams(info)
        device = read_device(reader, info, streams)
        deser = deserializer(reader, {c.msgtype: c.topic for c in reader.connections})
        colour, depth = _stamps(reader, streams, bool(reader.is2), deser)
        pairs = _pair(colour, depth, every=every, max_dt_s=max_dt_s, path=path)
        conv = _converter(reader, info, streams, device, depth_scale)
        first = _first_pair(reader, streams, deser, conv, min(pairs), pairs[min(pairs)])
        warn = depth_scale_warning(np.round(first * conv.scale).clip(0, 65535).astype(np.uint16), conv.scale,
                                   where=f"depth '{streams.depth}'")
        with output_errors(out):
            return _write(reader, deser, Path(out), path, info, streams, device, conv, colour, depth, pairs,
                          warnings=(warn,) if warn else (), options={"max_dt_s": max_dt_s, "every": every,
                          "depth_scale": depth_scale, "distro": distro}, on_progress=on_progress)


def _pair(colour: _Stamps, depth: _Stamps, *, every: int, max_dt_s: float, path: Path) -> dict[int, int]:
    """colour message ordinal -> depth ordinal of the kept, paired frames."""
    if not colour.stamps or not depth.stamps:
        raise RecordingError(f"{path}: the {'colour' if not colour.stamps else 'depth'} stream has no frames")
    c_ns = np.asarray(colour.stamps, dtype=np.int64)
    d_ns = np.asarray(depth.stamps, dtype=np.int64)
    base = int(min(c_ns.min(), d_ns.min()))
    kept = thin((c_ns - base) / 1e9, every=every, hz=None)
    p = associate((c_ns[kept] - base) / 1e9, (d_ns - base) / 1e9, max_dt_s=max_dt_s)
    if not len(p):
        raise RecordingError(f"{path}: no colour frame has a depth frame within {max_dt_s * 1000:g} ms "
                             "(a larger max_dt pairs them)")
    return {int(kept[int(i)]): int(j) for i, j in zip(p.first, p.second, strict=True)}


def _converter(reader: Any, info: BagInfo, streams: RealSenseStreams, device: RealSenseFile,
               depth_scale: float | None) -> _Convert:
    types = {c.topic: c.msgtype for c in reader.connections}
    und = undistorter(device.colour, where=streams.colour_info)
    rays = None if device.registration.identity else (
        depth_rays(device.depth), depth_rays(device.depth, offset=(-0.5, -0.5)),
        depth_rays(device.depth, offset=(0.5, 0.5)))
    scale = depth_scale if depth_scale is not None else 1.0 / device.depth_units_m
    if depth_scale is None and abs(scale - round(scale)) <= 1e-5 * scale:  # 0.001 stored as a float32
        scale = float(round(scale))
    return _Convert(streams, device, types[streams.colour], types[streams.depth], und, rays, scale)


def _messages(reader: Any, topics: set[str]) -> Iterator[tuple[str, Any]]:
    conns = [c for c in reader.connections if c.topic in topics]
    for conn, _t, raw in reader.messages(connections=conns):
        yield conn.topic, raw


def _first_pair(reader: Any, streams: RealSenseStreams, deser: Callable[[Any, str], Any], conv: _Convert,
                ci: int, dj: int) -> npt.NDArray[np.float32]:
    """The registered depth of the first pair (every check of a frame, before anything is written)."""
    n = {streams.colour: 0, streams.depth: 0}
    got: dict[str, Any] = {}
    for topic, raw in _messages(reader, {streams.colour, streams.depth}):
        want = ci if topic == streams.colour else dj
        if n[topic] == want:
            got[topic] = deser(raw, conv.colour_type if topic == streams.colour else conv.depth_type)
        n[topic] += 1
        if len(got) == 2:
            break
    return conv.frame(got[streams.colour], got[streams.depth])[2]


def _write(reader: Any, deser: Callable[[Any, str], Any], out_p: Path, path: Path, info: BagInfo,
           streams: RealSenseStreams, device: RealSenseFile, conv: _Convert, colour: _Stamps, depth: _Stamps,
           pairs: dict[int, int], *, warnings: tuple[str, ...], options: dict[str, Any],
           on_progress: Callable[[int, int], None] | None) -> ImportReport:
    """Write the paired frames (streaming: a message is held only until its partner is read)."""
    record = _check_out(out_p, path)
    stems = {ci: stamp_stem(colour.stamps[ci]) for ci in pairs}
    present = {ci for ci, s in stems.items() if frame_present(out_p, s, pose=False)}
    todo = {ci: dj for ci, dj in pairs.items() if ci not in present}
    todo_d = {dj: ci for ci, dj in todo.items()}
    out_p.mkdir(parents=True, exist_ok=True)
    if record is None:
        write_import_record(out_p, {"source": "realsense", "bag": str(path.resolve()), "incomplete": True,
                                    "frames": {}})
    intr = device.colour.intrinsics
    extra = {"intrinsics_from": f"{streams.colour_info} (K)",
             **({"undistorted": conv.und.record} if conv.und is not None else {})}
    written: list[str] = []
    skipped: list[tuple[str, str]] = []
    held: dict[tuple[str, int], Any] = {}
    n = {streams.colour: 0, streams.depth: 0}
    total = len(colour.stamps) + len(depth.stamps)
    for k, (topic, raw) in enumerate(_messages(reader, {streams.colour, streams.depth})):
        i, n[topic] = n[topic], n[topic] + 1
        if on_progress is not None:
            on_progress(k + 1, total)
        ci = i if topic == streams.colour else todo_d.get(i)
        if ci is None or ci not in todo:
            continue
        held[(topic, i)] = raw
        ck, dk = (streams.colour, ci), (streams.depth, todo[ci])
        if ck not in held or dk not in held:
            continue
        try:
            data, ext, depth_m = conv.frame(deser(held.pop(ck), conv.colour_type),
                                            deser(held.pop(dk), conv.depth_type))
            write_frame(out_p, stems[ci], image=data, image_ext=ext, depth_m=depth_m, depth_scale=conv.scale,
                        intrinsics=intr, intrinsics_extra=extra)
        except RecordingError as exc:
            skipped.append((stems[ci], str(exc)))
        else:
            written.append(stems[ci])
    return _finish(out_p, path, info, streams, device, conv, colour, depth, pairs, stems, record,
                   written=sorted(written), present=sorted(stems[c] for c in present), skipped=skipped,
                   warnings=warnings, options=options)


def _finish(out_p: Path, path: Path, info: BagInfo, streams: RealSenseStreams, device: RealSenseFile,
            conv: _Convert, colour: _Stamps, depth: _Stamps, pairs: dict[int, int], stems: dict[int, str],
            record: dict[str, Any] | None, *, written: list[str], present: list[str],
            skipped: list[tuple[str, str]], warnings: tuple[str, ...],
            options: dict[str, Any]) -> ImportReport:
    """Write import.json and return the report."""
    ok = set(written) | set(present)
    frames = {stems[ci]: {"stamp_ns": colour.stamps[ci], "bag_time_ns": colour.bag_ns[ci],
                          "depth_stamp_ns": depth.stamps[dj],
                          "dt_ms": round((depth.stamps[dj] - colour.stamps[ci]) / 1e6, 3), "posed": None}
              for ci, dj in pairs.items() if stems[ci] in ok}
    old = record.get("frames", {}) if record else {}
    all_frames = {**(old if isinstance(old, dict) else {}), **frames}
    reg = device.registration
    rec: dict[str, Any] = {
        "source": "realsense", "bag": str(path.resolve()), "format": info.format, "storage": info.storage,
        "topics": {"rgb": {"name": streams.colour, "type": conv.colour_type, "frame_id": "Color",
                           "messages": len(colour.stamps)},
                   "depth": {"name": streams.depth, "type": conv.depth_type, "frame_id": "Depth",
                             "messages": len(depth.stamps)},
                   "camera_info": {"name": streams.colour_info, "type": CAMERA_INFO},
                   "depth_camera_info": {"name": streams.depth_info, "type": CAMERA_INFO},
                   "depth_units": {"name": streams.depth_units}},
        "message_types": {k: v[0] for k, v in sorted(info.topics.items())},
        "frame_id": "Color", "depth_frame_id": "Depth", "camera_frame": None, "world_frame": None,
        "depth_units_m": device.depth_units_m, "depth_scale": conv.scale,
        "depth_scale_from": "stated" if options["depth_scale"] is not None else "Depth Units",
        "registration": {"method": "copy (recorded aligned)" if reg.identity else
                         "reprojection of each depth pixel's footprint, z-buffer (nearest wins)",
                         "R_colour_depth": reg.R.tolist(), "t_colour_depth_m": reg.t.tolist(),
                         "extrinsics_from": device.extrinsics_from,
                         "depth_intrinsics": {**device.depth.intrinsics.to_json(),
                                              "distortion_model": device.depth.distortion_model,
                                              "distortion": list(device.depth.distortion)}},
        "intrinsics": {**device.colour.intrinsics.to_json(), "intrinsics_from": f"{streams.colour_info} (K)",
                       **({"undistorted": conv.und.record} if conv.und is not None else {})},
        "warnings": list(warnings), "options": options,
        "counts": {"colour_messages": len(colour.stamps), "depth_messages": len(depth.stamps),
                   "paired": len(pairs), "unpaired": len(colour.stamps) - len(pairs), "kept": len(ok),
                   "written": len(written), "already_present": len(present), "skipped": len(skipped),
                   "frames_in_folder": len(set(list_stems(out_p)) & set(all_frames))},
        "skipped": [{"stem": s, "reason": r} for s, r in skipped[:200]],
        "frames": dict(sorted(all_frames.items())),
    }
    write_import_record(out_p, rec)
    return ImportReport(out=out_p, written=tuple(written), present=tuple(present),
                        unpaired=len(colour.stamps) - len(pairs), skipped=tuple(skipped), unposed=(),
                        thinned=0, colour_frames=len(colour.stamps), depth_frames=len(depth.stamps),
                        depth_scale=conv.scale, intrinsics=device.colour.intrinsics, poses=False, record=rec,
                        warnings=warnings)
