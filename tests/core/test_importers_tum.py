"""TUM RGB-D folders: association, byte-for-byte copies at depth_scale 5000, Freiburg
intrinsics, ground-truth poses interpolated at the colour stamps, re-runs and errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from glassrecon_core.io.dataset import list_stems, load_sample
from glassrecon_core.io.importers.layout import RecordingError
from glassrecon_core.io.importers.tum import (
    FREIBURG,
    guess_freiburg,
    import_tum,
    read_tum_list,
    stamp_text_ns,
)
from glassrecon_core.nav.sequence import load_sequence, matrix_to_quaternion, read_poses

W, H = 64, 48


def _pose(t: float) -> np.ndarray:
    a = 0.4 * t
    m = np.eye(4)
    m[:3, :3] = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
    m[:3, 3] = [0.3 * t, -0.2 * t, 1.5]
    return m


def make_tum(root: Path, *, frames: int = 5, gt: bool = True, depth_8bit: bool = False,
             offset: float = 0.008) -> list[float]:
    """A TUM folder: colour at 30 Hz, depth ``offset`` s later (one extra depth frame far
    away), ground truth at 100 Hz with a gap after 0.1 s. Returns the colour stamps."""
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    t0 = 1305031102.175304
    rgb_lines = ["# color images", "# file: 'rgbd_dataset_freiburg1_xyz.bag'", "# timestamp filename"]
    dep_lines = ["# depth maps", "# timestamp filename"]
    stamps = []
    for i in range(frames):
        t = t0 + i / 30
        td = t + offset
        rgb = np.full((H, W, 3), 20 * i, np.uint8)
        rgb[..., 1] = np.arange(W, dtype=np.uint8)[None, :]
        depth = np.full((H, W), 5000 + 100 * i, np.uint16)
        depth[0, 0] = 0
        cv2.imwrite(str(root / "rgb" / f"{t:.6f}.png"), rgb[..., ::-1])
        cv2.imwrite(str(root / "depth" / f"{td:.6f}.png"),
                    (depth // 256).astype(np.uint8) if depth_8bit else depth)
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
        dep_lines.append(f"{td:.6f} depth/{td:.6f}.png")
        stamps.append(float(f"{t:.6f}"))
    dep_lines.append(f"{t0 + 10:.6f} depth/{t0 + 10:.6f}.png")
    cv2.imwrite(str(root / "depth" / f"{t0 + 10:.6f}.png"), np.zeros((H, W), np.uint16))
    (root / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (root / "depth.txt").write_text("\n".join(dep_lines) + "\n")
    if gt:
        lines = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
        for k in range(-2, frames * 4):
            t = t0 - 0.005 + k * 0.01
            if 0.11 < t - t0 < 0.3:  # a mocap dropout
                continue
            m = _pose(t - t0)
            q = matrix_to_quaternion(m[:3, :3])
            lines.append(f"{t:.4f} {m[0, 3]:.6f} {m[1, 3]:.6f} {m[2, 3]:.6f} "
                         f"{q[0]:.7f} {q[1]:.7f} {q[2]:.7f} {q[3]:.7f}")
        (root / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    return stamps


def test_import_tum_folder(tmp_path: Path) -> None:
    src = tmp_path / "rgbd_dataset_freiburg3_long_office_household"
    stamps = make_tum(src, frames=8)
    out = tmp_path / "out"
    rep = import_tum(src, out)  # the camera from the folder name: fr3 (undistorted images: copied)
    stems = list_stems(out)
    assert stems == [f"{t:.6f}" for t in stamps] and rep.unpaired == 0
    s = load_sample(out, stems[2], require_mask=False)
    assert s.depth_scale == 5000.0
    r = json.loads((out / "import.json").read_text())
    assert r["frames"][stems[2]]["depth_file"].startswith("depth/")
    assert (out / "sensor_depths" / f"{stems[2]}.png").read_bytes() == \
        (src / r["frames"][stems[2]]["depth_file"]).read_bytes()  # copied byte for byte
    assert s.depth_m[1, 1] == pytest.approx((5000 + 200) / 5000) and s.depth_m[0, 0] == 0
    assert int(s.rgb[0, 0, 0]) == 40 and np.array_equal(s.rgb[0, :, 1], np.arange(W))
    fx, fy, cx, cy = FREIBURG["fr3"][:4]
    assert s.intrinsics.fx == pytest.approx(fx * W / 640)
    assert s.intrinsics.cy == pytest.approx((cy + 0.5) * H / 480 - 0.5)
    js = json.loads((out / "intrinsics" / f"{stems[0]}.json").read_text())
    assert js["distortion"] == [0.0] * 5 and "undistorted" not in js and js["depth_scale"] == 5000.0
    # poses: ground truth interpolated at the colour stamps; frames in the mocap dropout have none
    poses = read_poses(out)
    for t, stem in zip(stamps, stems, strict=True):
        if stem in poses:
            assert np.allclose(poses[stem], _pose(t - stamps[0]), atol=2e-5)
    dropped = [st for t, st in zip(stamps, stems, strict=True) if 0.11 < t - stamps[0] < 0.3]
    assert dropped and set(rep.unposed) == set(dropped) and set(poses) == set(stems) - set(dropped)
    assert len(load_sequence(out)) == len(stems) - len(dropped)
    assert r["source"] == "tum" and r["counts"]["unpaired"] == 0 and r["depth_scale"] == 5000.0
    assert r["frames"][stems[1]]["dt_ms"] == pytest.approx(8.0, abs=0.01)
    # the stamp exactly as written in rgb.txt ("1305031102.208637"), not via a float64 (~100 ns off)
    assert r["frames"][stems[1]]["stamp_ns"] == int(stems[1].replace(".", "")) * 1000
    # re-run: nothing rewritten
    again = import_tum(src, out)
    assert again.written == () and len(again.present) == len(stems)


def test_tum_cameras_intrinsics_file_and_max_dt(tmp_path: Path) -> None:
    src = tmp_path / "plain"
    make_tum(src, frames=3, gt=False, offset=0.012)
    with pytest.raises(RecordingError, match="which camera\\? pass `camera` fr1\\|fr2\\|fr3"):
        import_tum(src, tmp_path / "a")
    with pytest.raises(RecordingError, match="no colour image has a depth image within 5 ms"):
        import_tum(src, tmp_path / "a", camera="fr3", max_dt_s=0.005)
    rep = import_tum(src, tmp_path / "b", camera="fr3")
    assert rep.intrinsics.fx == pytest.approx(535.4 * W / 640) and not rep.poses
    f = tmp_path / "k.json"
    f.write_text(json.dumps({"fx": 40.0, "fy": 41.0, "cx": 31.0, "cy": 23.0}))
    rep = import_tum(src, tmp_path / "c", intrinsics=f)
    assert (rep.intrinsics.fx, rep.intrinsics.width) == (40.0, W)
    assert guess_freiburg(tmp_path / "rgbd_dataset_freiburg3_long_office") == "fr3"
    assert not (tmp_path / "a").exists()


def test_an_interrupted_first_import_is_resumed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C during the first run leaves frames but resumes next time (not "not empty")."""
    import glassrecon_core.io.importers.tum as tum_mod

    src = tmp_path / "rgbd_dataset_freiburg1_xyz"
    make_tum(src, frames=5, gt=False)
    out = tmp_path / "out"
    real, calls = tum_mod.write_frame, []

    def interrupted(*a: object, **kw: object) -> None:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        real(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(tum_mod, "write_frame", interrupted)
    with pytest.raises(KeyboardInterrupt):
        import_tum(src, out)
    monkeypatch.setattr(tum_mod, "write_frame", real)
    assert len(list_stems(out)) == 2
    rep = import_tum(src, out)
    assert len(rep.written) == 3 and len(rep.present) == 2 and len(list_stems(out)) == 5
    r = json.loads((out / "import.json").read_text())
    assert "incomplete" not in r and len(r["frames"]) == 5


def test_tum_errors_write_nothing(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="TUM folder not found"):
        import_tum(tmp_path / "nope", tmp_path / "out")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="rgb.txt: not found"):
        import_tum(tmp_path / "empty", tmp_path / "out")
    bad = tmp_path / "bad8"
    make_tum(bad, frames=2, depth_8bit=True)
    with pytest.raises(RecordingError, match="16-bit single-channel PNG, got uint8"):
        import_tum(bad, tmp_path / "out", camera="fr1")
    broken = tmp_path / "broken"
    make_tum(broken, frames=2)
    (broken / "rgb.txt").write_text("1.0 rgb/x.png\nnot-a-number rgb/y.png\n")
    with pytest.raises(RecordingError, match=r"rgb.txt:2: timestamp is not a number"):
        import_tum(broken, tmp_path / "out", camera="fr1")
    assert not (tmp_path / "out").exists()
    stamps, files = read_tum_list(bad / "rgb.txt")
    assert len(stamps) == 2 and files[0].startswith("rgb/")


