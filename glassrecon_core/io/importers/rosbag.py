"""ROS 1 ``.bag`` files and ROS 2 bag folders (sqlite3, mcap) to the dataset layout.

One reader for both (``rosbags.highlevel.AnyReader``, :mod:`.bagreader`); messages become arrays with
``rosbags-image``. No ROS installation is needed. The import streams: a first pass reads only
the stamps (parsed from the serialized header, no image is decoded), the camera info and the
transforms, and checks everything a frame needs; only then the second pass decodes the frames
that were chosen and writes them, holding at most the few messages whose partner has not
arrived yet. Memory does not grow with the bag.

Colour: ``sensor_msgs/Image`` rgb8, bgr8, rgba8, bgra8, mono8; ``sensor_msgs/CompressedImage``
jpeg or png (kept as the bag's own bytes). Depth: ``sensor_msgs/Image`` 16UC1 (millimeters,
written at depth_scale 1000, bit for bit) and 32FC1 (meters, written at the project default
:data:`glassrecon_core.io.dataset.DEFAULT_DEPTH_SCALE`), and image_transport's
``compressedDepth`` PNG (a 12-byte header, then a PNG of 16UC1 millimeters or of quantised
inverse depth for 32FC1). Depth must be registered to colour: same size and frame. A
CameraInfo with a non-zero D has its lens distortion removed at import (:mod:`.undistort`:
colour bilinear, re-encoded as PNG; depth nearest), the intrinsics written are the pinhole
camera of the same K.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import CameraFile, Intrinsics
from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import list_stems

from .bagreader import (
    DEFAULT_DISTRO,
    BagInfo,
    bag_info,
    bag_messages,
    deserializer,
    open_bag,
    resolve_bag_path,
)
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
from .rosmsg import (
    CAMERA_INFO,
    COMPRESSED,
    IMAGE,
    ColourImage,
    DepthImage,
    IntrinsicsSource,
    camera_info_intrinsics,
    compressed_size,
    decode_colour,
    decode_depth,
    header_stamp_ns,
    msg_stamp_ns,
    transform_tq,
)
from .transforms import TfTree, Trajectory
from .undistort import Undistorter, undistorter
from .units import depth_scale_warning

__all__ = ["ALIGNED_DEPTH_TOPICS", "import_rosbag"]

ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPIC, TF_STATIC_TOPIC = "/tf", "/tf_static"

#: Where the usual drivers publish depth registered to the colour camera.
ALIGNED_DEPTH_TOPICS = (
    "/camera/aligned_depth_to_color/image_raw (RealSense, align_depth.enable:=true)",
    "/camera/depth_registered/image_raw (OpenNI2, Astra, Kinect v1)",
    "/depth_to_rgb/image_raw (Azure Kinect)",
    "/zed/zed_node/depth/depth_registered (ZED)",
)
#: Messages read around a start_s/end_s window so that pairs and transforms at its edges exist.
_WINDOW_MARGIN_NS = 2_000_000_000



# ----------------------------------------------------------------------------- import


@dataclass
class _Stream:
    """Pass-1 record of one image topic: per message (in read order) the header stamp and the
    bag time, and the first message."""

    topic: str
    msgtype: str
    stamps: list[int] = dataclasses.field(default_factory=list)
    bag_ns: list[int] = dataclasses.field(default_factory=list)
    first: Any = None


def _check_topic(info: BagInfo, topic: str, role: str, types: Sequence[str]) -> str:
    if topic not in info.topics:
        hint = ("; it is a RealSense SDK recording: import it as one (glassrecon import realsense)"
                if any(t.startswith("/device_0/sensor_") for t in info.topics) else "")
        raise RecordingError(f"{info.path}: no topic '{topic}' ({role}){hint}; the bag's topics: "
                             f"{info.listing()}")
    typ, count = info.topics[topic]
    if typ not in types:
        raise RecordingError(f"{info.path}: topic '{topic}' ({role}) is {typ}, expected "
                             f"{' or '.join(types)}; the bag's topics: {info.listing()}")
    if count == 0:
        raise RecordingError(f"{info.path}: topic '{topic}' ({role}) has no messages")
    return typ


def _registered_error(what: str) -> RecordingError:
    return RecordingError(
        f"{what}: depth must be registered to colour (same size and camera); record a depth topic "
        f"aligned to the colour camera, e.g. {'; '.join(ALIGNED_DEPTH_TOPICS)}")


def _camera(msg: Any, *, topic: str, source: IntrinsicsSource) -> tuple[Intrinsics, dict[str, Any],
                                                                        Undistorter | None]:
    """The pinhole intrinsics of the images as written, their extra JSON keys, and the
    undistortion of the CameraInfo's lens distortion (None when D is all zero, or with
    ``source`` P: rectified images). A distorted camera's images are resampled onto the
    pinhole camera of the same K (:mod:`.undistort`); its model and D move from the JSON's
    ``distortion_model`` / ``distortion`` to ``undistorted``. RecordingError for a model
    OpenCV cannot undo."""
    intr, extra = camera_info_intrinsics(msg, topic=topic, source=source)
    d = tuple(extra["distortion"])
    if source == "P" or not any(v != 0.0 for v in d):
        return intr, extra, None
    und = undistorter(CameraFile(intr, extra["distortion_model"], d, "camera_info"),
                      where=f"camera info '{topic}'")
    if und is None:  # pragma: no cover - D has a non-zero coefficient
        return intr, extra, None
    kept = {k: v for k, v in extra.items() if k not in ("distortion_model", "distortion")}
    return intr, {**kept, "undistorted": und.record}, und


def _undistorted(c: ColourImage, d: DepthImage, und: Undistorter | None) -> tuple[ColourImage, DepthImage]:
    """One frame with the lens distortion removed (colour bilinear, re-encoded as PNG; depth
    nearest, every value a reading of the frame), or as it is when ``und`` is None."""
    if und is None:
        return c, d
    return (dataclasses.replace(c, image=und.colour(c.image), encoded=None, ext=".png"),
            dataclasses.replace(d, depth_m=und.depth_m(d.depth_m)))


@dataclass(frozen=True)
class _Options:
    """The arguments of :func:`import_rosbag` that the stages read (see its docstring)."""

    rgb_topic: str
    depth_topic: str
    camera_info_topic: str
    max_dt_s: float
    every: int
    hz: float | None
    start_s: float | None
    end_s: float | None
    world_frame: str | None
    camera_frame: str | None
    odom_topic: str | None
    assume_registered: bool
    intrinsics_from: IntrinsicsSource
    depth_scale: float | None
    distro: str
    workers: int | None

    @property
    def want_poses(self) -> bool:
        """Poses were asked for (a world frame or an odometry topic)."""
        return self.world_frame is not None or self.odom_topic is not None

    def check(self) -> None:
        """RecordingError for a bad option, before the bag is opened."""
        depth_scale, hz = self.depth_scale, self.hz
        if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
            raise RecordingError("depth scale must be a positive number of units per meter, got "
                                 f"{depth_scale}")
        for name, v in (("max_dt_s", self.max_dt_s), ("start_s", self.start_s), ("end_s", self.end_s),
                        ("hz", hz)):
            if v is not None and not math.isfinite(v):
                raise RecordingError(f"`{name}` must be a finite number, got {v}")
        if self.max_dt_s < 0:
            raise RecordingError(f"`max_dt_s` must be >= 0 seconds, got {self.max_dt_s}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise RecordingError(f"`end_s` ({self.end_s} s) must be after `start_s` ({self.start_s} s)")
        if len({self.rgb_topic, self.depth_topic, self.camera_info_topic}) < 3:
            raise RecordingError("`rgb_topic`, `depth_topic` and `camera_info_topic` must be three different "
                                 "topics")
        thin(np.zeros(0), every=self.every, hz=hz)  # validates every / hz
        if hz is not None and hz <= 0:
            raise RecordingError(f"`hz` must be positive, got {hz}")


@dataclass(frozen=True)
class _Streams:
    """Stage 2, the streams picked from the bag: the message types of the colour and depth
    topics, the tf topics it has (``/tf``, ``/tf_static``), the window of bag time asked for
    (``lo``..``hi``, ns, None: open) and the one read (the window widened by
    ``_WINDOW_MARGIN_NS`` so that pairs and transforms at its edges exist), and the
    connections of the two passes: ``conns_a`` (images, odometry, /tf: read twice) and
    ``conns_b`` (camera info, /tf_static: read once)."""

    rgb_type: str
    depth_type: str
    tf_topics: list[str]
    lo: int | None
    hi: int | None
    win_start: int | None
    win_stop: int | None
    conns_a: list[Any]
    conns_b: list[Any]

    def windowed(self) -> bool:
        """A ``start_s`` or ``end_s`` was given."""
        return self.lo is not None or self.hi is not None


def _pick_streams(reader: Any, info: BagInfo, o: _Options) -> _Streams:
    """Stage 2: check the topics (present, of a type read, with messages) and choose the
    connections and the window of the two passes."""
    rgb_type = _check_topic(info, o.rgb_topic, "colour", (IMAGE, COMPRESSED))
    depth_type = _check_topic(info, o.depth_topic, "depth", (IMAGE, COMPRESSED))
    _check_topic(info, o.camera_info_topic, "camera info", (CAMERA_INFO,))
    if o.odom_topic is not None:
        _check_topic(info, o.odom_topic, "odometry", (ODOMETRY,))
    tf_topics = [t for t in (TF_TOPIC, TF_STATIC_TOPIC) if info.topics.get(t, ("", 0))[0] == TF_MESSAGE]
    if o.world_frame is not None and not tf_topics:
        raise RecordingError(f"{info.path}: `world_frame` needs /tf or /tf_static, the bag has neither; "
                             f"its topics: {info.listing()}")
    t0 = info.start_ns
    lo = t0 + int(round(o.start_s * 1e9)) if o.start_s is not None else None
    hi = t0 + int(round(o.end_s * 1e9)) if o.end_s is not None else None
    conns_a = [c for c in reader.connections
               if c.topic in {o.rgb_topic, o.depth_topic, o.odom_topic, TF_TOPIC}
               and (c.topic != TF_TOPIC or TF_TOPIC in tf_topics)]
    conns_b = [c for c in reader.connections
               if c.topic == o.camera_info_topic
               or (c.topic == TF_STATIC_TOPIC and TF_STATIC_TOPIC in tf_topics)]
    return _Streams(rgb_type, depth_type, tf_topics, lo, hi,
                    lo - _WINDOW_MARGIN_NS if lo is not None else None,
                    hi + _WINDOW_MARGIN_NS if hi is not None else None, conns_a, conns_b)


class _Ticker:
    """``on_progress(done, total)`` once per message read: pass 1 reads ``conns_a`` and
    ``conns_b``, pass 2 ``conns_a`` again."""

    def __init__(self, info: BagInfo, s: _Streams, on_progress: Callable[[int, int], None] | None) -> None:
        n_a = sum(info.topics[t][1] for t in {c.topic for c in s.conns_a})
        n_b = sum(info.topics[t][1] for t in {c.topic for c in s.conns_b})
        self.total, self.done, self.on_progress = 2 * n_a + n_b, 0, on_progress

    def __call__(self) -> None:
        self.done += 1
        if self.on_progress is not None:
            self.on_progress(self.done, self.total)


@dataclass
class _Pass1:
    """Stage 3, what the first pass read: the colour and depth streams' stamps (no image
    decoded), the tf tree, the odometry trajectory and its (frame, child frame), the first
    CameraInfo."""

    colour: _Stream
    depth: _Stream
    tree: TfTree = dataclasses.field(default_factory=TfTree)
    odom: Trajectory = dataclasses.field(default_factory=Trajectory)
    odom_frames: tuple[str, str] | None = None
    cam_info: Any = None

    def add_odometry(self, m: Any) -> None:
        """One nav_msgs/Odometry message; only those of the first message's frames are kept."""
        frames = (m.header.frame_id.lstrip("/"), m.child_frame_id.lstrip("/"))
        if self.odom_frames is None:
            self.odom_frames = frames
        if frames == self.odom_frames:
            pose = m.pose.pose
            self.odom.add(msg_stamp_ns(m) / 1e9, [pose.position.x, pose.position.y, pose.position.z],
                          [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])

    def add_tf(self, msg: Any, *, static: bool) -> None:
        """The transforms of one tf2_msgs/TFMessage (a static one holds at every time)."""
        for tr in msg.transforms:
            t, q = transform_tq(tr.transform)
            self.tree.add(tr.header.frame_id, tr.child_frame_id, 0.0 if static else msg_stamp_ns(tr) / 1e9,
                          t, q, static=static)


