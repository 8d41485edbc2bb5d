"""ROS 1 / ROS 2 (sqlite3, mcap) bags written by rosbags' own writers, imported: pixels,
meters, intrinsics, pairing, thinning, poses from tf and odometry, re-runs, and every error."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("rosbags.image")

from glassrecon_core.io.dataset import list_stems, load_sample, read_rgb  # noqa: E402
from glassrecon_core.io.importers.layout import RecordingError, stamp_stem  # noqa: E402
from glassrecon_core.io.importers.rosbag import import_rosbag  # noqa: E402
from glassrecon_core.nav.sequence import load_sequence, read_poses  # noqa: E402
from tests.bags import (  # noqa: E402
    DEPTH,
    INFO,
    KINDS,
    PERIOD_NS,
    RGB,
    T0_NS,
    D,
    K,
    Kind,
    bag_path,
    expected_camera_pose,
    open_bag,
    write_lens_bag,
    write_rgbd_bag,
)


def run(bag: Path, out: Path, **kw: Any) -> Any:
    return import_rosbag(bag, out, rgb_topic=kw.pop("rgb", RGB), depth_topic=kw.pop("depth", DEPTH),
                         camera_info_topic=kw.pop("info", INFO), **kw)


@pytest.mark.parametrize("kind", KINDS)
def test_import_each_bag_kind(tmp_path: Path, kind: Kind) -> None:
    rec = write_rgbd_bag(bag_path(tmp_path, kind), kind, frames=4)
    out = tmp_path / "out"
    rep = run(rec.path, out)
    stems = list_stems(out)
    assert stems == [stamp_stem(t) for t in rec.colour_stamps] == list(rep.written)
    for i, stem in enumerate(stems):
        s = load_sample(out, stem, require_mask=False)
        assert np.array_equal(s.rgb, rec.rgb[i])
        assert s.depth_scale == 1000.0
        assert np.array_equal(np.round(s.depth_m * 1000).astype(np.uint16), rec.mm[i])  # bit for bit
        assert (s.intrinsics.fx, s.intrinsics.fy, s.intrinsics.cx, s.intrinsics.cy) == K
        assert s.intrinsics.shape == (48, 64)
    js = json.loads((out / "intrinsics" / f"{stems[0]}.json").read_text())
    assert js["distortion"] == pytest.approx(D) and js["distortion_model"] == "plumb_bob"
    assert js["depth_scale"] == 1000.0
    r = json.loads((out / "import.json").read_text())
    assert r["bag"] == str(rec.path.resolve()) and r["format"] == ("ros1" if kind == "ros1" else "ros2")
    assert r["storage"] == {"ros1": "bag", "sqlite3": "sqlite3", "mcap": "mcap"}[kind]
    assert r["topics"]["rgb"] == {"name": RGB, "type": "sensor_msgs/msg/Image", "encoding": "rgb8",
                                  "frame_id": "camera_color_optical_frame", "messages": 4}
    assert r["topics"]["depth"]["encoding"] == "16UC1"
    assert r["message_types"]["/rosout_dummy"] == "std_msgs/msg/String"
    assert r["frame_id"] == "camera_color_optical_frame"
    f0 = r["frames"][stems[1]]
    assert f0["stamp_ns"] == rec.colour_stamps[1] and f0["depth_stamp_ns"] == rec.depth_stamps[1]
    assert f0["dt_ms"] == pytest.approx(4.0)
    assert r["counts"] | {} == r["counts"] and r["counts"]["kept"] == 4 and r["counts"]["unpaired"] == 0
    assert r["counts"]["skipped"] == 0
    assert not any(p.name.endswith(".tmp") for p in out.rglob("*"))


COLOURS = [("rgb8", "ros1"), ("bgr8", "sqlite3"), ("rgba8", "mcap"), ("bgra8", "ros1"),
           ("mono8", "sqlite3"), ("jpeg", "mcap"), ("png", "ros1")]


@pytest.mark.parametrize(("encoding", "kind"), COLOURS)
def test_colour_encodings(tmp_path: Path, encoding: str, kind: Kind) -> None:
    rec = write_rgbd_bag(bag_path(tmp_path, kind), kind, frames=2, rgb_encoding=encoding)
    out = tmp_path / "out"
    run(rec.path, out)
    stem = list_stems(out)[1]
    got = load_sample(out, stem, require_mask=False).rgb
    want = rec.rgb[1]
    if encoding == "mono8":
        grey = cv2.cvtColor(want, cv2.COLOR_RGB2GRAY)
        assert np.array_equal(got, np.dstack([grey] * 3))
    elif encoding == "jpeg":
        assert (out / "images" / f"{stem}.jpg").exists()  # the bag's own JPEG bytes, not re-encoded
        assert float(np.abs(got.astype(int) - want).mean()) < 4
    else:
        assert np.array_equal(got, want), encoding
    if encoding == "png":
        assert (out / "images" / f"{stem}.png").exists()
    r = json.loads((out / "import.json").read_text())
    assert r["topics"]["rgb"]["encoding"] == (f"rgb8; {encoding} compressed bgr8"
                                              if encoding in ("jpeg", "png") else encoding)


DEPTHS = [("16UC1", "mcap", 1000.0, 0.0), ("16UC1be", "ros1", 1000.0, 0.0),
          ("32FC1", "sqlite3", 4000.0, 0.000126), ("cd16", "ros1", 1000.0, 0.0),
          ("cd32", "mcap", 4000.0, 0.0015)]


@pytest.mark.parametrize(("encoding", "kind", "scale", "tol_m"), DEPTHS)
def test_depth_encodings(tmp_path: Path, encoding: str, kind: Kind, scale: float, tol_m: float) -> None:
    rec = write_rgbd_bag(bag_path(tmp_path, kind), kind, frames=2, depth_encoding=encoding)
    out = tmp_path / "out"
    rep = run(rec.path, out)
    assert rep.depth_scale == scale
    for i, stem in enumerate(list_stems(out)):
        s = load_sample(out, stem, require_mask=False)
        assert s.depth_scale == scale
        want = rec.mm[i].astype(np.float32) / 1000
        assert np.array_equal(s.depth_m == 0, want == 0)  # holes (0 / NaN) stay holes
        assert float(np.abs(s.depth_m - want).max()) <= tol_m + 1e-7, encoding
    js = json.loads((out / "intrinsics" / f"{list_stems(out)[0]}.json").read_text())
    assert js["depth_scale"] == scale


def test_pairing_skips_and_counts_unpaired_frames(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=5, drop_depth=[1, 3], depth_offset_ns=6_000_000)
    out = tmp_path / "out"
    rep = run(rec.path, out)
    assert rep.unpaired == 2
    assert list_stems(out) == [stamp_stem(rec.colour_stamps[i]) for i in (0, 2, 4)]
    r = json.loads((out / "import.json").read_text())
    assert r["counts"]["unpaired"] == 2 and r["counts"]["paired"] == 3
    assert all(f["dt_ms"] == pytest.approx(6.0) for f in r["frames"].values())
    # a tighter --max-dt pairs nothing: one clear error, nothing written
    with pytest.raises(RecordingError, match=r"within 5 ms \(the nearest are 6\.0 ms apart"):
        run(rec.path, tmp_path / "none", max_dt_s=0.005)
    assert not (tmp_path / "none").exists()


def test_every_hz_start_end(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=10, extra_topics=False)
    stamp = [stamp_stem(t) for t in rec.colour_stamps]
    r1 = run(rec.path, tmp_path / "every", every=3)
    assert list_stems(tmp_path / "every") == [stamp[i] for i in (0, 3, 6, 9)] and r1.thinned == 6
    run(rec.path, tmp_path / "hz", hz=10.0)
    assert list_stems(tmp_path / "hz") == [stamp[i] for i in (0, 3, 6, 9)]
    run(rec.path, tmp_path / "cut", start_s=0.05, end_s=0.2)
    assert list_stems(tmp_path / "cut") == [stamp[i] for i in (2, 3, 4, 5, 6)]  # bag time in [0.05, 0.2] s
    with pytest.raises(RecordingError, match="no messages between `start_s` and `end_s`"):
        run(rec.path, tmp_path / "late", start_s=100.0)
    with pytest.raises(RecordingError, match="`end_s`"):
        run(rec.path, tmp_path / "bad", start_s=1.0, end_s=0.5)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_poses_from_tf_chain_interpolated(tmp_path: Path, kind: Kind) -> None:
    rec = write_rgbd_bag(bag_path(tmp_path, kind), kind, frames=5, tf=True)
    out = tmp_path / "out"
    rep = run(rec.path, out, world_frame="map")
    assert rep.poses and not rep.unposed
    poses = read_poses(out)
    for t in rec.colour_stamps:  # 30 Hz frames between 20 Hz tf samples: interpolated
        assert np.allclose(poses[stamp_stem(t)], expected_camera_pose(t), atol=1e-6)
    seq = load_sequence(out)
    assert len(seq) == 5
    r = json.loads((out / "import.json").read_text())
    assert r["world_frame"] == "map" and r["camera_frame"] == "camera_color_optical_frame"
    assert r["topics"]["tf"]["names"] == ["/tf", "/tf_static"]


def test_frames_outside_the_tf_span_have_no_pose(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=6, tf=True, tf_until_ns=100_000_000)
    out = tmp_path / "out"
    rep = run(rec.path, out, world_frame="map")
    late = [stamp_stem(t) for t in rec.colour_stamps if t - T0_NS > 100_000_000]
    assert late and list(rep.unposed) == late
    assert set(read_poses(out)) == set(list_stems(out)) - set(late)
    assert json.loads((out / "import.json").read_text())["counts"]["unposed"] == len(late)


@pytest.mark.parametrize(("child", "kind"), [("base_link", "sqlite3"), ("camera_color_optical_frame",
                                                                        "ros1")])
def test_poses_from_odometry(tmp_path: Path, child: str, kind: Kind) -> None:
    rec = write_rgbd_bag(bag_path(tmp_path, kind), kind, frames=4, odom=child)
    out = tmp_path / "out"
    run(rec.path, out, odom_topic="/odom")
    poses = read_poses(out)
    for t in rec.colour_stamps:
        assert np.allclose(poses[stamp_stem(t)], expected_camera_pose(t, world="odom"), atol=1e-6)


def test_rerun_skips_frames_already_written(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=4, tf=True)
    out = tmp_path / "out"
    first = run(rec.path, out, world_frame="map")
    assert len(first.written) == 4
    again = run(rec.path, out, world_frame="map")
    assert again.written == () and len(again.present) == 4
    stems = list_stems(out)
    (out / "images" / f"{stems[2]}.png").unlink()  # an interrupted frame: files but no image
    (out / "poses" / f"{stems[3]}.txt").unlink()
    third = run(rec.path, out, world_frame="map")
    assert sorted(third.written) == [stems[2], stems[3]] and len(third.present) == 2
    assert list_stems(out) == stems
    r = json.loads((out / "import.json").read_text())
    assert set(r["frames"]) == set(stems) and r["counts"]["already_present"] == 2
    # a different bag into the same folder is refused
    other = write_rgbd_bag(tmp_path / "b.bag", "ros1", frames=2)
    with pytest.raises(RecordingError, match="another recording"):
        run(other.path, out)


def test_an_interrupted_first_import_is_resumed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C (or a crash) during the very first run: the next run into the same OUT finishes
    the import instead of refusing the folder as "not empty and holds no import.json"."""
    import glassrecon_core.io.importers.rosbag as rosbag_mod
    from glassrecon_core.io.importers.bagexport import frame_stamps

    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=6)
    out = tmp_path / "out"
    real, calls = rosbag_mod.write_frame, []

    def interrupted(*a: Any, **kw: Any) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(*a, **kw)

    monkeypatch.setattr(rosbag_mod, "write_frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run(rec.path, out, workers=1)
    monkeypatch.setattr(rosbag_mod, "write_frame", real)
    assert 0 < len(list_stems(out)) < 6
    with pytest.raises(RecordingError, match="did not finish"):  # not exported half-done
        frame_stamps(out)
    rep = run(rec.path, out)
    assert rep.kept == 6 and len(rep.present) == len(list_stems(out)) - len(rep.written)
    assert list_stems(out) == [stamp_stem(t) for t in rec.colour_stamps]
    r = json.loads((out / "import.json").read_text())
    assert "incomplete" not in r and len(r["frames"]) == 6
    other = write_rgbd_bag(tmp_path / "b.bag", "ros1", frames=2)
    with pytest.raises(RecordingError, match="another recording"):
        run(other.path, out)


def test_output_folder_must_be_empty_or_an_import(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=2)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("x")
    with pytest.raises(RecordingError, match="not empty"):
        run(rec.path, tmp_path / "busy")


# ---------------------------------------------------------------- errors: one line, nothing written


def _corrupt(tmp_path: Path, kind: Kind, how: str) -> Path:
    rec = write_rgbd_bag(bag_path(tmp_path, kind, "src"), kind, frames=3)
    if kind == "ros1":
        dst = tmp_path / "bad.bag"
        data = rec.path.read_bytes()
        dst.write_bytes(data[: len(data) * 2 // 3] if how == "truncated" else b"#ROSBAG V2.0\n" + bytes(500))
        return dst
    dst = tmp_path / f"bad_{kind}"
    shutil.copytree(rec.path, dst)
    f = next(p for p in dst.iterdir() if p.suffix in (".db3", ".mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) * 2 // 3] if how == "truncated" else bytes(len(data)))
    return dst


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("how", ["truncated", "corrupt"])
def test_corrupt_or_truncated_bag(tmp_path: Path, kind: Kind, how: str) -> None:
    bag = _corrupt(tmp_path, kind, how)
    with pytest.raises(RecordingError, match="cannot read the bag, it is corrupt or truncated") as exc:
        run(bag, tmp_path / "out")
    assert "\n" not in str(exc.value) and str(bag) in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_missing_and_non_bags(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="bag not found"):
        run(tmp_path / "nope.bag", tmp_path / "out")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(RecordingError, match="not a bag"):
        run(tmp_path / "notes.txt", tmp_path / "out")
    (tmp_path / "folder").mkdir()
    with pytest.raises(RecordingError, match="no metadata.yaml"):
        run(tmp_path / "folder", tmp_path / "out")
    # a ROS 2 bag: its metadata.yaml names the folder; without one its storage file is read directly
    rec = write_rgbd_bag(tmp_path / "r2", "mcap", frames=2)
    assert len(run(rec.path / "metadata.yaml", tmp_path / "ok").written) == 2
    (rec.path / "metadata.yaml").unlink()
    assert len(run(rec.path / "r2.mcap", tmp_path / "bare").written) == 2
    assert len(run(rec.path, tmp_path / "bare_folder").written) == 2
    shutil.copy(rec.path / "r2.mcap", rec.path / "r3.mcap")
    with pytest.raises(RecordingError, match=r"no metadata.yaml\); it holds r2.mcap, r3.mcap: name one"):
        run(rec.path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


ERRORS = [
    ("unknown topic", dict(), dict(rgb="/camera/rgb"),
     r"no topic '/camera/rgb' \(colour\); the bag's topics: .*/camera/color/image_raw "
     r"\(sensor_msgs/msg/Image, 3 msgs\)"),
    ("wrong type", dict(), dict(rgb="/rosout_dummy"),
     r"topic '/rosout_dummy' \(colour\) is std_msgs/msg/String, expected sensor_msgs/msg/Image or "
     r"sensor_msgs/msg/CompressedImage"),
    ("empty topic", dict(empty_topic="/camera/empty"), dict(depth="/camera/empty"),
     r"topic '/camera/empty' \(depth\) has no messages"),
    ("unregistered size", dict(depth_size=(32, 24)), dict(),
     r"depth '.*' is 32x24 but colour '.*' is 64x48: depth must be registered.*aligned_depth_to_color"),
    ("unregistered frame", dict(depth_frame="camera_depth_optical_frame"), dict(),
     r"in frame 'camera_depth_optical_frame'.*`assume_registered`.*depth_registered"),
    ("camera info size", dict(info_size=(640, 480)), dict(), r"camera info '.*' is for 640x480 but colour"),
    ("uncalibrated", dict(info_zero=True), dict(), r"uncalibrated \(K is all zeros\)"),
    ("colour encoding", dict(rgb_encoding="yuv422"), dict(),
     r"/camera/color/image_raw: unsupported colour encoding 'yuv422'"),
    ("depth encoding", dict(depth_encoding="mono16"), dict(),
     r"/camera/aligned_depth_to_color/image_raw: unsupported depth encoding 'mono16'"),
    ("tf frame", dict(tf=True), dict(world_frame="world"),
     r"tf has no frame 'world' \(frames in /tf and /tf_static: base_link, camera_color_optical_frame"),
    ("no tf", dict(), dict(world_frame="map"), r"`world_frame` needs /tf or /tf_static"),
    ("same topics", dict(), dict(depth=RGB), r"three different topics"),
]


@pytest.mark.parametrize(("name", "bag_kw", "run_kw", "message"), ERRORS, ids=[e[0] for e in ERRORS])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path, name: str, bag_kw: dict[str, Any],
                                                  run_kw: dict[str, Any], message: str) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3, **bag_kw)
    with pytest.raises(RecordingError, match=message) as exc:
        run(rec.path, tmp_path / "out", **run_kw)
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "out").exists()


def test_registered_depth_in_another_frame_is_accepted_when_asked(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=2, depth_frame="camera_depth_optical_frame")
    rep = run(rec.path, tmp_path / "out", assume_registered=True)
    assert len(rep.written) == 2


def test_compressed_depth_rvl_is_named(tmp_path: Path) -> None:
    with open_bag(tmp_path / "a.bag", "ros1") as out:
        for i in range(2):
            t = T0_NS + i * PERIOD_NS
            rgb = np.zeros((48, 64, 3), np.uint8)
            out.write(RGB, "sensor_msgs/msg/Image", t, out.image(t, "cam", rgb, "rgb8"))
            out.write(INFO, "sensor_msgs/msg/CameraInfo", t, out.camera_info(t, "cam"))
            out.write(DEPTH, "sensor_msgs/msg/CompressedImage", t,
                      out.compressed(t, "cam", b"\0" * 40, "16UC1; compressedDepth rvl"))
    with pytest.raises(RecordingError, match=r"unsupported depth format '16UC1; compressedDepth rvl'"):
        run(tmp_path / "a.bag", tmp_path / "out")


def test_padded_rows_and_a_bad_frame_mid_stream(tmp_path: Path) -> None:
    """Rows with padding (step > width * 3) decode right; a frame that changes size half-way
    is skipped and counted, the others are written."""
    with open_bag(tmp_path / "a.bag", "ros1") as out:
        for i in range(3):
            t = T0_NS + i * PERIOD_NS
            rgb = np.full((48, 64, 3), 10 * i, np.uint8)
            rgb[:, :, 1] = np.arange(64, dtype=np.uint8)[None, :]
            size = (24, 32) if i == 1 else (48, 64)
            colour = out.image(t, "cam", cv2.resize(rgb, size[::-1]), "rgb8", pad=8)
            out.write(RGB, "sensor_msgs/msg/Image", t, colour)
            out.write(INFO, "sensor_msgs/msg/CameraInfo", t, out.camera_info(t, "cam"))
            depth = out.image(t, "cam", np.full((48, 64), 900, np.uint16), "16UC1")
            out.write(DEPTH, "sensor_msgs/msg/Image", t, depth)
    rep = run(tmp_path / "a.bag", tmp_path / "out")
    assert len(rep.written) == 2 and len(rep.skipped) == 1
    assert "32x24" in rep.skipped[0][1]
    got = read_rgb(tmp_path / "out" / "images" / f"{rep.written[1]}.png")
    assert np.array_equal(got[..., 1], np.broadcast_to(np.arange(64), (48, 64)))  # every row, not shifted
    assert (got[..., 0] == 20).all()


@pytest.mark.parametrize("distro", ["foxy", "galactic", "humble"])
@pytest.mark.parametrize("metadata", [True, False])
def test_bags_without_stored_definitions(tmp_path: Path, distro: str, metadata: bool) -> None:
    """issue 21: rosbag2 sqlite3 before it stored definitions (Foxy, Galactic, Humble's default)
    was refused as corrupt; its types now come from the distribution's typestore."""
    import sqlite3

    from tests.bags import legacy_sqlite3

    rec = write_rgbd_bag(tmp_path / "src", "sqlite3", frames=3, depth_encoding="cd16")
    bag = legacy_sqlite3(rec.path, tmp_path / "legacy", distro=distro, metadata=metadata)  # type: ignore[arg-type]
    db = bag if not metadata else next(bag.glob("*.db3"))
    tables = {r[0] for r in sqlite3.connect(db).execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert "message_definitions" not in tables and ("schema" in tables) == (distro == "humble")
    rep = run(bag, tmp_path / "out", distro=distro)
    assert len(rep.written) == 3
    s = load_sample(tmp_path / "out", rep.written[1], require_mask=False)
    assert np.array_equal(s.rgb, rec.rgb[1])
    assert np.array_equal(np.round(s.depth_m * 1000).astype(np.uint16), rec.mm[1])
    r = rep.record
    assert r["distro"] == distro and "sensor_msgs/msg/Image" in r["types_from_distro"]
    assert r["storage"] == "sqlite3" and r["format"] == "ros2"
    if not metadata:  # the bare .db3 is read directly
        assert r["bag"] == str(db.resolve())


def test_a_layout_that_does_not_match_says_so(tmp_path: Path) -> None:
    from tests.bags import legacy_sqlite3

    rec = write_rgbd_bag(tmp_path / "src", "sqlite3", frames=2)
    bag = legacy_sqlite3(rec.path, tmp_path / "legacy", distro="humble")
    # ROS 2 CDR read with ROS 1 noetic's layouts (a Header with seq, CameraInfo's D/K/R/P)
    with pytest.raises(RecordingError, match=r"does not match the noetic layout of sensor_msgs/msg/.*"
                                             r"read it with the distro it was recorded with") as err:
        run(bag, tmp_path / "out", distro="noetic")
    assert "\n" not in str(err.value) and not (tmp_path / "out").exists()
    with pytest.raises(RecordingError, match="unknown ROS distribution 'rolling'"):
        run(bag, tmp_path / "out", distro="rolling")


def test_depth_scale_is_taken_and_an_implausible_one_warned(tmp_path: Path) -> None:
    rec = write_rgbd_bag(tmp_path / "b.bag", "ros1", frames=2)  # 16UC1 ~1.0-1.7 m in mm
    rep = run(rec.path, tmp_path / "a", depth_scale=4000.0)
    s = load_sample(tmp_path / "a", rep.written[0], require_mask=False)
    assert s.depth_scale == 4000.0 and rep.record["depth_scale_from"] == "stated"
    assert np.array_equal(np.round(s.depth_m * 4000).astype(np.uint16), rec.mm[0])  # units bit for bit
    assert rep.warnings == ()
    rep = run(rec.path, tmp_path / "b", depth_scale=10.0)
    assert len(rep.warnings) == 1 and "likely depth_scale 1000" in rep.warnings[0]
    assert rep.record["warnings"] == list(rep.warnings)
    assert run(rec.path, tmp_path / "c").warnings == ()


def _huge_png() -> bytes:
    """A PNG of a 20000x20000 RGB image (1.2 GB of pixels, streamed into zlib, never held; level 1
    for speed: ~5 MB; the issue's 1.2 MB is level 9, benchmarks/bench_import.py --hostile)."""
    import struct
    import zlib

    w = h = 20000
    z = zlib.compressobj(1)
    row = b"\x00" + bytes(3 * w)
    raw = b"".join(z.compress(row) for _ in range(h)) + z.flush()

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", raw) + chunk(b"IEND", b""))


def test_compressed_images_are_checked_against_their_header_before_decoding(tmp_path: Path) -> None:
    import time
    import tracemalloc

    huge = _huge_png()
    assert len(huge) < 10_000_000
    bag = tmp_path / "huge.bag"
    with open_bag(bag, "ros1") as out:
        for i in range(2):
            t = T0_NS + i * PERIOD_NS
            out.write(RGB, "sensor_msgs/msg/CompressedImage", t, out.compressed(t, "cam", huge, "png"))
            out.write(INFO, "sensor_msgs/msg/CameraInfo", t, out.camera_info(t, "cam"))
            out.write(DEPTH, "sensor_msgs/msg/Image", t,
                      out.image(t, "cam", np.ones((48, 64), np.uint16), "16UC1"))
    with pytest.raises(RecordingError):  # warm up: rosbags builds its type stores once
        run(bag, tmp_path / "out")
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(RecordingError, match=r"header says 20000x20000, the camera info and stream are 64x48 "
                                             r"\(not decoded\)"):
        run(bag, tmp_path / "out")
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert dt < 2.0 and peak < 50_000_000, (dt, peak)  # before: 2.4 GB and ~10 s
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- lens distortion

#: model -> D of a strongly distorted lens (a few pixels at the 64x48 image's edges)
LENSES = {
    "plumb_bob": [-0.3, 0.08, 0.002, -0.001, 0.0],
    "rational_polynomial": [-0.25, 0.05, 0.001, 0.002, 0.01, 0.02, -0.01, 0.005],
    "equidistant": [-0.15, 0.05, -0.02, 0.005],
}


def _distort(model: str, d: list[float], x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lens model of ROS's CameraInfo (REP 104 / image_geometry), written out here: the
    distorted normalised coordinates of pinhole ones."""
    r2 = x * x + y * y
    if model == "equidistant":
        r = np.sqrt(r2)
        th = np.arctan(r)
        thd = th * (1 + d[0] * th**2 + d[1] * th**4 + d[2] * th**6 + d[3] * th**8)
        s = np.where(r > 1e-12, thd / np.maximum(r, 1e-12), 1.0)
        return x * s, y * s
    k1, k2, p1, p2, k3, *rest = d
    k4, k5, k6 = (rest + [0.0, 0.0, 0.0])[:3]
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    return (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)


def _source_pixels(model: str, d: list[float], u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where pinhole pixel (u, v) of camera K was seen in the distorted image."""
    fx, fy, cx, cy = K
    xd, yd = _distort(model, d, (u - cx) / fx, (v - cy) / fy)
    return fx * xd + cx, fy * yd + cy


def _pinhole_of_distorted(model: str, d: list[float], u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray,
                                                                                          np.ndarray]:
    """Where distorted pixel (u, v) lands in the pinhole image (the model inverted by fixed-point
    iteration; OpenCV is not used to make the test's input)."""
    fx, fy, cx, cy = K
    xd, yd = (u - cx) / fx, (v - cy) / fy
    x, y = xd.copy(), yd.copy()
    for _ in range(200):
        fx_, fy_ = _distort(model, d, x, y)
        x, y = x + (xd - fx_), y + (yd - fy_)
    return fx * x + cx, fy * y + cy


LINE_V = 39.0  # the line's row in the pinhole image: far from the centre, where a lens bends it most


def _line(v: np.ndarray) -> np.ndarray:
    """A horizontal bright band 3 px high (anti-aliased) at LINE_V, as a function of the row."""
    return np.clip(2.0 - np.abs(v - LINE_V), 0.0, 1.0) * 250.0


def _line_rows(img: np.ndarray) -> np.ndarray:
    """Per column the intensity-weighted row of the band (NaN where a column has none)."""
    g = img.astype(np.float64).mean(axis=2) if img.ndim == 3 else img.astype(np.float64)
    rows = np.arange(g.shape[0], dtype=np.float64)[:, None]
    g = np.where(np.abs(rows - LINE_V) < 8, g, 0.0)
    with np.errstate(invalid="ignore"):
        return np.asarray((g * rows).sum(axis=0) / g.sum(axis=0))


def _distorted_bag(path: Path, model: str, d: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """A bag of two frames from a distorted camera: colour (a world-straight line, drawn curved
    by the lens) and depth whose every pixel has its own value (500 + v * 64 + u mm: a value
    says which pixel of the frame it is)."""
    vv, uu = np.mgrid[0:48, 0:64].astype(np.float64)
    _, pv = _pinhole_of_distorted(model, d, uu, vv)
    grey = np.round(_line(pv)).astype(np.uint8)
    rgb = np.dstack([grey, grey, grey])
    mm = (500 + vv * 64 + uu).astype(np.uint16)
    write_lens_bag(path, d=d, model=model, rgb=rgb, mm=mm)
    return rgb, mm


@pytest.mark.parametrize("model", list(LENSES))
def test_a_distorted_camera_info_is_undistorted_at_import(tmp_path: Path, model: str) -> None:
    """The CameraInfo's lens distortion is removed: a straight line the lens drew curved comes
    out straight, each depth pixel is the nearest reading of where the lens saw it (no value
    invented), the intrinsics JSON is pinhole (no distortion) and import.json records it."""
    d = LENSES[model]
    rgb, mm = _distorted_bag(tmp_path / "lens.bag", model, d)
    bent = _line_rows(rgb)
    assert np.nanmax(bent) - np.nanmin(bent) > 1.5  # the input line is visibly curved
    out = tmp_path / "out"
    rep = run(tmp_path / "lens.bag", out)
    assert len(rep.written) == 2
    stem = list_stems(out)[0]
    s = load_sample(out, stem, require_mask=False)
    # colour: the line is straight (and where the pinhole camera puts it) across the image
    rows = _line_rows(s.rgb)[6:-6]
    assert np.all(np.isfinite(rows)) and np.abs(rows - LINE_V).max() < 0.35
    vv, uu = np.mgrid[0:48, 0:64].astype(np.float64)
    want = _line(vv)
    mass = s.rgb[..., 0].astype(np.float64).sum(axis=0)[6:-6]  # the band's brightness, kept
    assert np.abs(mass / want.sum(axis=0)[6:-6] - 1).max() < 0.1
    # depth: nearest, bit for bit; each value names the pixel it came from
    got = np.round(s.depth_m * s.depth_scale).astype(np.int64)
    assert s.depth_scale == 1000.0
    su, sv = _source_pixels(model, d, uu, vv)
    inside = (su > -0.5 + 1e-3) & (su < 63.5 - 1e-3) & (sv > -0.5 + 1e-3) & (sv < 47.5 - 1e-3)
    edge = (np.abs(su - np.round(su)) > 0.5 - 1e-3) | (np.abs(sv - np.round(sv)) > 0.5 - 1e-3)
    assert set(np.unique(got[got > 0]).tolist()) <= set(mm.reshape(-1).tolist())  # only real readings
    assert np.all(got[~inside & ~edge] == 0)  # seen outside the frame: no reading
    ok = inside & (got > 0)
    assert ok.sum() > 0.8 * got.size
    src = got[ok] - 500
    assert np.abs(src % 64 - su[ok]).max() <= 0.5 + 1e-3 and np.abs(src // 64 - sv[ok]).max() <= 0.5 + 1e-3
    assert not np.array_equal(got, mm.astype(np.int64))  # it moved (the old import copied it)
    # the intrinsics: the pinhole camera of the same K, the distortion recorded as removed
    js = json.loads((out / "intrinsics" / f"{stem}.json").read_text())
    assert "distortion" not in js and "distortion_model" not in js
    assert (js["fx"], js["fy"], js["cx"], js["cy"]) == K
    assert js["undistorted"]["distortion_model"] == model
    assert js["undistorted"]["distortion"] == pytest.approx(d)
    assert "bilinear" in js["undistorted"]["method"] and "nearest" in js["undistorted"]["method"]
    r = json.loads((out / "import.json").read_text())
    assert r["intrinsics"]["undistorted"] == js["undistorted"] and "distortion" not in r["intrinsics"]


def test_a_distorted_jpeg_stream_is_undistorted_and_written_as_png(tmp_path: Path) -> None:
    """A CompressedImage colour stream cannot keep the bag's bytes when it is undistorted: it is
    decoded, undistorted and written as PNG, like the raw stream."""
    d = LENSES["plumb_bob"]
    rgb, mm = _distorted_bag(tmp_path / "raw.bag", "plumb_bob", d)
    write_lens_bag(tmp_path / "jpeg.bag", d=d, model="plumb_bob", rgb=rgb, mm=mm, jpeg=True)
    run(tmp_path / "raw.bag", tmp_path / "a")
    run(tmp_path / "jpeg.bag", tmp_path / "b")
    stem = list_stems(tmp_path / "b")[0]
    assert (tmp_path / "b" / "images" / f"{stem}.png").exists()
    assert not (tmp_path / "b" / "images" / f"{stem}.jpg").exists()
    a = load_sample(tmp_path / "a", stem, require_mask=False).rgb.astype(np.float64)
    b = load_sample(tmp_path / "b", stem, require_mask=False).rgb.astype(np.float64)
    assert np.abs(a - b).mean() < 2.0 and np.abs(b - rgb).mean() > 3 * np.abs(a - b).mean()
    rows = _line_rows(b.astype(np.uint8))[6:-6]
    assert np.abs(rows - LINE_V).max() < 0.5


def test_a_zero_distortion_is_copied_and_rectified_images_are_not_undistorted(tmp_path: Path) -> None:
    """D all zero (a pinhole camera): pixels bit for bit, as before. With --intrinsics-from P
    the images are rectified already: copied, nothing undistorted."""
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=2)
    run(rec.path, tmp_path / "zero")
    s = load_sample(tmp_path / "zero", list_stems(tmp_path / "zero")[0], require_mask=False)
    assert np.array_equal(s.rgb, rec.rgb[0])
    assert "undistorted" not in json.loads((tmp_path / "zero" / "import.json").read_text())["intrinsics"]
    rgb, mm = _distorted_bag(tmp_path / "lens.bag", "plumb_bob", LENSES["plumb_bob"])
    run(tmp_path / "lens.bag", tmp_path / "rect", intrinsics_from="P")
    s = load_sample(tmp_path / "rect", list_stems(tmp_path / "rect")[0], require_mask=False)
    assert np.array_equal(s.rgb, rgb) and np.array_equal(np.round(s.depth_m * 1000).astype(np.uint16), mm)


@pytest.mark.parametrize(("model", "d", "match"), [
    ("fov", [0.9, 0.0, 0.0, 0.0, 0.0], r"camera info '/camera/color/camera_info': distortion model 'fov' "
                                        r"cannot be removed \(supported: plumb_bob, "),
    ("equidistant", [0.1, 0.0, 0.0, 0.0, 0.0], r"an equidistant \(fisheye\) model has 4 coefficients, got 5"),
    ("plumb_bob", [0.1, 0.0, 0.0], r"plumb_bob with 3 coefficients is not an OpenCV model"),
])
def test_a_distortion_that_cannot_be_removed_is_one_line_and_writes_nothing(
        tmp_path: Path, model: str, d: list[float], match: str) -> None:
    write_lens_bag(tmp_path / "x.bag", d=d, model=model)
    with pytest.raises(RecordingError, match=match) as exc:
        run(tmp_path / "x.bag", tmp_path / "out")
    assert "\n" not in str(exc.value)
    assert not (tmp_path / "out").exists()
