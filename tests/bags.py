"""Real bags for the import tests, written with rosbags' own writers (ROS 1 ``.bag``, ROS 2
sqlite3 and mcap) and messages built from its typestores: colour in every encoding, depth
16UC1 / 32FC1 / compressedDepth PNG (with image_transport's 12-byte header), CameraInfo,
``/tf`` + ``/tf_static`` chains and nav_msgs/Odometry from a known motion."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np

Kind = Literal["ros1", "sqlite3", "mcap"]
KINDS: tuple[Kind, ...] = ("ros1", "sqlite3", "mcap")
W, H = 64, 48
T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 33_333_333
K = (50.0, 52.0, 31.5, 23.5)  # fx fy cx cy
D = [0.0, 0.0, 0.0, 0.0, 0.0]  # plumb_bob, all zero: a pinhole camera (as RealSense publishes)
RGB = "/camera/color/image_raw"
DEPTH = "/camera/aligned_depth_to_color/image_raw"
INFO = "/camera/color/camera_info"
OPTICAL = "camera_color_optical_frame"


def typestore(kind: Kind) -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # the noetic store has no tf2_msgs
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    return ts


def bag_path(folder: Path, kind: Kind, name: str = "rec") -> Path:
    return folder / (f"{name}.bag" if kind == "ros1" else f"{name}_{kind}")


class BagOut:
    """Messages to a bag of ``kind``: ``write(topic, msgtype, t_ns, msg)`` adds the connection
    on first use and serializes for the bag's ROS version."""

    def __init__(self, writer: Any, kind: Kind) -> None:
        self.writer, self.kind, self.ts = writer, kind, typestore(kind)
        self.conns: dict[str, Any] = {}

    def write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        ser = self.ts.serialize_ros1 if self.kind == "ros1" else self.ts.serialize_cdr
        self.writer.write(self.conns[topic], int(t_ns), ser(msg, msgtype))

    # ---------------------------------------------------------------- messages

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        t = self.ts.types
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
        if self.kind == "ros1":
            return t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame_id)
        return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def image(self, stamp_ns: int, frame_id: str, arr: np.ndarray, encoding: str, *,
              pad: int = 0, bigendian: bool = False) -> Any:
        a = np.ascontiguousarray(arr)
        h, w = a.shape[:2]
        if bigendian:
            a = a.astype(a.dtype.newbyteorder(">"))
        row = a.reshape(h, -1).view(np.uint8) if a.dtype.itemsize > 1 else a.reshape(h, -1)
        row = np.ascontiguousarray(row).view(np.uint8).reshape(h, -1)
        if pad:
            row = np.hstack([row, np.full((h, pad), 7, np.uint8)])
        return self.ts.types["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, frame_id), height=h, width=w, encoding=encoding,
            is_bigendian=int(bigendian), step=row.shape[1], data=row.reshape(-1))

    def compressed(self, stamp_ns: int, frame_id: str, data: bytes, fmt: str) -> Any:
        return self.ts.types["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, frame_id), format=fmt, data=np.frombuffer(data, np.uint8).copy())

    def camera_info(self, stamp_ns: int, frame_id: str, *, w: int = W, h: int = H, k: Sequence[float] = K,
                    d: Sequence[float] = D, zero: bool = False, model: str = "plumb_bob") -> Any:
        fx, fy, cx, cy = k
        kk = np.zeros(9) if zero else np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], float)
        p = np.array([fx + 1, 0, cx, 0, 0, fy + 1, cy, 0, 0, 0, 1, 0], float)
        t = self.ts.types
        roi = t["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                    do_rectify=False)
        arrays = {"D": np.asarray(d, float), "K": kk, "R": np.eye(3).reshape(-1), "P": p}
        kw = {(n if self.kind == "ros1" else n.lower()): v for n, v in arrays.items()}
        return t["sensor_msgs/msg/CameraInfo"](header=self.header(stamp_ns, frame_id), height=h, width=w,
                                               distortion_model=model, binning_x=0, binning_y=0,
                                               roi=roi, **kw)

    def transform(self, stamp_ns: int, parent: str, child: str, T: np.ndarray) -> Any:  # noqa: N803
        from glassrecon_core.nav.sequence import matrix_to_quaternion

        t = self.ts.types
        q = matrix_to_quaternion(T[:3, :3])
        return t["geometry_msgs/msg/TransformStamped"](
            header=self.header(stamp_ns, parent), child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))

    def tf(self, transforms: list[Any]) -> Any:
        return self.ts.types["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def odometry(self, stamp_ns: int, parent: str, child: str, T: np.ndarray) -> Any:  # noqa: N803
        from glassrecon_core.nav.sequence import matrix_to_quaternion

        t = self.ts.types
        q = matrix_to_quaternion(T[:3, :3])
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
        zero3 = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        return t["nav_msgs/msg/Odometry"](
            header=self.header(stamp_ns, parent), child_frame_id=child,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](linear=zero3, angular=zero3), covariance=np.zeros(36)))