def _read_stamps(reader: Any, path: Path, o: _Options, s: _Streams, deser: Callable[[Any, str], Any],
                 tick: _Ticker) -> _Pass1:
    """Stage 3, pass 1: stamps (parsed from the serialized header when it agrees with the
    first message's, else deserialized), odometry, transforms and the camera info."""
    read = _Pass1(_Stream(o.rgb_topic, s.rgb_type), _Stream(o.depth_topic, s.depth_type))
    cdr = bool(reader.is2)
    raw_stamps_ok = {o.rgb_topic: True, o.depth_topic: True}
    for conn, t_bag, raw in bag_messages(reader, path, s.conns_a, s.win_start, s.win_stop):
        tick()
        topic = conn.topic
        if topic in (o.rgb_topic, o.depth_topic):
            st_ = read.colour if topic == o.rgb_topic else read.depth
            if st_.first is None:
                st_.first = deser(raw, conn.msgtype)
                raw_stamps_ok[topic] = header_stamp_ns(raw, cdr=cdr) == msg_stamp_ns(st_.first)
            st = header_stamp_ns(raw, cdr=cdr) if raw_stamps_ok[topic] else None
            if st is None:
                st = msg_stamp_ns(deser(raw, conn.msgtype))
            st_.stamps.append(st)
            st_.bag_ns.append(int(t_bag))
        elif topic == o.odom_topic:
            read.add_odometry(deser(raw, conn.msgtype))
        elif topic == TF_TOPIC:
            read.add_tf(deser(raw, conn.msgtype), static=False)
    for conn, _t_bag, raw in bag_messages(reader, path, s.conns_b, None, None):
        tick()
        if conn.topic == o.camera_info_topic:
            if read.cam_info is None:
                read.cam_info = deser(raw, conn.msgtype)
        else:
            read.add_tf(deser(raw, conn.msgtype), static=True)
    return read


