"""``glassrecon prior``, in-process through app.cli.main: outputs, prior.json, resuming,
overwrite, bad images and bad models (one-line error, exit code 2)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt
import pytest

from app.cli import main
from glassrecon_core.io import dataset as ds
from glassrecon_core.priors import OnnxDepthPrior, PriorMap
from tests import onnx_models as om

H, W = 36, 52
COLOURS = {"a": (200, 100, 50), "b": (30, 160, 220), "c": (90, 90, 90)}


def _rgb(colour: tuple[int, int, int]) -> npt.NDArray[np.uint8]:
    img = np.empty((H, W, 3), np.uint8)
    img[...] = colour
    img[:, :, 0] = np.linspace(colour[0] // 2, colour[0], W).astype(np.uint8)[None, :]
    return img


@pytest.fixture
def dataset(tmp_path: Path) -> Path:
    root = tmp_path / "data"
    (root / "images").mkdir(parents=True)
    for stem, colour in COLOURS.items():
        cv2.imwrite(str(root / "images" / f"{stem}.png"), cv2.cvtColor(_rgb(colour),
                                                                     cv2.COLOR_RGB2BGR))
    return root


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cli-onnx")
    return {
        "dav2": om.dav2_fixed(d / "dav2.onnx"),
        "dav2_dynamic": om.dav2_dynamic(d / "dav2_dynamic.onnx"),
        "da3": om.da3_5d(d / "da3.onnx"),
        "moge": om.moge_points(d / "moge.onnx"),
        "wrong_rank": om.wrong_rank(d / "wrong_rank.onnx"),
        "bad_output": om.dav2_bad_output(d / "bad_output.onnx"),
        "corrupt": om.write_corrupt(d / "corrupt.onnx"),
    }


def _run(*args: str | Path) -> int:
    return main(["prior", *[str(a) for a in args]])


@pytest.mark.parametrize(
    ("model", "preset", "space"),
    [("dav2", "dav2", "disparity"), ("dav2_dynamic", "dav2", "disparity"),
     ("da3", "da3", "depth"), ("moge", "moge", "depth")],
)
def test_prior_writes_every_sample_and_prior_json(
    dataset: Path, models: dict[str, Path], capsys: pytest.CaptureFixture[str],
    model: str, preset: str, space: str,
) -> None:
    rc = _run(dataset, "--model", models[model], "--preset", preset, "--name", "p",
              "--threads", "1")
    out = capsys.readouterr().out
    assert rc == 0
    assert "3 computed, 0 already present, 0 failed" in out
    info = ds.read_prior_info(dataset, "p")
    assert info.space == space and info.metric is False and info.model == f"{model}.onnx"
    assert info.extra["preset"] == preset and len(info.extra["model_sha256"]) == 64
    assert ds.list_priors(dataset) == ["p"]
    for stem, colour in COLOURS.items():
        values = ds.read_prior(dataset, "p", stem, shape=(H, W))
        want = om.expected(_rgb(colour), preset)
        np.testing.assert_allclose(values, want, atol=0.02 + 1e-3 * np.abs(want).max())


def test_metric_flag_goes_to_prior_json(dataset: Path, models: dict[str, Path]) -> None:
    assert _run(dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "m",
                "--metric") == 0
    data = json.loads((dataset / "priors" / "m" / "prior.json").read_text())
    assert data["metric"] is True and data["space"] == "depth"


def test_resume_skips_existing_and_recomputes_missing(
    dataset: Path, models: dict[str, Path], capsys: pytest.CaptureFixture[str],
) -> None:
    args = (dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p")
    assert _run(*args) == 0
    capsys.readouterr()
    assert _run(*args) == 0
    assert "0 computed, 3 already present" in capsys.readouterr().out
    ds.prior_path(dataset, "p", "b").unlink()
    ds.prior_path(dataset, "p", "c").write_bytes(b"\x93NUMPY truncated")  # not a valid .npy
    assert _run(*args) == 0
    assert "2 computed, 1 already present" in capsys.readouterr().out
    assert ds.read_prior(dataset, "p", "c", shape=(H, W)).shape == (H, W)


def test_interrupted_run_leaves_only_valid_files_and_resumes(
    dataset: Path, models: dict[str, Path], monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    real = OnnxDepthPrior.predict
    calls = {"n": 0}

    def flaky(self: OnnxDepthPrior, rgb: npt.NDArray[np.uint8], /) -> PriorMap:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(self, rgb)

    monkeypatch.setattr(OnnxDepthPrior, "predict", flaky)
    args = (dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p")
    assert _run(*args) == 130
    prior_dir = dataset / "priors" / "p"
    assert sorted(p.name for p in prior_dir.iterdir()) == ["a.npy", "prior.json"]
    monkeypatch.setattr(OnnxDepthPrior, "predict", real)
    capsys.readouterr()
    assert _run(*args) == 0
    assert "2 computed, 1 already present" in capsys.readouterr().out


def test_bad_image_is_reported_and_skipped(
    dataset: Path, models: dict[str, Path], capsys: pytest.CaptureFixture[str],
) -> None:
    (dataset / "images" / "broken.png").write_bytes(b"not a png")
    rc = _run(dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p")
    captured = capsys.readouterr()
    assert rc == 1
    assert "3 computed, 0 already present, 1 failed" in captured.out
    assert "skipped broken:" in captured.err and "broken.png" in captured.err
    assert not ds.prior_path(dataset, "p", "broken").exists()
    assert ds.prior_path(dataset, "p", "a").exists()


def test_other_model_under_same_name_needs_overwrite(
    dataset: Path, models: dict[str, Path], capsys: pytest.CaptureFixture[str],
) -> None:
    assert _run(dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p") == 0
    before = ds.read_prior(dataset, "p", "a")
    capsys.readouterr()
    rc = _run(dataset, "--model", models["moge"], "--preset", "moge", "--name", "p")
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--overwrite" in err
    rc = _run(dataset, "--model", models["moge"], "--preset", "moge", "--name", "p",
              "--overwrite")
    assert rc == 0
    assert ds.read_prior_info(dataset, "p").space == "depth"
    after = ds.read_prior(dataset, "p", "a")
    assert not np.allclose(before, after)
    np.testing.assert_allclose(after, om.expected(_rgb(COLOURS["a"]), "moge"), atol=0.01)


@pytest.mark.parametrize(
    ("model", "fragment"),
    [("missing", "model file not found"),
     ("corrupt", "not a loadable ONNX model"),
     ("wrong_rank", "expects an image input of shape (1, 3, H, W), found 'image' with shape "
                    "(1, 3, 518) (rank 3)"),
     ("bad_output", "expects an output of shape (1, H, W) or (1, 1, H, W), found 'depth' "
                    "(1, 2, 518, 518)")],
)
def test_bad_model_is_one_line_error_exit_2(
    dataset: Path, models: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], model: str, fragment: str,
) -> None:
    path = models.get(model, tmp_path / "missing.onnx")
    rc = _run(dataset, "--model", path, "--preset", "dav2", "--name", "p")
    captured = capsys.readouterr()
    assert rc == 2
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("glassrecon prior: error: ")
    assert str(path) in lines[0] and fragment in lines[0]
    assert captured.out == ""
    assert not (dataset / "priors").exists()  # nothing written for a bad model


def test_bad_dataset_or_name(models: dict[str, Path], tmp_path: Path,
                             dataset: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _run(tmp_path / "nope", "--model", models["dav2"], "--preset", "dav2",
                "--name", "p") == 2
    assert "not found" in capsys.readouterr().err
    assert _run(dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "../x") == 2
    assert "invalid prior name" in capsys.readouterr().err
    assert _run(dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p",
                "--threads", "0") == 2
    assert "--threads" in capsys.readouterr().err


def test_settings_the_model_cannot_take_are_refused_before_any_file(
    dataset: Path, models: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """A dynamic da3 export at a side that is not a multiple of the ViT patch (14) would fail
    inside a real network; --num-tokens for a model without that input would change nothing
    but be recorded in prior.json (and then refuse a re-run without it)."""
    da3_dynamic = om.da3_4d(tmp_path / "da3_dynamic.onnx", size="S")
    cases = [
        (da3_dynamic, "da3", ["--input-size", "500"], "multiple of 14"),
        (models["dav2_dynamic"], "dav2", ["--num-tokens", "1200"], "no num_tokens input"),
        (models["da3"], "da3", ["--num-tokens", "1200"], "no num_tokens input"),
    ]
    for model, preset, extra, needle in cases:
        rc = _run(dataset, "--model", model, "--preset", preset, "--name", "p", *extra)
        err = capsys.readouterr().err.strip()
        assert rc == 2, (preset, extra)
        assert len(err.splitlines()) == 1 and err.startswith("glassrecon prior: error: ")
        assert needle in err and str(model) in err
        assert not (dataset / "priors" / "p").exists()
    assert _run(dataset, "--model", da3_dynamic, "--preset", "da3", "--name", "p",
                "--input-size", "504") == 0
    assert ds.read_prior(dataset, "p", "a", shape=(H, W)).shape == (H, W)


def test_images_left_out_are_named_and_a_one_row_image_resumes(
    dataset: Path, models: dict[str, Path], capsys: pytest.CaptureFixture[str],
) -> None:
    """An image whose name is not a sample name (a space, an accent) or a second image of
    one stem used to be left out without a word; the prior of a 1 x W image was taken for
    invalid (squeezed to 1-D) and recomputed on every run."""
    img = dataset / "images"
    cv2.imwrite(str(img / "my photo é.png"), np.full((H, W, 3), 90, np.uint8))
    cv2.imwrite(str(img / "a.jpg"), np.full((H, W, 3), 90, np.uint8))
    cv2.imwrite(str(img / "row.png"), np.full((1, W, 3), 90, np.uint8))
    args = (dataset, "--model", models["dav2"], "--preset", "dav2", "--name", "p")
    assert _run(*args) == 0
    out, err = capsys.readouterr()
    assert "4 computed" in out
    assert f"glassrecon prior: warning: {img / 'my photo é.png'} is left out" in err
    assert "warning: sample a has 2 images (a.jpg, a.png)" in err
    assert ds.read_prior(dataset, "p", "row", shape=(1, W)).shape == (1, W)
    assert _run(*args) == 0
    assert "0 computed, 4 already present" in capsys.readouterr().out