@contextmanager
def open_bag(path: Path, kind: Kind) -> Iterator[BagOut]:
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        w: Any = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        w = Writer(path, version=9,
                   storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    with w:
        yield BagOut(w, kind)


# ---------------------------------------------------------------- the scene and its motion


def frame_pixels(i: int, w: int = W, h: int = H) -> tuple[np.ndarray, np.ndarray]:
    """Frame i: colour (h, w, 3) uint8 RGB (smooth, so JPEG stays close) and depth (h, w)
    uint16 millimeters (a tilted plane, a hole of zeros)."""
    yy, xx = np.mgrid[0:h, 0:w]
    rgb = np.stack([(xx * 255 // max(w - 1, 1) + 10 * i) % 256, yy * 255 // max(h - 1, 1),
                    np.full_like(xx, (40 * i) % 256)], axis=-1).astype(np.uint8)
    mm = (1000 + 10 * xx + 5 * yy + 20 * i).astype(np.uint16)
    mm[:4, :4] = 0
    return rgb, mm


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def rt(r: np.ndarray, t: Sequence[float]) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = t
    return m


def base_motion(t_ns: int) -> np.ndarray:
    """T_odom_base at a stamp: 0.5 m/s along x, 0.3 rad/s yaw (linear + slerp are exact)."""
    s = (t_ns - T0_NS) / 1e9
    return rt(rot_z(0.3 * s), [0.5 * s, 0.1 * s, 0.0])


T_MAP_ODOM = rt(rot_z(0.2), [1.0, 2.0, 0.0])
T_BASE_LINK = rt(np.eye(3), [0.2, 0.0, 0.3])  # base_link -> camera_link
T_LINK_OPTICAL = rt(np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]]), [0.0, 0.02, 0.0])  # REP 103 optical


def expected_camera_pose(t_ns: int, *, world: str = "map") -> np.ndarray:
    chain = base_motion(t_ns) @ T_BASE_LINK @ T_LINK_OPTICAL
    return T_MAP_ODOM @ chain if world == "map" else chain


# ---------------------------------------------------------------- encoders


def compressed_depth_16(mm: np.ndarray) -> bytes:
    ok, png = cv2.imencode(".png", mm.astype(np.uint16))
    assert ok
    return struct.pack("<iff", 0, 0.0, 0.0) + png.tobytes()


def compressed_depth_32(m: np.ndarray, *, depth_max: float = 10.0, quantization: float = 100.0) -> bytes:
    """image_transport's compressedDepth of 32FC1: inverse depth quantised to uint16."""
    a = quantization * (quantization + 1.0)
    b = 1.0 - a / depth_max
    valid = (m > 0) & (m < depth_max) & np.isfinite(m)
    inv = np.zeros(m.shape, np.uint16)
    inv[valid] = (np.float32(a) / m[valid].astype(np.float32) + np.float32(b)).astype(np.uint16)
    ok, png = cv2.imencode(".png", inv)
    assert ok
    return struct.pack("<iff", 0, a, b) + png.tobytes()


