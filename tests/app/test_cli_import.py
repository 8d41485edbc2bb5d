"""``glassrecon import rosbag|tum`` and ``export-bag``: exit codes, one-line errors, nothing
half-written, ``correct`` on an import, and the exported bag read back with rosbags."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io.dataset import (
    PriorInfo,
    list_stems,
    load_sample,
    read_depth_png,
    write_prior,
    write_prior_info,
)
from glassrecon_core.nav.sequence import load_sequence
from tests.bags import DEPTH, INFO, KINDS, RGB, Kind, import_rosbag_argv, write_lens_bag, write_rgbd_bag
from tests.core.test_importers_tum import make_tum

pytest.importorskip("rosbags")
pytest.importorskip("rosbags.image")


def _import(bag: Path, out: Path, *extra: str) -> int:
    return main(["import", "rosbag", str(bag), str(out), "--rgb", RGB, "--depth", DEPTH,
                 "--camera-info", INFO, *extra])


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    lines = [ln for ln in err if ln.startswith("glassrecon ")]
    assert len(lines) == 1 and lines[0].startswith(f"glassrecon {command}: error: "), err
    return lines[0]


def test_import_rosbag_of_a_lens_it_cannot_undistort_is_one_line_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """issue 21: a CameraInfo whose distortion OpenCV cannot remove (FOV model) is refused."""
    assert _import(write_lens_bag(tmp_path / "fov.bag", d=[0.9], model="fov"), tmp_path / "out") == 2
    assert "distortion model 'fov' cannot be removed" in _one_line_error(capsys, "import")
    assert not (tmp_path / "out").exists()


def test_import_help_lists_the_formats(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["import", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "rosbag" in text and "tum" in text and "formats" in text


def test_import_rosbag_prints_a_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=4, drop_depth=[2], tf=True)
    assert _import(rec.path, tmp_path / "out", "--world-frame", "map") == 0
    out = capsys.readouterr().out
    assert "imported 3 frames (3 written, 0 already there)" in out and "1 unpaired" in out
    assert "3 with poses" in out
    assert _import(rec.path, tmp_path / "out", "--world-frame", "map") == 0
    assert "imported 3 frames (0 written, 3 already there)" in capsys.readouterr().out


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    return write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3).path


CLI_ERRORS: list[tuple[str, dict[str, Any], list[str], str]] = [
    ("missing", {}, ["BAG=missing.bag"], "bag not found"),
    ("unknown topic", {}, ["--rgb", "/nope"], "no topic '/nope' (colour); the bag's topics: "),
    ("encoding", {"rgb_encoding": "yuv422"}, [], "unsupported colour encoding 'yuv422'"),
    ("sizes", {"depth_size": (32, 24)}, [], "depth must be registered to colour"),
    ("empty", {"empty_topic": "/e"}, ["--depth", "/e"], "topic '/e' (depth) has no messages"),
    ("every", {}, ["--every", "0"], "every must be a whole number"),
]


@pytest.mark.parametrize(("name", "bag_kw", "args", "text"), CLI_ERRORS, ids=[e[0] for e in CLI_ERRORS])
def test_import_errors_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str,
                                            bag_kw: dict[str, Any], args: list[str], text: str) -> None:
    bag = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3, **bag_kw).path
    if args[:1] == ["BAG=missing.bag"]:
        bag, args = tmp_path / "missing.bag", []
    argv = import_rosbag_argv(bag, tmp_path / "out", args)
    capsys.readouterr()
    assert main(argv) == 2
    assert text in _one_line_error(capsys, "import")
    assert not (tmp_path / "out").exists()


def test_corrupt_bag_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "broken.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n" + bytes(300))
    assert _import(bag, tmp_path / "out") == 2
    assert "corrupt or truncated" in _one_line_error(capsys, "import")
    assert not (tmp_path / "out").exists()


def test_without_the_bags_extra_one_line_names_it(tmp_path: Path, small_bag: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    for mod in ("rosbags.highlevel", "rosbags.image", "rosbags.typesys"):
        monkeypatch.setitem(sys.modules, mod, None)  # import of these now raises ImportError
    assert _import(small_bag, tmp_path / "out") == 2
    line = _one_line_error(capsys, "import")
    assert "optional extra 'bags'" in line and "pip install 'glassrecon[bags]'" in line
    assert main(["export-bag", str(tmp_path), str(tmp_path / "x.bag")]) == 2
    assert "extra 'bags'" in _one_line_error(capsys, "export-bag")
    assert not (tmp_path / "out").exists()


def _add_prior(root: Path) -> None:
    """An affine 'prior' of the sensor depth (what a relative depth model gives, roughly)."""
    write_prior_info(root, PriorInfo(name="test", space="depth", model="affine"))
    for stem in list_stems(root):
        s = load_sample(root, stem, require_mask=False)
        d = s.depth_m.copy()
        d[d == 0] = float(np.median(d[d > 0]))
        write_prior(root, "test", stem, 0.5 * d + 0.2)


@pytest.fixture(scope="module")
def corrected(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    """A bag imported with poses and corrected with ``glassrecon correct`` (once)."""
    root = tmp_path_factory.mktemp("corr")
    rec = write_rgbd_bag(root / "rec.bag", "ros1", frames=4, tf=True)
    seq = root / "seq"
    assert _import(rec.path, seq, "--world-frame", "map") == 0
    _add_prior(seq)
    assert main(["correct", str(seq), "--prior", "test"]) == 0
    return seq, rec


def test_correct_runs_on_an_import(corrected: tuple[Path, Any]) -> None:
    seq, rec = corrected
    stems = list_stems(seq)
    assert len(load_sequence(seq)) == 4  # posed frames, as map / plan read them
    for stem in stems:
        s = load_sample(seq, stem, require_mask=False)
        d = read_depth_png(seq / "corrected_depths" / f"{stem}.png", s.depth_scale)
        ok = s.depth_m > 0
        assert float(np.abs(d[ok] - s.depth_m[ok]).max()) < 0.002  # the affine prior aligned back


def test_map_runs_on_an_import(corrected: tuple[Path, Any]) -> None:
    try:
        import open3d  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - ImportError, or a missing system library (OSError)
        pytest.skip(f"open3d unavailable: {exc}")
    seq, _ = corrected
    assert main(["map", str(seq), "--depth", "corrected", "--voxel", "0.05"]) == 0
    grid = seq / "nav" / "corrected" / "map.yaml"
    assert grid.is_file()
    rc = main(["plan", str(grid), "--start", "1.2", "2.0", "--goal", "1.25", "2.05", "--unknown", "free"])
    assert rc in (0, 1) and (grid.parent / "path.png").is_file()


@pytest.mark.parametrize("kind", KINDS)
def test_export_bag_reads_back(corrected: tuple[Path, Any], tmp_path: Path, kind: Kind,
                               capsys: pytest.CaptureFixture[str]) -> None:
    from rosbags.highlevel import AnyReader

    seq, rec = corrected
    out = tmp_path / ("depth.bag" if kind == "ros1" else f"depth_{kind}")
    fmt = ["--format", "ros1"] if kind == "ros1" else ["--format", "ros2", "--storage", kind]
    assert main(["export-bag", str(seq), str(out), "--topic", "/camera/depth_corrected/image", *fmt]) == 0
    assert "wrote 4 frames" in capsys.readouterr().out
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]
    stems = list_stems(seq)
    with AnyReader([out]) as reader:
        topics = {k: (v.msgtype, v.msgcount) for k, v in reader.topics.items()}
        assert topics == {"/camera/depth_corrected/image": ("sensor_msgs/msg/Image", 4),
                          "/camera/depth_corrected/camera_info": ("sensor_msgs/msg/CameraInfo", 4)}
        images, infos = [], []
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            (images if conn.msgtype.endswith("Image") else infos).append((t, msg))
    assert [t for t, _ in images] == rec.colour_stamps  # the original stamps, as bag time and header
    for (t, m), stem in zip(images, stems, strict=True):
        assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == t
        assert m.header.frame_id == "camera_color_optical_frame" and m.encoding == "16UC1"
        mm = np.frombuffer(bytes(m.data), dtype="<u2").reshape(m.height, m.width)
        s = load_sample(seq, stem, require_mask=False)
        want = np.round(read_depth_png(seq / "corrected_depths" / f"{stem}.png", s.depth_scale) * 1000)
        assert np.array_equal(mm, want.astype(np.uint16))
    _, info = infos[0]
    k = np.asarray(info.K if hasattr(info, "K") else info.k).reshape(3, 3)
    assert np.allclose(k, [[50, 0, 31.5], [0, 52, 23.5], [0, 0, 1]]) and (info.width, info.height) == (64, 48)
    assert np.allclose(info.D if hasattr(info, "D") else info.d, [0.0, 0.0, 0.0, 0.0, 0.0])


def test_export_bag_errors(corrected: tuple[Path, Any], tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    seq, _ = corrected
    assert main(["export-bag", str(seq), str(tmp_path / "x")]) == 2  # ros1 needs .bag
    assert ".bag file" in _one_line_error(capsys, "export-bag")
    (tmp_path / "y.bag").write_bytes(b"keep")
    assert main(["export-bag", str(seq), str(tmp_path / "y.bag")]) == 2
    assert "exists" in _one_line_error(capsys, "export-bag")
    assert (tmp_path / "y.bag").read_bytes() == b"keep"
    bare = tmp_path / "bare"
    write_rgbd_bag(tmp_path / "b.bag", "ros1", frames=2)
    assert _import(tmp_path / "b.bag", bare) == 0
    capsys.readouterr()
    assert main(["export-bag", str(bare), str(tmp_path / "z.bag")]) == 2
    assert "no corrected depth" in _one_line_error(capsys, "export-bag")
    assert not (tmp_path / "z.bag").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_export_bag_overwrite_replaces_only_a_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--overwrite never deletes the sequence (OUT = the sequence or a folder above it), its
    corrected depth, the bag it was imported from, or a folder that is not a bag."""
    from rosbags.highlevel import AnyReader
    root = tmp_path / "data"
    seq = root / "seq"
    write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=2)
    assert _import(tmp_path / "a.bag", seq) == 0
    (seq / "corrected_depths").mkdir()
    for stem in list_stems(seq):
        (seq / "corrected_depths" / f"{stem}.png").write_bytes((seq / "sensor_depths" / f"{stem}.png")
                                                               .read_bytes())
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "keep.txt").write_text("x")
    capsys.readouterr()
    for out in (seq, root, notes, seq / "corrected_depths"):
        assert main(["export-bag", str(seq), str(out), "--format", "ros2", "--overwrite"]) == 2
        assert "not replaced" in (err := _one_line_error(capsys, "export-bag")) or "would replace" in err
    assert len(list_stems(seq)) == 2 and (notes / "keep.txt").is_file()
    assert len(list((seq / "corrected_depths").iterdir())) == 2
    assert main(["export-bag", str(seq), str(tmp_path / "d.bag"), "--corrected-dir", str(tmp_path / "d.bag"),
                 "--overwrite"]) == 2
    assert "would replace the corrected depth" in _one_line_error(capsys, "export-bag")
    assert main(["export-bag", str(seq), str(tmp_path / "a.bag"), "--overwrite"]) == 2  # the original
    assert "is the recording" in _one_line_error(capsys, "export-bag")
    with AnyReader([tmp_path / "a.bag"]) as reader:
        assert RGB in reader.topics
    # a bag is replaced
    out = tmp_path / "bag2"
    assert main(["export-bag", str(seq), str(out), "--format", "ros2"]) == 0
    assert main(["export-bag", str(seq), str(out), "--format", "ros2", "--overwrite"]) == 0
    assert (out / "metadata.yaml").is_file() and len(list_stems(seq)) == 2