@dataclass(frozen=True)
class _Camera:
    """Stage 4, the frames as they will be written: the pinhole intrinsics and their extra
    JSON keys, the undistortion (None: pinhole), the first colour and depth images, the size
    ``cw`` x ``ch`` (pixels), the frame_ids, the depth scale (units per meter) and the
    warnings of the report."""

    intr: Intrinsics
    intr_extra: dict[str, Any]
    und: Undistorter | None
    first_c: ColourImage
    first_d: DepthImage
    cw: int
    ch: int
    c_frame: str
    d_frame: str
    scale: float
    warnings: tuple[str, ...]


def _window(read: _Pass1, s: _Streams, path: Path, o: _Options) -> list[int]:
    """The ordinals of the colour messages in the window (bag time); RecordingError when the
    colour or depth stream has none."""
    lo, hi = s.lo, s.hi
    in_window = [i for i, b in enumerate(read.colour.bag_ns)
                 if (lo is None or b >= lo) and (hi is None or b <= hi)]
    for st, role in ((read.colour, "colour"), (read.depth, "depth")):
        if not st.stamps or (st is read.colour and not in_window):
            where = " between `start_s` and `end_s`" if s.windowed() else ""
            raise RecordingError(f"{path}: topic '{st.topic}' ({role}) has no messages{where}")
    if read.cam_info is None:  # pragma: no cover - counted non-zero above
        raise RecordingError(f"{path}: topic '{o.camera_info_topic}' (camera info) has no messages")
    return in_window


