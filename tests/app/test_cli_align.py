"""``glassrecon align``: one prior, one sensor depth, npy / png output, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io import dataset as ds

H, W = 60, 80


def _inputs(tmp_path: Path, scale: float = 4000.0) -> tuple[Path, Path, np.ndarray]:
    v, u = np.mgrid[0:H, 0:W]
    true = 1.5 + 2.0 * u / W + 1.0 * v / H
    raw = true.copy()
    raw[10:40, 30:70] += 1.5  # see-through glass, 25 % of the image
    raw[:5, :5] = 0.0  # no reading
    raw_png = tmp_path / "raw.png"
    ds.write_depth_png(raw_png, raw, scale)
    prior = ((true - 0.2) / 0.5).astype(np.float32)  # true = 0.5 * prior + 0.2
    prior_npy = tmp_path / "prior.npy"
    np.save(prior_npy, prior)
    return raw_png, prior_npy, true


def test_align_npy_out_prints_scale_and_shift(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    raw, prior, true = _inputs(tmp_path)
    out = tmp_path / "aligned.npy"
    assert main(["align", "--raw", str(raw), "--prior", str(prior), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    words = lines[0].split()
    assert words[0] == "scale" and words[2] == "shift"
    assert float(words[1]) == pytest.approx(0.5, rel=1e-3)
    assert float(words[3]) == pytest.approx(0.2, rel=1e-2)
    assert "method robust" in lines[1]
    depth = np.load(out)
    assert depth.dtype == np.float32 and depth.shape == (H, W)
    np.testing.assert_allclose(depth, true, rtol=2e-3)


def test_align_png_out_in_input_units(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    raw, prior, true = _inputs(tmp_path, scale=1000.0)
    out = tmp_path / "aligned.png"
    assert main(["align", "--raw", str(raw), "--prior", str(prior), "--out", str(out),
                 "--depth-scale", "1000", "--method", "local", "--seed", "3"]) == 0
    assert "method local" in capsys.readouterr().out
    back = ds.read_depth_png(out, 1000.0)
    assert (np.abs(back - true) <= 1e-3 + 3e-3 * true).all()  # mm units + alignment


def test_align_disparity_and_npy_raw(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, _, true = _inputs(tmp_path)
    raw_npy = tmp_path / "raw.npy"
    np.save(raw_npy, true.astype(np.float32))
    disp = tmp_path / "disp.npy"
    np.save(disp, (2.0 / true + 0.1).astype(np.float32))
    out = tmp_path / "o.npy"
    assert main(["align", "--raw", str(raw_npy), "--prior", str(disp), "--space", "disparity",
                 "--method", "global", "--out", str(out)]) == 0
    np.testing.assert_allclose(np.load(out), true, rtol=1e-4)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"--raw": "missing.png"}, "sensor depth not found"),
        ({"--prior": "missing.npy"}, "prior not found"),
        ({"--out": "o.tiff"}, "--out must end in .npy or .png"),
        ({"--raw": "raw.txt"}, "must be a .png or .npy"),
        ({"--prior": "small.npy"}, "is 4x3 but sensor depth"),
        ({"--prior": "garbage.npy"}, "unreadable .npy"),
        ({"--raw": "zeros.png"}, "0 valid pixel"),
        ({"--depth-scale": "0"}, "--depth-scale must be positive"),
    ],
)
def test_align_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     change: dict[str, str], match: str) -> None:
    raw, prior, _ = _inputs(tmp_path)
    np.save(tmp_path / "small.npy", np.ones((3, 4), np.float32))
    (tmp_path / "garbage.npy").write_bytes(b"not numpy")
    (tmp_path / "raw.txt").write_text("1 2 3")
    ds.write_depth_png(tmp_path / "zeros.png", np.zeros((H, W)), 4000.0)
    args = {"--raw": str(raw), "--prior": str(prior), "--out": str(tmp_path / "o.npy")}
    args.update({k: (v if k == "--depth-scale" else str(tmp_path / v)) for k, v in change.items()})
    argv = ["align"] + [x for kv in args.items() for x in kv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("glassrecon align: error:")
    assert match in err
    assert not (tmp_path / "o.npy").exists()


def test_a_prior_that_is_not_a_npy_file_is_named_so(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A PNG given as --prior: numpy's own message talks of pickled data and allow_pickle,
    which sends a new user the wrong way."""
    raw, _, _ = _inputs(tmp_path)
    assert main(["align", "--raw", str(raw), "--prior", str(raw), "--out",
                 str(tmp_path / "o.npy")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("glassrecon align: error:") and len(err.splitlines()) == 1
    assert "not a NumPy .npy file" in err and "pickle" not in err


def test_align_planes_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--method planes`` with ``--mask`` and ``--intrinsics`` writes what the core's
    align_planes gives, and beats the blind robust fit on the glass of a synthetic sample."""
    from glassrecon_core.alignment.planes import align_planes
    from glassrecon_core.camera import load_intrinsics
    from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset

    root = tmp_path / "ds"
    write_synthetic_dataset(root, count=1, seed=0, config=SceneConfig(width=160, height=120))
    stem = "synth_0000"
    files = {"--raw": root / "sensor_depths" / f"{stem}.png",
             "--prior": root / "priors" / "synthetic-depth" / f"{stem}.npy",
             "--mask": root / "masks" / f"{stem}.png",
             "--intrinsics": root / "intrinsics" / f"{stem}.json"}
    argv = [x for kv in files.items() for x in (kv[0], str(kv[1]))]
    out, out_robust = tmp_path / "planes.npy", tmp_path / "robust.npy"
    assert main(["align", "--method", "planes", *argv, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "glass instances got their suggested plane" in printed and "method planes" in printed
    assert main(["align", "--method", "robust", *argv[:4], "--out", str(out_robust)]) == 0

    raw = ds.read_depth_png(files["--raw"], 4000.0)
    mask = ds.read_mask(files["--mask"])
    want = align_planes(np.load(files["--prior"]), raw, mask,
                        load_intrinsics(files["--intrinsics"], width=160, height=120))
    got = np.load(out)
    np.testing.assert_allclose(got, want.alignment.depth, rtol=1e-6)
    gt = ds.read_gt(root / "evaluation_depths" / "depths_npy" / f"{stem}.npy")
    glass = (mask > 0) & (gt > 0)
    assert glass.sum() > 100
    err = lambda d: float(np.mean(np.abs(d[glass] - gt[glass]) / gt[glass]))  # noqa: E731
    assert err(got) < err(np.load(out_robust))


@pytest.mark.parametrize("extra, match", [
    ([], "--method planes needs --mask"),
    (["--intrinsics", "k.json"], "--method planes needs --mask"),
    (["--mask", "m.png"], "needs --mask (the glass instance mask PNG) and --intrinsics"),
    (["--mask", "m.png", "--intrinsics", "k.json"], "k.json"),
    (["--mask", "m.png", "--intrinsics", "small.json"], "are for 8x6 but sensor depth is 80x60"),
])
def test_align_planes_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                            extra: list[str], match: str) -> None:
    raw, prior, _ = _inputs(tmp_path)
    m = np.zeros((H, W), np.uint8)
    m[10:40, 30:70] = 255
    cv2.imwrite(str(tmp_path / "m.png"), m)
    (tmp_path / "small.json").write_text(json.dumps(
        {"fx": 10.0, "fy": 10.0, "cx": 4.0, "cy": 3.0, "width": 8, "height": 6}))
    extra = [x if x.startswith("--") else str(tmp_path / x) for x in extra]
    argv = ["align", "--method", "planes", "--raw", str(raw), "--prior", str(prior),
            "--out", str(tmp_path / "o.npy"), *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("glassrecon align: error:"), err
    assert match in err, err
    assert not (tmp_path / "o.npy").exists()


def test_intrinsics_only_with_planes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    raw, prior, _ = _inputs(tmp_path)
    assert main(["align", "--raw", str(raw), "--prior", str(prior), "--out", str(tmp_path / "o.npy"),
                 "--intrinsics", str(tmp_path / "k.json")]) == 2
    assert "--intrinsics is used by --method planes only" in capsys.readouterr().err