def test_stamps_are_exact_nanoseconds(tmp_path: Path) -> None:
    """A TUM stamp's decimal text to ns exactly (export-bag's stamps match the original's)."""
    from glassrecon_core.io.importers.bagexport import frame_stamps

    assert stamp_text_ns("1305031102.175304") == 1305031102175304000 != round(1305031102.175304 * 1e9)
    assert stamp_text_ns("1.0000000015") == 1000000002 and stamp_text_ns("12") == 12 * 10**9
    for bad in ("nan", "inf", "x1"):
        with pytest.raises(ValueError):
            stamp_text_ns(bad)
    (tmp_path / "rgb.txt").write_text("# timestamp filename\n1305031102.175304 rgb/1305031102.175304.png\n")
    assert frame_stamps(tmp_path) == ({"1305031102.175304": 1305031102175304000}, "")


def _k_file(path: Path, **more: object) -> Path:
    path.write_text(json.dumps({"fx": 40.0, "fy": 41.0, "cx": 31.5, "cy": 23.5, **more}))
    return path


def test_the_stated_depth_scale_is_written_not_5000(tmp_path: Path) -> None:
    """issue 21: K.json with depth_scale 1000 wrote 5000 into every intrinsics file (5x too near)."""
    src = tmp_path / "mm"
    make_tum(src, frames=3, gt=False)  # raw 5000..5200
    rep = import_tum(src, tmp_path / "a", intrinsics=_k_file(tmp_path / "k.json", depth_scale=1000))
    stem = list_stems(tmp_path / "a")[1]
    js = json.loads((tmp_path / "a" / "intrinsics" / f"{stem}.json").read_text())
    assert js["depth_scale"] == 1000.0 and rep.depth_scale == 1000.0
    s = load_sample(tmp_path / "a", stem, require_mask=False)
    assert s.depth_m[1, 1] == pytest.approx(5.1)  # 5100 mm, not 1.02 m
    r = json.loads((tmp_path / "a" / "import.json").read_text())
    assert r["depth_scale"] == 1000.0 and r["depth_scale_from"].endswith("(depth_scale)")
    assert rep.warnings == () and r["warnings"] == []
    # the flag wins over the file; the bytes are still copied as they are
    rep = import_tum(src, tmp_path / "b", intrinsics=tmp_path / "k.json", depth_scale=10000.0)
    assert rep.depth_scale == 10000.0 and rep.record["depth_scale_from"] == "stated"