def _check_camera(read: _Pass1, s: _Streams, o: _Options) -> _Camera:
    """Stage 4: the camera from the CameraInfo and the first frames, checked: depth registered
    to colour (same size, same frame unless ``assume_registered``), intrinsics of the colour
    size, the depth scale plausible (else a warning)."""
    rgb_topic, depth_topic = o.rgb_topic, o.depth_topic
    intr, intr_extra, und = _camera(read.cam_info, topic=o.camera_info_topic, source=o.intrinsics_from)
    first_c = decode_colour(read.colour.first, msgtype=s.rgb_type, topic=rgb_topic,
                            expect_size=(intr.width, intr.height))
    cw, ch = first_c.size
    dw, dh = compressed_size(read.depth.first, s.depth_type) or (cw, ch)
    if (cw, ch) != (dw, dh):  # told by the header, before a decode
        raise _registered_error(f"depth '{depth_topic}' is {dw}x{dh} but colour '{rgb_topic}' "
                                f"is {cw}x{ch}")
    first_d = decode_depth(read.depth.first, msgtype=s.depth_type, topic=depth_topic,
                           units_per_m=o.depth_scale, expect_size=(cw, ch))
    dw, dh = first_d.size
    if (cw, ch) != (dw, dh):
        raise _registered_error(f"depth '{depth_topic}' is {dw}x{dh} but colour '{rgb_topic}' "
                                f"is {cw}x{ch}")
    c_frame = str(read.colour.first.header.frame_id).lstrip("/")
    d_frame = str(read.depth.first.header.frame_id).lstrip("/")
    if c_frame and d_frame and c_frame != d_frame and not o.assume_registered:
        raise _registered_error(
            f"depth '{depth_topic}' is in frame '{d_frame}' but colour '{rgb_topic}' in '{c_frame}' "
            "(pass `assume_registered` if it is registered anyway)")
    if intr.shape != (ch, cw):
        raise RecordingError(
            f"camera info '{o.camera_info_topic}' is for {intr.width}x{intr.height} but colour "
            f"'{rgb_topic}' is {cw}x{ch}: use the colour camera's camera_info "
            "(e.g. /camera/color/camera_info)")
    scale = first_d.depth_scale
    warn = depth_scale_warning(np.round(first_d.depth_m * scale).clip(0, 65535).astype(np.uint16), scale,
                               where=f"depth '{depth_topic}'")
    return _Camera(intr, intr_extra, und, first_c, first_d, cw, ch, c_frame, d_frame, scale,
                   (warn,) if warn else ())


@dataclass(frozen=True)
class _Pairs:
    """Stage 5: colour message ordinal -> depth ordinal of each kept, paired frame; colour
    frames thinned or cut, colour frames kept but unpaired."""

    pairs: dict[int, int]
    thinned: int
    unpaired: int