def test_unwritable_output_is_one_line(corrected: tuple[Path, Any], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """An OUT under a file, or a full disk mid-import: exit 2 and one line naming the file and
    the reason, not an OSError traceback."""
    import errno

    import glassrecon_core.io.importers.rosbag as rosbag_mod

    seq, _ = corrected
    afile = tmp_path / "afile"
    afile.write_text("x")
    write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=2)
    assert _import(tmp_path / "a.bag", afile / "out") == 2
    assert "afile/out: cannot write (Not a directory: a file is where a folder must be)" in \
        _one_line_error(capsys, "import")
    src = tmp_path / "rgbd_dataset_freiburg2_desk"
    make_tum(src, frames=2)
    assert main(["import", "tum", str(src), str(afile / "out")]) == 2
    assert "a file is where a folder must be" in _one_line_error(capsys, "import")
    assert main(["export-bag", str(seq), str(afile / "x.bag")]) == 2
    assert "a file is where a folder must be" in _one_line_error(capsys, "export-bag")

    def full(*a: Any, **kw: Any) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out" / "images"))

    monkeypatch.setattr(rosbag_mod, "write_frame", full)
    assert _import(tmp_path / "a.bag", tmp_path / "out") == 2
    assert "out/images: cannot write (No space left on device)" in _one_line_error(capsys, "import")