def test_an_implausible_depth_scale_is_warned_about(tmp_path: Path) -> None:
    src = tmp_path / "rgbd_dataset_freiburg1_xyz"
    make_tum(src, frames=2, gt=False)  # raw ~5000: 1 m at 5000, 50 m at 100
    rep = import_tum(src, tmp_path / "a", depth_scale=100.0)
    assert len(rep.warnings) == 1 and "median depth 50 m at depth_scale 100" in rep.warnings[0]
    assert "likely depth_scale 1000 " in rep.warnings[0] and "gives 5 m" in rep.warnings[0]
    assert json.loads((tmp_path / "a" / "import.json").read_text())["warnings"] == list(rep.warnings)
    assert import_tum(src, tmp_path / "b").warnings == ()


@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink"])
def test_lists_naming_files_outside_the_folder_are_refused(tmp_path: Path, how: str) -> None:
    src = tmp_path / "rgbd_dataset_freiburg1_xyz"
    make_tum(src, frames=3, gt=False)
    secret = tmp_path / "secret.png"
    cv2.imwrite(str(secret), np.zeros((H, W), np.uint16))
    lines = (src / "depth.txt").read_text().splitlines()
    t = lines[-1].split()[0]
    if how == "absolute":
        name = str(secret)
    elif how == "dotdot":
        name = "depth/../../secret.png"
    else:
        (src / "depth" / "link.png").symlink_to(secret)
        name = "depth/link.png"
    lines[-1] = f"{t} {name}"
    (src / "depth.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match="absolute path|out of the folder|refused"):
        import_tum(src, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_distorted_camera_file_is_undistorted_at_import(tmp_path: Path) -> None:
    from glassrecon_core.camera import CameraFile, Intrinsics
    from glassrecon_core.io.importers.undistort import undistorter

    src = tmp_path / "plain"
    make_tum(src, frames=2, gt=False)
    d = [-0.2, 0.05, 0.0, 0.0, 0.0]
    k = _k_file(tmp_path / "k.json", depth_scale=5000, distortion_model="plumb_bob", distortion=d)
    rep = import_tum(src, tmp_path / "a", intrinsics=k)
    stem = rep.written[0]
    r = json.loads((tmp_path / "a" / "import.json").read_text())
    assert r["intrinsics"]["undistorted"]["distortion"] == d
    js = json.loads((tmp_path / "a" / "intrinsics" / f"{stem}.json").read_text())
    assert "distortion" not in js and js["undistorted"]["distortion_model"] == "plumb_bob"
    raw = cv2.imread(str(src / r["frames"][stem]["depth_file"]), cv2.IMREAD_UNCHANGED)
    got = cv2.imread(str(tmp_path / "a" / "sensor_depths" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
    und = undistorter(CameraFile(Intrinsics(40.0, 41.0, 31.5, 23.5, W, H), "plumb_bob", tuple(d)), where="t")
    assert und is not None
    np.testing.assert_array_equal(got, und.depth(raw))
    assert not np.array_equal(got, raw) and set(np.unique(got)) <= set(np.unique(raw)) | {0}


@pytest.mark.parametrize("cam", ["fr1", "fr2"])
def test_the_published_fr1_fr2_distortion_is_removed(tmp_path: Path, cam: str) -> None:
    """fr1's and fr2's images are raw (TUM publishes their distortion; fr3's are undistorted):
    colour and the depth registered to it go through the same undistortion maps, depth
    nearest (every value one of the frame's), and the intrinsics JSON is pinhole."""
    from glassrecon_core.camera import CameraFile
    from glassrecon_core.io.importers.tum import freiburg_intrinsics, read_tum_list
    from glassrecon_core.io.importers.undistort import undistorter

    src = tmp_path / f"rgbd_dataset_freiburg{cam[-1]}_desk"
    make_tum(src, frames=2, gt=False)
    rng = np.random.default_rng(4)
    raw = rng.integers(1, 60000, size=(H, W)).astype(np.uint16)  # every pixel its own reading
    r0 = read_tum_list(src / "depth.txt")[1][0]
    cv2.imwrite(str(src / r0), raw)
    out = tmp_path / "out"
    rep = import_tum(src, out)
    stem = rep.written[0]
    r = json.loads((out / "import.json").read_text())
    assert r["frames"][stem]["depth_file"] == r0
    d = list(FREIBURG[cam][4:])
    js = json.loads((out / "intrinsics" / f"{stem}.json").read_text())
    assert "distortion" not in js and "distortion_model" not in js
    assert js["undistorted"]["distortion_model"] == "plumb_bob" and js["undistorted"]["distortion"] == d
    assert r["intrinsics"]["undistorted"] == js["undistorted"]
    got = cv2.imread(str(out / "sensor_depths" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
    assert not np.array_equal(got, raw)  # moved: the old import copied it
    assert set(np.unique(got[got > 0]).tolist()) <= set(raw.reshape(-1).tolist())  # only readings
    intr, _ = freiburg_intrinsics(cam, width=W, height=H)
    und = undistorter(CameraFile(intr, "plumb_bob", tuple(d)), where="t")
    assert und is not None
    u = np.round(und.map_x).astype(int)
    v = np.round(und.map_y).astype(int)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    assert inside.mean() > 0.9 and np.array_equal(got[inside], raw[v[inside], u[inside]])  # nearest
    colour = cv2.imread(str(out / "images" / f"{stem}.png"), cv2.IMREAD_COLOR)[..., ::-1]
    src_rgb = cv2.imread(str(src / r["frames"][stem]["rgb_file"]), cv2.IMREAD_COLOR)[..., ::-1]
    # the green ramp is the column: bilinear, it reads where each pixel was seen
    within = (und.map_x >= 0) & (und.map_x <= W - 1) & (und.map_y >= 0) & (und.map_y <= H - 1)
    want = np.interp(und.map_x[within], np.arange(W), src_rgb[0, :, 1])
    assert within.mean() > 0.8 and np.abs(colour[..., 1][within] - want).max() <= 1.0
