"""The library's errors name its parameters (``max_dt_s``, ``rgb_topic``); the CLI says the
same in its flags (``--max-dt``, ``--rgb``): each message below is the CLI's line, word for
word as before the library stopped naming flags (issue 25)."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.cli import main
from glassrecon_core.io.importers.layout import RecordingError
from tests.bags import DEPTH, INFO, RGB, import_rosbag_argv, write_rgbd_bag
from tests.core.test_importers_tum import make_tum

pytest.importorskip("rosbags")
pytest.importorskip("rosbags.image")


def _error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    lines = [ln for ln in err if ln.startswith("glassrecon ")]
    assert len(lines) == 1, err
    return lines[0]


BAG_ERRORS: list[tuple[str, list[str], str]] = [
    ("max-dt nan", ["--max-dt", "nan"], "--max-dt must be a finite number, got nan"),
    ("start inf", ["--start", "inf"], "--start must be a finite number, got inf"),
    ("hz inf", ["--hz", "inf"], "--hz must be a finite number, got inf"),
    ("max-dt < 0", ["--max-dt", "-1"], "--max-dt must be >= 0 seconds, got -1.0"),
    ("end before start", ["--start", "2", "--end", "1"], "--end (1.0 s) must be after --start (2.0 s)"),
    ("same topics", ["--depth", RGB], "--rgb, --depth and --camera-info must be three different topics"),
    ("hz <= 0", ["--hz", "-2"], "--hz must be positive, got -2.0"),
    ("no tf", ["--world-frame", "map"], ": --world-frame needs /tf or /tf_static, the bag has neither; "),
    ("empty window", ["--start", "100", "--end", "200"],
     f": topic '{RGB}' (colour) has no messages between --start and --end"),
    ("max-dt too small", ["--max-dt", "0.001"], " ms apart; a larger --max-dt pairs them)"),
]


@pytest.mark.parametrize(("name", "args", "text"), BAG_ERRORS, ids=[e[0] for e in BAG_ERRORS])
def test_import_rosbag_errors_name_the_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str,
                                             args: list[str], text: str) -> None:
    bag = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3).path
    argv = import_rosbag_argv(bag, tmp_path / "out", args)
    line = _error_line(capsys, argv)
    assert line.startswith("glassrecon import: error: ") and text in line, line
    assert not (tmp_path / "out").exists()


def test_unregistered_frame_names_the_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3, depth_frame="camera_depth_optical_frame").path
    line = _error_line(capsys, ["import", "rosbag", str(bag), str(tmp_path / "out"), "--rgb", RGB,
                                "--depth", DEPTH, "--camera-info", INFO])
    assert ("in 'camera_color_optical_frame' (pass --assume-registered if it is registered anyway): depth "
            "must be registered to colour") in line, line


def test_import_tum_errors_name_the_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "plain"
    make_tum(src, frames=3, gt=False, offset=0.012)
    out = str(tmp_path / "out")
    assert _error_line(capsys, ["import", "tum", str(src), out]) == (
        f"glassrecon import: error: {src}: which camera? pass --camera fr1|fr2|fr3 or --intrinsics FILE "
        "(the folder name does not say freiburg1/2/3)")
    assert _error_line(capsys, ["import", "tum", str(src), out, "--camera", "fr3", "--max-dt", "-1"]) == (
        "glassrecon import: error: --max-dt must be >= 0 seconds, got -1.0")
    assert _error_line(capsys, ["import", "tum", str(src), out, "--camera", "fr3", "--max-dt", "0.005"]) == (
        f"glassrecon import: error: {src}: no colour image has a depth image within 5 ms "
        "(try a larger --max-dt)")


def test_export_bag_errors_name_the_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = tmp_path / "seq"
    seq.mkdir()
    out = str(tmp_path / "x.bag")
    assert _error_line(capsys, ["export-bag", str(seq), out, "--topic", "depth"]) == (
        "glassrecon export-bag: error: --topic must be an absolute ROS topic name such as /camera/depth, "
        "got 'depth'")
    assert _error_line(capsys, ["export-bag", str(seq), out, "--camera-info-topic", "/a/"]) == (
        "glassrecon export-bag: error: --camera-info-topic must be an absolute ROS topic name such as "
        "/camera/depth, got '/a/'")
    (tmp_path / "x.bag").write_bytes(b"keep")
    assert _error_line(capsys, ["export-bag", str(seq), out]) == (
        f"glassrecon export-bag: error: {out} exists (use --overwrite to replace it)")


def test_the_library_names_its_parameters(tmp_path: Path) -> None:
    """Called as a library, the same errors name the parameters, which ``reword`` turns into
    a front end's words."""
    from glassrecon_core.errors import GlassReconError, reword
    from glassrecon_core.io.importers.rosbag import import_rosbag

    bag = write_rgbd_bag(tmp_path / "a.bag", "ros1", frames=3).path
    with pytest.raises(RecordingError) as exc:
        import_rosbag(bag, tmp_path / "out", rgb_topic=RGB, depth_topic=DEPTH, camera_info_topic=INFO,
                      max_dt_s=-1)
    assert str(exc.value) == "`max_dt_s` must be >= 0 seconds, got -1"
    assert exc.value.params == ("max_dt_s",)
    assert reword(exc.value, {"max_dt_s": "--max-dt"}) == "--max-dt must be >= 0 seconds, got -1"
    assert reword(GlassReconError("no `x` here, `y` stays"), {"x": "X"}) == "no X here, `y` stays"