def test_import_tum_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "rgbd_dataset_freiburg2_desk"
    make_tum(src, frames=4)
    assert main(["import", "tum", str(src), str(tmp_path / "out")]) == 0
    assert "imported 4 frames" in capsys.readouterr().out
    r = json.loads((tmp_path / "out" / "import.json").read_text())
    assert r["intrinsics"]["intrinsics_from"].startswith("TUM RGB-D Freiburg 2")
    assert main(["import", "tum", str(tmp_path / "nope"), str(tmp_path / "o2")]) == 2
    assert "TUM folder not found" in _one_line_error(capsys, "import")


def test_realsense_import_then_suggest_groundtruth_correct_map(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """issue 21: a recording written by Intel's SDK, imported, then the whole pipeline on it."""
    pytest.importorskip("pyrealsense2")
    import cv2

    from glassrecon_core.nav.sequence import write_poses
    from tests.realsense import write_sdk_db3

    rec = write_sdk_db3(tmp_path / "rec.db3", frames=4)
    seq = tmp_path / "seq"
    assert main(["import", "realsense", str(rec.path), str(seq)]) == 0
    assert "imported 4 frames" in capsys.readouterr().out
    stems = list_stems(seq)
    (seq / "masks").mkdir()
    for stem in stems:  # a pane on the wall, as an annotator would mask it
        mask = np.zeros((48, 64), np.uint8)
        mask[6:14, 44:58] = 255
        cv2.imwrite(str(seq / "masks" / f"{stem}.png"), mask)
    assert main(["suggest", str(seq)]) == 0
    (seq / "annotations").mkdir()
    for stem in stems:  # the suggested frame points accepted as the annotation
        (seq / "annotations" / f"{stem}.json").write_text((seq / "suggestions" / f"{stem}.json").read_text())
    assert main(["groundtruth", str(seq)]) == 0
    gt = np.load(seq / "evaluation_depths" / "depths_npy" / f"{stems[0]}.npy")
    assert np.abs(gt[6:14, 44:58] - 2.0).max() < 0.01  # the pane on the wall's plane, 2 m
    _add_prior(seq)
    assert main(["correct", str(seq), "--prior", "test"]) == 0
    assert all((seq / "corrected_depths" / f"{s}.png").is_file() for s in stems)
    write_poses(seq, stems, np.repeat(np.eye(4)[None], len(stems), axis=0), fmt="txt")  # a static camera
    try:
        import open3d  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - ImportError, or a missing system library (OSError)
        pytest.skip(f"open3d unavailable: {exc}")
    assert main(["map", str(seq), "--depth", "corrected", "--voxel", "0.05"]) == 0
    assert (seq / "nav" / "corrected" / "map.yaml").is_file()
    # errors: one line, exit 2, nothing written
    plain = write_rgbd_bag(tmp_path / "plain.bag", "ros1", frames=2).path
    assert main(["import", "realsense", str(plain), str(tmp_path / "o2")]) == 2
    assert "not a RealSense recording" in _one_line_error(capsys, "import")
    assert not (tmp_path / "o2").exists()


def test_import_tum_depth_scale_flag_and_camera_files(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "rgbd_dataset_freiburg1_xyz"
    make_tum(src, frames=2, gt=False)
    assert main(["import", "tum", str(src), str(tmp_path / "a"), "--depth-scale", "100"]) == 0
    err = capsys.readouterr().err
    assert "glassrecon import: warning: " in err and "likely depth_scale 1000" in err
    assert json.loads((tmp_path / "a" / "import.json").read_text())["depth_scale"] == 100.0
    cam = tmp_path / "camera.yaml"
    cam.write_text("image_width: 64\nimage_height: 48\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
                   "  data: [40, 0, 31.5, 0, 41, 23.5, 0, 0, 1]\ndistortion_model: plumb_bob\n"
                   "distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n")
    assert main(["import", "tum", str(src), str(tmp_path / "b"), "--intrinsics", str(cam)]) == 0
    r = json.loads((tmp_path / "b" / "import.json").read_text())
    assert r["intrinsics"]["fx"] == 40 and r["intrinsics"]["intrinsics_from"].endswith("(ros_yaml)")
    (src / "rgb.txt").write_text("1305031102.175304 /etc/passwd\n")
    assert main(["import", "tum", str(src), str(tmp_path / "c"), "--camera", "fr1"]) == 2
    assert "absolute path" in _one_line_error(capsys, "import") and not (tmp_path / "c").exists()