def _pair(read: _Pass1, in_window: list[int], path: Path, o: _Options) -> _Pairs:
    """Stage 5: thin the colour frames of the window (``every``, ``hz``) and pair each with
    the nearest depth frame within ``max_dt_s`` (header stamps); none paired is an error."""
    c_ns = np.asarray([read.colour.stamps[i] for i in in_window], dtype=np.int64)
    d_ns = np.asarray(read.depth.stamps, dtype=np.int64)
    base = int(min(int(c_ns.min()), int(d_ns.min())))
    kept = thin((c_ns - base) / 1e9, every=o.every, hz=o.hz)
    pairing = associate((c_ns[kept] - base) / 1e9, (d_ns - base) / 1e9, max_dt_s=o.max_dt_s)
    if not len(pairing):
        near = np.abs(d_ns[None, :] - c_ns[kept][:50, None]).min(axis=1) / 1e6
        raise RecordingError(
            f"{path}: no colour frame of '{o.rgb_topic}' has a depth frame of '{o.depth_topic}' within "
            f"{o.max_dt_s * 1000:g} ms (the nearest are {float(np.median(near)):.1f} ms apart; "
            "a larger `max_dt_s` pairs them)")
    pairs = {int(in_window[int(kept[i])]): int(j) for i, j in zip(pairing.first, pairing.second, strict=True)}
    return _Pairs(pairs, len(read.colour.stamps) - kept.size, int(kept.size - len(pairing)))


@dataclass(frozen=True)
class _Poses:
    """Stage 5, poses: T_world_camera (4x4 float64, meters) per colour ordinal (None: no
    transform at its stamp); the camera and world frames (None when no poses were asked)."""

    poses: dict[int, npt.NDArray[np.float64] | None]
    cam: str
    world: str | None


def _poses(read: _Pass1, pairs: dict[int, int], cam_: _Camera, path: Path, o: _Options) -> _Poses:
    """Stage 5: the pose of each paired colour frame from tf (``world_frame``) or odometry
    (composed with tf to the camera frame and from its frame to ``world_frame``); the
    chains are checked to exist before any lookup."""
    cam = (o.camera_frame or cam_.c_frame).lstrip("/")
    if o.want_poses and not cam:
        raise RecordingError(f"'{o.rgb_topic}' has no frame_id: pass `camera_frame`")
    tree, odom = read.tree, read.odom
    world: str | None = None
    o_parent = o_child = ""
    if o.odom_topic is not None:
        if not len(odom) or read.odom_frames is None:
            raise RecordingError(f"{path}: topic '{o.odom_topic}' (odometry) has no messages in the window")
        o_parent, o_child = read.odom_frames
        world = (o.world_frame or o_parent).lstrip("/")
        if o_child != cam:
            tree.check(o_child, cam)
        if world != o_parent:
            tree.check(world, o_parent)
    elif o.world_frame is not None:
        world = o.world_frame.lstrip("/")
        tree.check(world, cam)
    poses: dict[int, npt.NDArray[np.float64] | None] = {}
    if o.want_poses and world is not None:
        for ci in pairs:
            ts = read.colour.stamps[ci] / 1e9
            if o.odom_topic is not None:
                t_wc = odom.at(ts)
                if t_wc is not None and o_child != cam:
                    link = tree.lookup(o_child, cam, ts)
                    t_wc = None if link is None else t_wc @ link
                if t_wc is not None and world != o_parent:
                    link = tree.lookup(world, o_parent, ts)
                    t_wc = None if link is None else link @ t_wc
            else:
                t_wc = tree.lookup(world, cam, ts)
            poses[ci] = t_wc
    return _Poses(poses, cam, world)


@dataclass(frozen=True)
class _Plan:
    """Stage 6, what to write into OUT: the stem of each paired colour ordinal, the pairs
    left after dropping duplicate stamps (``dup``: (stem, why)), the colour ordinals already
    complete in OUT, those to write (colour -> depth ordinal, and back), and OUT's earlier
    import record (None: a new import)."""

    stems: dict[int, str]
    pairs: dict[int, int]
    dup: list[tuple[str, str]]
    present: set[int]
    todo_c: dict[int, int]
    todo_d: dict[int, int]
    record: dict[str, Any] | None