def colour_message(out: BagOut, stamp: int, rgb: np.ndarray, encoding: str,
                   frame: str = OPTICAL) -> tuple[str, Any]:
    """(msgtype, message) of colour ``rgb`` in ``encoding`` (or 'jpeg' / 'png' compressed)."""
    bgr = rgb[..., ::-1]
    if encoding in ("jpeg", "png"):
        ok, buf = cv2.imencode(".jpg" if encoding == "jpeg" else ".png", bgr)
        assert ok
        return "sensor_msgs/msg/CompressedImage", out.compressed(stamp, frame, buf.tobytes(),
                                                                 f"rgb8; {encoding} compressed bgr8")
    arr = {"rgb8": rgb, "bgr8": bgr,
           "rgba8": np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)]),
           "bgra8": np.dstack([bgr, np.full(rgb.shape[:2], 9, np.uint8)]),
           "mono8": cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)}.get(encoding)
    if arr is None:  # an unsupported encoding, passed through for the error tests
        arr = rgb
    return "sensor_msgs/msg/Image", out.image(stamp, frame, arr, encoding)


def depth_message(out: BagOut, stamp: int, mm: np.ndarray, encoding: str, frame: str = OPTICAL) -> tuple[str,
                                                                                                         Any]:
    """(msgtype, message) of depth ``mm`` in ``encoding``: 16UC1, 32FC1, cd16 / cd32
    (compressedDepth of 16UC1 / 32FC1), or anything else passed through as an Image."""
    m = mm.astype(np.float32) / 1000.0
    if encoding == "16UC1":
        return "sensor_msgs/msg/Image", out.image(stamp, frame, mm.astype(np.uint16), "16UC1")
    if encoding == "16UC1be":
        return "sensor_msgs/msg/Image", out.image(stamp, frame, mm.astype(np.uint16), "16UC1", bigendian=True)
    if encoding == "32FC1":
        m32 = np.where(mm > 0, m, np.nan).astype(np.float32)
        return "sensor_msgs/msg/Image", out.image(stamp, frame, m32, "32FC1")
    if encoding == "cd16":
        return "sensor_msgs/msg/CompressedImage", out.compressed(stamp, frame, compressed_depth_16(mm),
                                                                 "16UC1; compressedDepth png")
    if encoding == "cd32":
        return "sensor_msgs/msg/CompressedImage", out.compressed(stamp, frame, compressed_depth_32(m),
                                                                 "32FC1; compressedDepth png")
    return "sensor_msgs/msg/Image", out.image(stamp, frame, mm.astype(np.uint16), encoding)


@dataclass
class Recording:
    """What a written bag holds: per colour frame its stamp, RGB, depth (mm) and the depth
    frame's stamp."""

    path: Path
    kind: Kind
    colour_stamps: list[int] = field(default_factory=list)
    depth_stamps: list[int] = field(default_factory=list)
    rgb: list[np.ndarray] = field(default_factory=list)
    mm: list[np.ndarray] = field(default_factory=list)


def write_lens_bag(path: Path, *, d: Sequence[float], model: str, rgb: np.ndarray | None = None,
                   mm: np.ndarray | None = None, frames: int = 2, jpeg: bool = False) -> Path:
    """A ROS 1 bag of ``frames`` rgb8 (or, ``jpeg``, CompressedImage jpeg) + 16UC1 frames
    (``rgb``, ``mm``; default black and 1 mm) from a camera whose CameraInfo has distortion
    ``model`` with coefficients ``d``."""
    rgb = np.zeros((H, W, 3), np.uint8) if rgb is None else rgb
    mm = np.ones((H, W), np.uint16) if mm is None else mm
    with open_bag(path, "ros1") as out:
        for i in range(frames):
            t = T0_NS + i * PERIOD_NS
            if jpeg:
                data = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 98])[1].tobytes()
                out.write(RGB, "sensor_msgs/msg/CompressedImage", t, out.compressed(t, "cam", data, "jpeg"))
            else:
                out.write(RGB, "sensor_msgs/msg/Image", t, out.image(t, "cam", rgb, "rgb8"))
            out.write(INFO, "sensor_msgs/msg/CameraInfo", t, out.camera_info(t, "cam", d=d, model=model))
            out.write(DEPTH, "sensor_msgs/msg/Image", t, out.image(t, "cam", mm, "16UC1"))
    return path


