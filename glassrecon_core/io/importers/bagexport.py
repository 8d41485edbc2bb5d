"""Corrected depth back into a bag, beside the original recording.

Every frame of a sequence that has a corrected depth (``corrected_depths/<stem>.png``, from
``glassrecon correct``) becomes a ``sensor_msgs/Image`` 16UC1 (millimeters, 0 = none) on one
topic and a ``sensor_msgs/CameraInfo`` on another, both stamped with the frame's original
stamp and frame id (from ``import.json``; a TUM-style ``rgb.txt`` gives stamps too), and
written with rosbags' own writers: ROS 1 ``.bag`` or a ROS 2 bag folder (sqlite3 or mcap).
The bag is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.dataset import list_stems, load_sample, read_depth_png, sample_paths
from glassrecon_core.nav.sequence import CORRECTED_DIR, TUM_RGB, corrected_depth_path

from .layout import IMPORT_FILE, BagsExtraMissing, RecordingError, output_errors, read_import_record
from .tum import stamp_text_ns

__all__ = ["BagFormat", "ExportReport", "Storage", "export_depth_bag", "frame_stamps"]

BagFormat = Literal["ros1", "ros2"]
Storage = Literal["sqlite3", "mcap"]


@dataclass(frozen=True)
class ExportReport:
    """out: the bag written; written: stems exported, in time order; missing: stems without a
    corrected depth (left out); topic, camera_info_topic; format, storage."""

    out: Path
    written: tuple[str, ...]
    missing: tuple[str, ...]
    topic: str
    camera_info_topic: str
    format: str
    storage: str


def frame_stamps(root: str | Path) -> tuple[dict[str, int], str]:
    """(stem -> stamp in ns, frame id) of a sequence: from ``import.json``, else ``rgb.txt``
    (frame id empty). RecordingError when neither is there."""
    r = Path(root)
    rec = read_import_record(r)
    if rec is not None:
        if rec.get("incomplete"):
            raise RecordingError(f"{r / IMPORT_FILE}: the import into {r} did not finish; run the same "
                                 "glassrecon import again to complete it")
        frames = rec.get("frames")
        if not isinstance(frames, dict):
            raise RecordingError(f"{r / IMPORT_FILE}: has no 'frames'")
        out: dict[str, int] = {}
        for stem, f in frames.items():
            if isinstance(f, dict) and isinstance(f.get("stamp_ns"), int):
                out[stem] = int(f["stamp_ns"])
        return out, str(rec.get("frame_id") or "")
    p = r / TUM_RGB
    if p.is_file():
        out = {}
        for line in p.read_text(encoding="utf-8").splitlines():
            s = line.split("#", 1)[0].split()
            if len(s) >= 2:
                try:
                    t_ns = stamp_text_ns(s[0])
                except ValueError:
                    raise RecordingError(f"{p}: timestamp is not a number: {s[0]!r}") from None
                if t_ns >= 0:
                    out[Path(s[1]).stem] = t_ns
        return out, ""
    raise RecordingError(f"{r}: no {IMPORT_FILE} (written by glassrecon import) or {TUM_RGB}: "
                         "the frames' stamps are unknown")


def _types(fmt: BagFormat) -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise BagsExtraMissing(
            "ROS bag support needs the optional extra 'bags' (rosbags, rosbags-image): "
            f"pip install 'glassrecon[bags]' ({exc.name or exc} is missing)") from None
    return get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)


def _header(ts: Any, stamp_ns: int, frame_id: str, seq: int) -> Any:
    t = ts.types
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    hdr = t["std_msgs/msg/Header"]
    if "seq" in hdr.__dataclass_fields__:
        return hdr(seq=seq, stamp=stamp, frame_id=frame_id)
    return hdr(stamp=stamp, frame_id=frame_id)


def _camera_info(ts: Any, header: Any, intr: Any, distortion: list[float], model: str) -> Any:
    cls = ts.types["sensor_msgs/msg/CameraInfo"]
    fields = cls.__dataclass_fields__
    up = "K" in fields  # ROS 1 names K, D, R, P
    k = intr.K.reshape(-1)
    p = np.zeros(12)
    p[[0, 2, 5, 6, 10]] = [intr.fx, intr.cx, intr.fy, intr.cy, 1.0]
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                       do_rectify=False)
    arrays = {"D": np.asarray(distortion, dtype=np.float64), "K": k.astype(np.float64),
              "R": np.eye(3).reshape(-1), "P": p}
    kw = {(n if up else n.lower()): v for n, v in arrays.items()}
    return cls(header=header, height=intr.height, width=intr.width, distortion_model=model,
               binning_x=0, binning_y=0, roi=roi, **kw)


def _image(ts: Any, header: Any, mm: np.ndarray) -> Any:
    cls = ts.types["sensor_msgs/msg/Image"]
    h, w = mm.shape
    data = np.ascontiguousarray(mm.astype("<u2")).view(np.uint8).reshape(-1)
    return cls(header=header, height=h, width=w, encoding="16UC1", is_bigendian=0, step=2 * w, data=data)


def export_depth_bag(
    sequence: str | Path,
    out: str | Path,
    *,
    topic: str = "/camera/depth_corrected/image",
    camera_info_topic: str | None = None,
    fmt: BagFormat = "ros1",
    storage: Storage = "sqlite3",
    corrected_dir: str | Path | None = None,
    frame_id: str | None = None,
    overwrite: bool = False,
    on_progress: Callable[[int, int], None] | None = None,
) -> ExportReport:
    """Write the corrected depth of every frame of ``sequence`` to bag ``out``.

    topic: the Image topic; camera_info_topic: the CameraInfo topic (default: ``topic`` with a
    trailing ``/image``, ``/image_raw``, ``/image_rect`` or ``/image_rect_raw`` replaced
    by ``/camera_info``, else ``topic + "/camera_info"``). fmt ``ros1`` (``out`` is a .bag
    file) or ``ros2`` (a folder, ``storage`` sqlite3 or mcap). Depth is rounded to
    millimeters; beyond 65.535 m it is 0. frame_id: overrides import.json's. Frames without
    a corrected depth are left out and listed; none at all is an error."""
    if fmt not in ("ros1", "ros2"):
        raise RecordingError(f"`fmt` must be ros1 or ros2, got {fmt!r}")
    if storage not in ("sqlite3", "mcap"):
        raise RecordingError(f"`storage` must be sqlite3 or mcap, got {storage!r}")
    for name, t in (("topic", topic), ("camera_info_topic", camera_info_topic)):
        if t is not None and (not t.startswith("/") or " " in t or t.endswith("/") or "//" in t):
            raise RecordingError(f"`{name}` must be an absolute ROS topic name such as /camera/depth, "
                                 f"got {t!r}")
    if camera_info_topic is None:
        base = topic
        for suffix in ("/image_raw", "/image_rect_raw", "/image_rect", "/image"):
            if base.endswith(suffix) and len(base) > len(suffix):
                base = base[: -len(suffix)]
                break
        camera_info_topic = f"{base}/camera_info"
    if camera_info_topic == topic:
        raise RecordingError("the depth and camera info topics must differ")
    root = Path(sequence)
    if not root.is_dir():
        raise RecordingError(f"sequence folder not found: {root}")
    dest = Path(out)
    if fmt == "ros1" and dest.suffix != ".bag":
        raise RecordingError(f"{dest}: a ROS 1 bag is a .bag file (name it {dest.name}.bag)")
    if dest.exists() and not overwrite:
        raise RecordingError(f"{dest} exists (use `overwrite` to replace it)")
    _check_replaceable(dest, fmt, root, corrected_dir)
    stamps, rec_frame = frame_stamps(root)
    fid = rec_frame if frame_id is None else frame_id
    stems = list_stems(root)
    missing = [s for s in stems if not corrected_depth_path(root, s, out_dir=corrected_dir).exists()]
    have = [s for s in stems if s not in set(missing)]
    no_stamp = [s for s in have if s not in stamps]
    if no_stamp:
        raise RecordingError(f"{root}: frame '{no_stamp[0]}' has no stamp in {IMPORT_FILE} ({len(no_stamp)} "
                             "frames lack one)")
    if not have:
        cdir = Path(corrected_dir) if corrected_dir is not None else root / CORRECTED_DIR
        raise RecordingError(f"{cdir}: no corrected depth for any frame (run glassrecon correct first)")
    have.sort(key=lambda s: (stamps[s], s))
    ts = _types(fmt)
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer as Writer1
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

    with output_errors(dest):
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp_dir = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".partial", dir=dest.parent))
    tmp = tmp_dir / dest.name
    try:
        if fmt == "ros1":
            writer: Any = Writer1(tmp)
        else:
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer = Writer2(tmp, version=9, storage_plugin=plugin)
        ser = ts.serialize_ros1 if fmt == "ros1" else ts.serialize_cdr
        img_t, info_t = "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"
        with writer:
            c_img = writer.add_connection(topic, img_t, typestore=ts)
            c_info = writer.add_connection(camera_info_topic, info_t, typestore=ts)
            for n, stem in enumerate(have):
                s = load_sample(root, stem, require_mask=False)
                d = read_depth_png(corrected_depth_path(root, stem, out_dir=corrected_dir), s.depth_scale)
                if d.shape != s.shape:
                    raise RecordingError(f"{stem}: corrected depth is {d.shape[1]}x{d.shape[0]} but "
                                         "the frame "
                                         f"is {s.shape[1]}x{s.shape[0]}")
                mm = np.where(np.isfinite(d) & (d > 0), np.round(d.astype(np.float64) * 1000.0), 0.0)
                mm = np.where(mm > 65535, 0.0, mm).astype(np.uint16)
                raw_intr = _intrinsics_json(sample_paths(root, stem).intrinsics)
                dist = raw_intr.get("distortion")
                dist_l = [float(v) for v in dist] if isinstance(dist, list) else []
                model = str(raw_intr.get("distortion_model") or "plumb_bob")
                if not dist_l:
                    dist_l = [0.0] * 5
                hdr = _header(ts, stamps[stem], fid, n)
                t_ns = int(stamps[stem])
                writer.write(c_img, t_ns, ser(_image(ts, hdr, mm), img_t))
                writer.write(c_info, t_ns, ser(_camera_info(ts, hdr, s.intrinsics, dist_l, model), info_t))
                if on_progress is not None:
                    on_progress(n + 1, len(have))
        if dest.exists():
            if dest.is_dir():
                shutil.rmtree(dest)
            else:
                dest.unlink()
        os.replace(tmp, dest)
    except GlassReconError:
        raise
    except Exception as exc:  # noqa: BLE001 - a writer failure
        raise RecordingError(f"{dest}: could not write the bag ({exc})") from None
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)
    return ExportReport(out=dest, written=tuple(have), missing=tuple(missing), topic=topic,
                        camera_info_topic=camera_info_topic, format=fmt,
                        storage="bag" if fmt == "ros1" else storage)


def _check_replaceable(dest: Path, fmt: BagFormat, root: Path, corrected_dir: str | Path | None) -> None:
    """RecordingError unless writing (and, with --overwrite, replacing) ``dest`` leaves the
    sequence alone and replaces only a bag: OUT may not be the sequence, hold it, or hold its
    corrected depth, nor be the bag it was imported from; an existing ROS 1 OUT must be a
    file, a ROS 2 OUT a bag folder (metadata.yaml) or an empty folder."""
    d = dest.resolve()
    for what, p in (("the sequence", root), ("the corrected depth", corrected_dir)):
        if p is None:
            continue
        q = Path(p).resolve()
        if q == d or d in q.parents:
            raise RecordingError(f"{dest}: the bag would replace {what} ({p}); write it elsewhere")
    if not dest.exists():
        return
    try:
        rec = read_import_record(root) or {}
    except RecordingError:
        rec = {}
    src = rec.get("bag") if rec.get("source") == "rosbag" else None
    if isinstance(src, str) and Path(src).resolve() == d:
        raise RecordingError(f"{dest}: is the recording {root} was imported from; not replaced "
                             "(write the corrected depth beside it)")
    if fmt == "ros1" and not dest.is_file():
        raise RecordingError(f"{dest} exists and is not a bag file; not replaced")
    if fmt == "ros2" and not (dest.is_dir() and ((dest / "metadata.yaml").is_file() or
                                                 not any(dest.iterdir()))):
        raise RecordingError(f"{dest} exists and is not a ROS 2 bag folder (no metadata.yaml); "
                             "not replaced")


def _intrinsics_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}