def _plan_output(out_p: Path, path: Path, info: BagInfo, read: _Pass1, pairs: dict[int, int],
                 poses: _Poses, o: _Options) -> _Plan:
    """Stage 6: check OUT (new, empty or an earlier import of this bag and topics), name the
    frames, skip those already there, and claim OUT with an incomplete record before the
    first frame (an interrupted import is then resumed by the next run, not refused)."""
    topics_rec = {"rgb": o.rgb_topic, "depth": o.depth_topic, "camera_info": o.camera_info_topic}
    bag_src = str(path.resolve())
    record = check_import_output(
        out_p,
        lambda r: r.get("source") == "rosbag" and r.get("bag") == bag_src and {
            k: v.get("name") if isinstance(v, dict) else v for k, v in r.get("topics", {}).items()
            if k in topics_rec} == topics_rec,
        what="another recording or topics")
    stems: dict[int, str] = {}
    dup: list[tuple[str, str]] = []
    seen: set[str] = set()
    for ci in sorted(pairs):
        stem = stamp_stem(read.colour.stamps[ci])
        if stem in seen:
            dup.append((stem, "another colour frame has the same stamp"))
        else:
            stems[ci] = stem
            seen.add(stem)
    pairs = {ci: dj for ci, dj in pairs.items() if ci in stems}
    present = {ci for ci, stem in stems.items() if frame_present(out_p, stem, pose=o.want_poses and
                                                                 poses.poses.get(ci) is not None)}
    todo_c = {ci: dj for ci, dj in pairs.items() if ci not in present}
    out_p.mkdir(parents=True, exist_ok=True)
    if record is None:
        write_import_record(out_p, {
            "source": "rosbag", "bag": str(path.resolve()), "format": info.format,
            "storage": info.storage, "topics": {k: {"name": v} for k, v in topics_rec.items()},
            "incomplete": True, "frames": {}})
    return _Plan(stems, pairs, dup, present, todo_c, {dj: ci for ci, dj in todo_c.items()}, record)


class _FrameWriter:
    """Stage 7, convert and write: one frame's colour and depth messages (deserialized)
    decoded, checked against the stream (size, depth encoding), undistorted and written with
    :func:`~.layout.write_frame` (atomic files, the image last)."""

    def __init__(self, out_p: Path, s: _Streams, cam: _Camera, o: _Options) -> None:
        self.out_p, self.s, self.cam, self.o = out_p, s, cam, o

    def __call__(self, stem: str, cmsg: Any, dmsg: Any, pose: npt.NDArray[np.float64] | None) -> str | None:
        """Write one frame; None, or why it was skipped."""
        s, c, o = self.s, self.cam, self.o
        cw, ch = c.cw, c.ch
        try:
            c_img = decode_colour(cmsg, msgtype=s.rgb_type, topic=o.rgb_topic, expect_size=(cw, ch))
            d_img = decode_depth(dmsg, msgtype=s.depth_type, topic=o.depth_topic, units_per_m=o.depth_scale,
                                 expect_size=(cw, ch))
            if c_img.size != (cw, ch) or d_img.size != (cw, ch):
                raise RecordingError(f"colour {c_img.size[0]}x{c_img.size[1]} / depth "
                                     f"{d_img.size[0]}x{d_img.size[1]}, the stream is {cw}x{ch}")
            if d_img.encoding != c.first_d.encoding:
                raise RecordingError(f"depth encoding changed to {d_img.encoding}")
            c_img, d_img = _undistorted(c_img, d_img, c.und)
            data, ext = c_img.file_bytes()
            write_frame(self.out_p, stem, image=data, image_ext=ext, depth_m=d_img.depth_m,
                        depth_scale=c.scale, intrinsics=c.intr, intrinsics_extra=c.intr_extra,
                        T_world_camera=pose)
        except GlassReconError as exc:
            return str(exc)
        return None


def _write_frames(reader: Any, path: Path, s: _Streams, plan: _Plan, poses: _Poses,
                  convert: _FrameWriter, deser: Callable[[Any, str], Any], tick: _Ticker,
                  workers: int | None) -> tuple[list[str], list[tuple[str, str]]]:
    """Stage 7, pass 2: read the window again, hold each chosen message until its partner
    arrives, deserialize the pair here and decode, encode and write it in a worker thread
    (cv2 and fsync release the GIL); at most 2 * workers frames in flight, so memory stays
    flat. Returns the stems written (sorted) and (stem, why) of those skipped."""
    o = convert.o
    written: list[str] = []
    skipped: list[tuple[str, str]] = list(plan.dup)
    held_c: dict[int, Any] = {}
    held_d: dict[int, Any] = {}
    ci_n = di_n = 0
    n_workers = max(1, min(int(workers if workers is not None else (os.cpu_count() or 1)), 8))
    pool = ThreadPoolExecutor(max_workers=n_workers, thread_name_prefix="import")
    inflight: deque[tuple[str, Future[str | None]]] = deque()

    def collect(stem: str, job: Future[str | None]) -> None:
        err = job.result()
        if err is None:
            written.append(stem)
        else:
            skipped.append((stem, err))

    try:
        for conn, _t_bag, raw in bag_messages(reader, path, s.conns_a, s.win_start, s.win_stop):
            tick()
            if conn.topic == o.rgb_topic:
                k, ci_n = ci_n, ci_n + 1
                if k not in plan.todo_c:
                    continue
                held_c[k] = raw
                ci = k
            elif conn.topic == o.depth_topic:
                k, di_n = di_n, di_n + 1
                if k not in plan.todo_d:
                    continue
                held_d[k] = raw
                ci = plan.todo_d[k]
            else:
                continue
            dj = plan.todo_c[ci]
            if ci not in held_c or dj not in held_d:
                continue
            craw, draw = held_c.pop(ci), held_d.pop(dj)
            job = pool.submit(convert, plan.stems[ci], deser(craw, s.rgb_type), deser(draw, s.depth_type),
                              poses.poses.get(ci))
            inflight.append((plan.stems[ci], job))
            while len(inflight) >= 2 * n_workers:
                collect(*inflight.popleft())
        while inflight:
            collect(*inflight.popleft())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)  # Ctrl-C: finish what runs, start no more
    written.sort()
    # frames listed in pass 1 whose bytes never came back (the bag changed underneath)
    accounted = set(written) | {st for st, _ in skipped}
    for ci in plan.todo_c:
        if plan.stems[ci] not in accounted:
            skipped.append((plan.stems[ci], "message not read back in the second pass"))
    return written, skipped