def write_rgbd_bag(
    path: Path,
    kind: Kind,
    *,
    frames: int = 4,
    rgb_encoding: str = "rgb8",
    depth_encoding: str = "16UC1",
    depth_offset_ns: int = 4_000_000,
    depth_size: tuple[int, int] = (W, H),
    info_size: tuple[int, int] = (W, H),
    depth_frame: str = OPTICAL,
    tf: bool = False,
    odom: str | None = None,
    drop_depth: Sequence[int] = (),
    extra_topics: bool = True,
    info_zero: bool = False,
    tf_until_ns: int | None = None,
    empty_topic: str | None = None,
) -> Recording:
    """A recording of ``frames`` colour frames at 30 Hz, each with a depth frame
    ``depth_offset_ns`` later (none for the indices in ``drop_depth``), one CameraInfo per
    frame; optionally /tf_static + /tf (map -> odom -> base_link -> camera_link -> optical,
    odom -> base_link at 20 Hz) and odometry at 50 Hz with child frame ``odom``."""
    rec = Recording(path, kind)
    with open_bag(path, kind) as out:
        if tf or odom:
            static = [out.transform(T0_NS, "base_link", "camera_link", T_BASE_LINK),
                      out.transform(T0_NS, "camera_link", OPTICAL, T_LINK_OPTICAL)]
            out.write("/tf_static", "tf2_msgs/msg/TFMessage", T0_NS - 1_000_000, out.tf(static))
        span = frames * PERIOD_NS + 200_000_000
        if tf:
            for k in range(-2, span // 50_000_000 + 2):
                t = T0_NS + k * 50_000_000
                if tf_until_ns is not None and t > T0_NS + tf_until_ns:
                    break
                out.write("/tf", "tf2_msgs/msg/TFMessage", max(t, T0_NS - 2_000_000), out.tf([
                    out.transform(t, "map", "odom", T_MAP_ODOM),
                    out.transform(t, "odom", "base_link", base_motion(t))]))
        if odom is not None:
            for k in range(-2, span // 20_000_000 + 2):
                t = T0_NS + k * 20_000_000
                pose = base_motion(t) if odom == "base_link" else expected_camera_pose(t, world="odom")
                out.write("/odom", "nav_msgs/msg/Odometry", max(t, T0_NS - 2_000_000),
                          out.odometry(t, "odom", odom, pose))
        for i in range(frames):
            t = T0_NS + i * PERIOD_NS
            rgb, mm = frame_pixels(i)
            typ, msg = colour_message(out, t, rgb, rgb_encoding)
            out.write(RGB, typ, t, msg)
            out.write(INFO, "sensor_msgs/msg/CameraInfo", t,
                      out.camera_info(t, OPTICAL, w=info_size[0], h=info_size[1], zero=info_zero))
            rec.colour_stamps.append(t)
            rec.rgb.append(rgb)
            rec.mm.append(mm)
            if i in drop_depth:
                continue
            td = t + depth_offset_ns
            if depth_size != (W, H):
                mm = cv2.resize(mm, depth_size, interpolation=cv2.INTER_NEAREST)
            typ, msg = depth_message(out, td, mm, depth_encoding, depth_frame)
            out.write(DEPTH, typ, td, msg)
            rec.depth_stamps.append(td)
        if empty_topic is not None:
            out.conns[empty_topic] = out.writer.add_connection(empty_topic, "sensor_msgs/msg/Image",
                                                               typestore=out.ts)
        if extra_topics:
            out.write("/rosout_dummy", "std_msgs/msg/String", T0_NS,
                      out.ts.types["std_msgs/msg/String"](data="x"))
    return rec


# ---------------------------------------------------------------- rosbag2 layouts before Iron

#: offered_qos_profiles as Foxy/Galactic/Humble's recorder wrote them (rosbag2's own test
#: resources, e.g. humble:rosbag2_py/test/resources/talker/metadata.yaml)
LEGACY_QOS = ("- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 0\n"
              "    nsec: 0\n  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n"
              "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
              "  avoid_ros_namespace_conventions: false")
# the sqlite3 schema of rosbag2's SqliteStorage::initialize(): Foxy and Galactic (no schema table),
# Humble (schema_version 3 and a metadata table); none has message_definitions
_LEGACY_TABLES = {
    "foxy": ["CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,"
             "serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);"],
    "humble": ["CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);",
               "CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,"
               "metadata TEXT NOT NULL);",
               "CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,"
               "serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);"],
}
_MESSAGES_TABLE = ["CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,"
                   "timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
                   "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"]


def legacy_sqlite3(src: Path, dst: Path, *, distro: Literal["foxy", "galactic", "humble"],
                   metadata: bool = True, name: str | None = None) -> Path:
    """Copy ROS 2 bag ``src`` into folder ``dst`` as ``distro``'s recorder laid it out: its
    sqlite3 schema (no message definitions stored), CDR messages as they are, and (when
    ``metadata``) a metadata.yaml of that release (version 4, or 5 with ``files`` for Humble).
    Returns the folder (or the bare .db3 without metadata)."""
    import sqlite3

    from rosbags.highlevel import AnyReader

    dst.mkdir(parents=True)
    db = dst / f"{name or dst.name}_0.db3"
    con = sqlite3.connect(db)
    for stmt in _LEGACY_TABLES["humble" if distro == "humble" else "foxy"] + _MESSAGES_TABLE:
        con.execute(stmt)
    if distro == "humble":
        con.execute("INSERT INTO schema (schema_version, ros_distro) VALUES (?, ?)", (3, "humble"))
    topics: list[tuple[int, str, str, int]] = []
    t_min, t_max, n = None, None, 0
    with AnyReader([src]) as reader:
        ids = {}
        for c in reader.connections:
            if c.topic not in ids:
                ids[c.topic] = len(ids) + 1
                con.execute("INSERT INTO topics VALUES(?, ?, ?, ?, ?)",
                            (ids[c.topic], c.topic, c.msgtype, "cdr", LEGACY_QOS))
                topics.append((ids[c.topic], c.topic, c.msgtype, 0))
        counts = dict.fromkeys(ids.values(), 0)
        for c, t, raw in reader.messages():
            con.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)",
                        (ids[c.topic], t, bytes(raw)))
            counts[ids[c.topic]] += 1
            t_min = t if t_min is None else min(t_min, t)
            t_max, n = t if t_max is None else max(t_max, t), n + 1
    yml = None
    if metadata:
        version = 5 if distro == "humble" else 4
        lines = ["rosbag2_bagfile_information:", f"  version: {version}", "  storage_identifier: sqlite3",
                 "  relative_file_paths:", f"    - {db.name}", "  duration:",
                 f"    nanoseconds: {(t_max or 0) - (t_min or 0)}", "  starting_time:",
                 f"    nanoseconds_since_epoch: {t_min or 0}", f"  message_count: {n}",
                 "  topics_with_message_count:"]
        for tid, topic, typ, _ in topics:
            qos = LEGACY_QOS.replace("\n", "\\n")
            lines += ["    - topic_metadata:", f"        name: {topic}", f"        type: {typ}",
                      "        serialization_format: cdr", f'        offered_qos_profiles: "{qos}"',
                      f"      message_count: {counts[tid]}"]
        lines += ['  compression_format: ""', '  compression_mode: ""']
        if version >= 5:
            lines += ["  files:", f"    - path: {db.name}", "      starting_time:",
                      f"        nanoseconds_since_epoch: {t_min or 0}", "      duration:",
                      f"        nanoseconds: {(t_max or 0) - (t_min or 0)}", f"      message_count: {n}"]
        yml = "\n".join(lines) + "\n"
        (dst / "metadata.yaml").write_text(yml)
    if distro == "humble" and yml is not None:
        con.execute("INSERT INTO metadata (metadata_version, metadata) VALUES (?, ?)", (5, yml))
    con.commit()
    con.close()
    return dst if metadata else db


def import_rosbag_argv(bag: Path, out: Path, args: Sequence[str] = ()) -> list[str]:
    """``glassrecon import rosbag BAG OUT`` with the default RGB, depth and camera-info topics
    of :func:`write_rgbd_bag`; ``args`` (flag, value, flag, value, ...) replace a flag's value
    or are added."""
    argv = ["import", "rosbag", str(bag), str(out), "--rgb", RGB, "--depth", DEPTH, "--camera-info", INFO]
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    return argv