def _import_record(out_p: Path, path: Path, info: BagInfo, reader: Any, s: _Streams, read: _Pass1,
                   cam: _Camera, pr: _Pairs, poses: _Poses, plan: _Plan, written: list[str],
                   skipped: list[tuple[str, str]], o: _Options) -> tuple[dict[str, Any], set[str],
                                                                          tuple[str, ...]]:
    """Stage 8, the record (``import.json``): the bag, its topics, the camera, the options,
    the counts and every frame of OUT from this bag (earlier runs' too). Returns it, the
    stems kept (written now or before) and those without a pose."""
    colour, depth, stems, want_poses = read.colour, read.depth, plan.stems, o.want_poses
    ok = set(written) | {stems[ci] for ci in plan.present}
    frames_rec: dict[str, dict[str, Any]] = {}
    for ci, dj in plan.pairs.items():
        stem = stems[ci]
        if stem not in ok:
            continue
        frames_rec[stem] = {
            "stamp_ns": int(colour.stamps[ci]), "bag_time_ns": int(colour.bag_ns[ci]),
            "depth_stamp_ns": int(depth.stamps[dj]),
            "dt_ms": round((depth.stamps[dj] - colour.stamps[ci]) / 1e6, 3),
            "posed": poses.poses.get(ci) is not None if want_poses else None,
        }
    old_frames = plan.record.get("frames", {}) if plan.record else {}
    all_frames = {**(old_frames if isinstance(old_frames, dict) else {}), **frames_rec}
    unposed = tuple(sorted(stems[ci] for ci in plan.pairs if want_poses and poses.poses.get(ci) is None
                           and stems[ci] in ok))
    on_disk = set(list_stems(out_p)) if (out_p / "images").is_dir() else set()
    odom_frames = read.odom_frames
    rec: dict[str, Any] = {
        "source": "rosbag",
        "bag": str(path.resolve()),
        "format": info.format,
        "storage": info.storage,
        "topics": {
            "rgb": {"name": o.rgb_topic, "type": s.rgb_type, "encoding": cam.first_c.encoding,
                    "frame_id": cam.c_frame, "messages": len(colour.stamps)},
            "depth": {"name": o.depth_topic, "type": s.depth_type, "encoding": cam.first_d.encoding,
                      "frame_id": cam.d_frame, "messages": len(depth.stamps)},
            "camera_info": {"name": o.camera_info_topic, "type": CAMERA_INFO},
            **({"odom": {"name": o.odom_topic, "type": ODOMETRY, "frame_id": odom_frames[0] if odom_frames
                         else None, "child_frame_id": odom_frames[1] if odom_frames else None}}
               if o.odom_topic else {}),
            **({"tf": {"names": s.tf_topics, "type": TF_MESSAGE}} if s.tf_topics else {}),
        },
        "message_types": {k: v[0] for k, v in sorted(info.topics.items())},
        "frame_id": cam.c_frame,
        "depth_frame_id": cam.d_frame,
        "camera_frame": poses.cam if want_poses else None,
        "world_frame": (poses.world if want_poses else None),
        "depth_scale": cam.scale,
        "depth_scale_from": "stated" if o.depth_scale is not None else f"{cam.first_d.encoding} default",
        "distro": o.distro if reader.from_store else None,
        "types_from_distro": sorted(reader.from_store),
        "warnings": list(cam.warnings),
        "intrinsics": {**cam.intr.to_json(), **cam.intr_extra},
        "options": {"max_dt_s": o.max_dt_s, "every": o.every, "hz": o.hz, "start_s": o.start_s,
                    "end_s": o.end_s, "intrinsics_from": o.intrinsics_from,
                    "assume_registered": o.assume_registered, "depth_scale": o.depth_scale,
                    "distro": o.distro},
        "counts": {
            "colour_messages": len(colour.stamps), "depth_messages": len(depth.stamps),
            "thinned": int(pr.thinned), "paired": len(plan.pairs), "unpaired": pr.unpaired,
            "kept": len(ok), "written": len(written), "already_present": len(plan.present),
            "skipped": len(skipped), "unposed": len(unposed),
            "frames_in_folder": len(on_disk & set(all_frames)),
        },
        "skipped": [{"stem": st, "reason": r} for st, r in skipped[:200]],
        "frames": dict(sorted(all_frames.items())),
    }
    return rec, ok, unposed


def import_rosbag(
    bag: str | Path,
    out: str | Path,
    *,
    rgb_topic: str,
    depth_topic: str,
    camera_info_topic: str,
    max_dt_s: float = 0.02,
    every: int = 1,
    hz: float | None = None,
    start_s: float | None = None,
    end_s: float | None = None,
    world_frame: str | None = None,
    camera_frame: str | None = None,
    odom_topic: str | None = None,
    assume_registered: bool = False,
    intrinsics_from: IntrinsicsSource = "K",
    depth_scale: float | None = None,
    distro: str = DEFAULT_DISTRO,
    workers: int | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Import colour + registered depth (+ poses) of ``bag`` into dataset folder ``out``.

    Each colour frame kept by ``start_s``/``end_s`` (seconds from the bag's start, bag time),
    ``every`` and ``hz`` (see :func:`~glassrecon_core.io.importers.pairing.thin`) is paired with
    the nearest depth frame within ``max_dt_s`` seconds (header stamps); frames without one are
    counted as unpaired. Stems are the colour stamps (:func:`~.layout.stamp_stem`).

    The stages: the options checked, the bag opened (:func:`~.bagreader.open_bag`), the
    streams picked, pass 1 (stamps, camera info, transforms), the camera and first frames
    checked, frames thinned and paired and their poses looked up, OUT checked and claimed,
    pass 2 (convert and write, in threads), the record written.

    Poses (T_world_camera, ``poses/<stem>.txt``) when ``world_frame`` (from ``/tf`` and
    ``/tf_static``, the chain interpolated at the colour stamp) or ``odom_topic`` (nav_msgs
    Odometry, composed with tf to ``camera_frame`` when its child frame is another) is given.
    ``camera_frame`` defaults to the colour images' frame_id (an optical frame: x right,
    y down, z forward).

    ``out`` must be new, empty, or an earlier import of the same bag and topics: frames it
    already holds are skipped. Every check (topics, types, encodings, sizes, frames) runs
    before anything is written. workers: threads that decode and write frames (default: the
    CPU count, at most 8). on_progress(done, total) is called per message read.

    depth_scale: units per meter of 16UC1 depth (default 1000, millimetres), also the scale
    32FC1 meters are written at (default the layout's); written as given, with a warning in
    the report when the first frame's median is implausible at it. distro: the ROS
    distribution whose message layouts read a bag that stores no definitions (ROS 2 sqlite3
    before Iron, Humble's default storage). A CameraInfo whose D is not all zero (read with
    ``intrinsics_from`` K) has its distortion removed from every frame (see :func:`_camera`);
    a model OpenCV cannot undo is a RecordingError before anything is written."""
    o = _Options(rgb_topic, depth_topic, camera_info_topic, max_dt_s, every, hz, start_s, end_s, world_frame,
                 camera_frame, odom_topic, assume_registered, intrinsics_from, depth_scale, distro, workers)
    o.check()
    out_p = Path(out)
    path = resolve_bag_path(bag)
    with open_bag(path, distro=distro) as reader:
        info = bag_info(reader, path)
        s = _pick_streams(reader, info, o)
        tick = _Ticker(info, s, on_progress)
        deser = deserializer(reader, {c.msgtype: c.topic for c in reader.connections})
        read = _read_stamps(reader, path, o, s, deser, tick)
        in_window = _window(read, s, path, o)
        cam = _check_camera(read, s, o)
        pr = _pair(read, in_window, path, o)
        poses = _poses(read, pr.pairs, cam, path, o)
        with output_errors(out_p):  # from here an OSError is OUT's: one line
            plan = _plan_output(out_p, path, info, read, pr.pairs, poses, o)
            written, skipped = _write_frames(reader, path, s, plan, poses, _FrameWriter(out_p, s, cam, o),
                                             deser, tick, workers)
            rec, _ok, unposed = _import_record(out_p, path, info, reader, s, read, cam, pr, poses, plan,
                                               written, skipped, o)
            write_import_record(out_p, rec)
            present = tuple(sorted(plan.stems[ci] for ci in plan.present))
            return ImportReport(
                out=out_p, written=tuple(written), present=present, unpaired=pr.unpaired,
                skipped=tuple(skipped), unposed=unposed, thinned=int(pr.thinned),
                colour_frames=len(read.colour.stamps), depth_frames=len(read.depth.stamps),
                depth_scale=cam.scale, intrinsics=cam.intr, poses=o.want_poses, record=rec,
                warnings=cam.warnings)
