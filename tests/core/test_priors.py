"""glassrecon_core.priors: presets, pre/post-processing, the ONNX runner, the cache.

Every model is a tiny ONNX graph built at test time (tests/onnx_models.py) computing a
known weighted sum of its normalised input channels, so the checks below see exactly
what normalisation, channel order and resizing the runner applied.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.conventions import Space
from glassrecon_core.errors import GlassReconError, PriorError
from glassrecon_core.priors import (
    DA3_SIZE,
    DAV2_SIZE,
    IMAGENET_MEAN,
    IMAGENET_STD,
    PATCH_SIZE,
    DepthPrior,
    OnnxDepthPrior,
    PriorCache,
    PriorMap,
    image_sha256,
    model_input_hw,
    model_sha256,
    postprocess,
    preprocess,
    prior_cache_dir,
    resize_map,
    space_of,
)
from tests import onnx_models as om

H, W = 48, 64  # a non-square image: a swapped H / W shows up as a shape or ramp error


def _uniform(r: int, g: int, b: int, h: int = H, w: int = W) -> npt.NDArray[np.uint8]:
    img = np.empty((h, w, 3), np.uint8)
    img[...] = (r, g, b)
    return img


def _ramps(h: int = H, w: int = W) -> npt.NDArray[np.uint8]:
    """R rises left to right, G falls top to bottom, B constant."""
    img = np.empty((h, w, 3), np.uint8)
    img[..., 0] = np.linspace(20, 230, w).round().astype(np.uint8)[None, :]
    img[..., 1] = np.linspace(200, 40, h).round().astype(np.uint8)[:, None]
    img[..., 2] = 90
    return img


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("onnx")
    return {
        "dav2_fixed": om.dav2_fixed(d / "dav2_fixed.onnx"),
        "dav2_dynamic": om.dav2_dynamic(d / "dav2_dynamic.onnx"),
        "da3_5d": om.da3_5d(d / "da3_5d.onnx", views=2),
        "da3_5d_dynamic_n": om.da3_5d(d / "da3_5d_n.onnx", views="N"),
        "da3_4d": om.da3_4d(d / "da3_4d.onnx"),
        "moge": om.moge_points(d / "moge.onnx"),
        "moge_depth": om.moge_points(d / "moge_depth.onnx", depth_output=True),
        "moge_full": om.moge_points(d / "moge_full.onnx", depth_output=True, mask_output=True,
                                    num_tokens_input=True),
        "moge_fixed": om.moge_points(d / "moge_fixed.onnx", size=70),
        "wrong_rank": om.wrong_rank(d / "wrong_rank.onnx"),
        "bad_output": om.dav2_bad_output(d / "bad_output.onnx"),
        "corrupt": om.write_corrupt(d / "corrupt.onnx"),
    }


PRESET_OF = {
    "dav2_fixed": "dav2", "dav2_dynamic": "dav2", "da3_5d": "da3", "da3_5d_dynamic_n": "da3",
    "da3_4d": "da3", "moge": "moge", "moge_fixed": "moge",
}


# ---------------------------------------------------------------- input size rules


def test_dav2_dynamic_size_keeps_aspect_short_side_518_multiple_of_14() -> None:
    assert model_input_hw((480, 640), preset="dav2") == (518, 686)
    assert model_input_hw((640, 480), preset="dav2") == (686, 518)
    assert model_input_hw((480, 640), preset="dav2", input_size=364) == (364, 490)


def test_fixed_model_size_wins_and_other_presets() -> None:
    assert model_input_hw((480, 640), preset="dav2", model_hw=(518, 518)) == (518, 518)
    assert model_input_hw((480, 640), preset="da3") == (DA3_SIZE, DA3_SIZE)
    assert model_input_hw((480, 640), preset="da3", input_size=252) == (252, 252)
    assert model_input_hw((480, 640), preset="moge") == (480, 640)
    assert model_input_hw((480, 640), preset="moge", input_size=240) == (240, 320)
    assert model_input_hw((480, 640), preset="da3", input_size=(280, 378)) == (280, 378)
    # one fixed side, one dynamic: the fixed side is kept
    assert model_input_hw((480, 640), preset="dav2", model_hw=(518, None))[0] == 518


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4000), st.integers(1, 4000))
def test_dav2_size_rule_properties(h: int, w: int) -> None:
    ih, iw = model_input_hw((h, w), preset="dav2")
    assert ih % PATCH_SIZE == 0 and iw % PATCH_SIZE == 0
    assert min(ih, iw) >= DAV2_SIZE
    # aspect kept to within one patch of rounding on each side
    scale = max(DAV2_SIZE / h, DAV2_SIZE / w)
    assert abs(ih - h * scale) <= PATCH_SIZE and abs(iw - w * scale) <= PATCH_SIZE


# ---------------------------------------------------------------- preprocessing


@pytest.mark.parametrize("preset", ["dav2", "da3"])
def test_preprocess_imagenet_normalisation_and_rgb_order(preset: str) -> None:
    x = preprocess(_uniform(200, 100, 50), preset=preset, input_hw=(28, 42))  # type: ignore[arg-type]
    assert x.shape == (1, 3, 28, 42) and x.dtype == np.float32
    want = (np.array([200, 100, 50]) / 255 - np.array(IMAGENET_MEAN)) / np.array(IMAGENET_STD)
    np.testing.assert_allclose(x[0].mean(axis=(1, 2)), want, atol=1e-5)
    np.testing.assert_allclose(x[0].std(axis=(1, 2)), 0, atol=1e-5)


def test_preprocess_moge_is_rgb_over_255_without_imagenet() -> None:
    x = preprocess(_uniform(255, 0, 51), preset="moge", input_hw=(H, W))
    np.testing.assert_allclose(x[0, :, 0, 0], [1.0, 0.0, 0.2], atol=1e-6)


def test_preprocess_resizes_and_is_chw() -> None:
    img = _ramps()
    x = preprocess(img, preset="moge", input_hw=(96, 128))
    assert x.shape == (1, 3, 96, 128)
    red = x[0, 0]
    assert np.all(np.diff(red[:, 8:-8].mean(axis=0)) > 0)  # R still rises along columns
    assert np.allclose(red, red[0:1, :], atol=1e-6)  # and is constant down each column
    assert np.all(np.diff(x[0, 1][8:-8].mean(axis=1)) < 0)  # G falls down the rows


def test_preprocess_rejects_non_rgb_input() -> None:
    with pytest.raises(PriorError, match=r"\(H, W, 3\) uint8"):
        preprocess(np.zeros((4, 4), np.uint8), preset="dav2", input_hw=(14, 14))
    with pytest.raises(PriorError, match="uint8"):
        preprocess(np.zeros((4, 4, 3), np.float32), preset="dav2", input_hw=(14, 14))  # type: ignore[arg-type]
    with pytest.raises(PriorError, match="unknown prior preset"):
        preprocess(_uniform(1, 2, 3), preset="midas", input_hw=(14, 14))  # type: ignore[arg-type]


# ---------------------------------------------------------------- postprocessing


def test_postprocess_output_forms_and_back_resize() -> None:
    ramp = np.tile(np.linspace(0, 1, 70, dtype=np.float32), (56, 1))  # (56, 70), along columns
    for out in (ramp[None], ramp[None, None]):
        v = postprocess(out, preset="dav2", image_hw=(H, W))
        assert v.shape == (H, W) and v.dtype == np.float32
        assert np.all(np.diff(v[H // 2]) > 0) and np.allclose(v, v[0:1], atol=1e-6)
    views = np.stack([ramp, ramp + 100.0])[None]  # (1, 2, h, w): view 0 is taken
    assert postprocess(views, preset="da3", image_hw=(H, W)).max() <= 1.0 + 1e-6
    pts = np.stack([ramp + 50, ramp - 50, ramp], axis=-1)[None]  # (1, h, w, 3): z is taken
    v = postprocess(pts, preset="moge", image_hw=(H, W), kind="points")
    assert 0.0 <= v.min() and v.max() <= 1.0 + 1e-6


@pytest.mark.parametrize(
    ("shape", "preset", "kind"),
    [((1, 2, 8, 8), "dav2", "map"), ((2, 8, 8), "dav2", "map"), ((8, 8), "da3", "map"),
     ((1, 8, 8, 2), "moge", "points"), ((1, 3, 8, 8), "moge", "points"),
     ((1, 1, 1, 8, 8), "da3", "map")],
)
def test_postprocess_rejects_unexpected_shapes(shape: tuple[int, ...], preset: str,
                                               kind: str) -> None:
    with pytest.raises(PriorError, match=r"expected an output of shape .* found \("):
        postprocess(np.zeros(shape, np.float32), preset=preset, image_hw=(H, W), kind=kind)  # type: ignore[arg-type]


def test_resize_map_keeps_non_finite_local() -> None:
    v = np.ones((20, 20), np.float32)
    v[:, :5] = np.inf  # a band with no prediction on the left quarter
    out = resize_map(v, (40, 40))
    assert np.isnan(out[:, :8]).all()  # non-finite becomes NaN, never inf
    assert np.isfinite(out[:, 12:]).all() and np.allclose(out[:, 12:], 1.0)
    assert not np.isinf(out).any()
    same = resize_map(v, (20, 20))
    assert np.isnan(same[:, :5]).all() and np.isfinite(same[:, 5:]).all()


def test_postprocess_mask_marks_no_prediction() -> None:
    m = np.ones((1, 10, 10), np.float32)
    mask = np.ones((1, 10, 10), np.float32)
    mask[0, :, :5] = 0.2
    v = postprocess(m, preset="moge", image_hw=(10, 10), mask=mask)
    assert np.isnan(v[:, :5]).all() and (v[:, 5:] == 1).all()


def test_prior_map_validates() -> None:
    with pytest.raises(PriorError, match="float32"):
        PriorMap(values=np.zeros((3, 3)), space="depth")  # type: ignore[arg-type]
    with pytest.raises(PriorError, match="space"):
        PriorMap(values=np.zeros((3, 3), np.float32), space="inverse")  # type: ignore[arg-type]
    with pytest.raises(PriorError, match="metric"):
        PriorMap(values=np.zeros((3, 3), np.float32), space="disparity", metric=True)
    assert PriorMap(values=np.zeros((3, 4), np.float32), space="depth").shape == (3, 4)
    assert issubclass(PriorError, GlassReconError)


def test_space_of_presets() -> None:
    assert space_of("dav2") == "disparity"
    assert space_of("dav2", metric=True) == "depth"
    assert space_of("da3") == "depth" and space_of("moge") == "depth"


# ---------------------------------------------------------------- the runner, end to end


@pytest.mark.parametrize("name", list(PRESET_OF))
def test_runner_output_is_known_function_at_image_size(models: dict[str, Path],
                                                       name: str) -> None:
    preset = PRESET_OF[name]
    prior = OnnxDepthPrior(models[name], preset=preset, threads=1)  # type: ignore[arg-type]
    assert isinstance(prior, DepthPrior)
    img = _ramps()
    result = prior.predict(img)
    assert result.values.shape == (H, W) and result.values.dtype == np.float32
    assert result.space == ("disparity" if preset == "dav2" else "depth")
    assert result.metric is False
    want = om.expected(img, preset)
    np.testing.assert_allclose(result.values, want, atol=0.02 + 1e-3 * np.abs(want).max())
    # channel order: an image with R and B swapped gives clearly different values
    swapped = om.expected(img[..., ::-1].copy(), preset)
    assert np.abs(result.values - swapped).mean() > 1.0


def test_runner_reads_sizes_from_model(models: dict[str, Path]) -> None:
    fixed = OnnxDepthPrior(models["dav2_fixed"], preset="dav2", threads=1)
    dyn = OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", threads=1)
    assert fixed.input_hw((480, 640)) == (518, 518)
    assert dyn.input_hw((480, 640)) == (518, 686)
    assert fixed.input_name == "image" and fixed.output_name == "depth"
    five = OnnxDepthPrior(models["da3_5d"], preset="da3", threads=1)
    assert five.num_views == 2 and five.input_hw((H, W)) == (504, 504)
    moge = OnnxDepthPrior(models["moge"], preset="moge", threads=1)
    assert moge.output_kind == "points" and moge.input_hw((H, W)) == (H, W)
    assert OnnxDepthPrior(models["moge_fixed"], preset="moge").input_hw((H, W)) == (70, 70)


def test_da3_takes_the_first_view(models: dict[str, Path]) -> None:
    prior = OnnxDepthPrior(models["da3_5d"], preset="da3", threads=1)
    v = prior.predict(_uniform(120, 130, 140)).values
    want = om.expected(_uniform(120, 130, 140), "da3")
    np.testing.assert_allclose(v, want, atol=0.02)  # view 1 would add DA3_VIEW_OFFSET


def test_moge_prefers_depth_output_applies_mask_and_feeds_num_tokens(
    models: dict[str, Path],
) -> None:
    img = _ramps()
    depth = OnnxDepthPrior(models["moge_depth"], preset="moge", threads=1)
    assert depth.output_name == "depth" and depth.output_kind == "map"
    np.testing.assert_allclose(depth.predict(img).values,
                               om.MOGE_DEPTH_FACTOR * om.expected(img, "moge"), atol=0.01)
    full = OnnxDepthPrior(models["moge_full"], preset="moge", threads=1, num_tokens=1200)
    assert full.mask_name == "mask"
    v = full.predict(img).values
    red_low = img[..., 0] <= 127  # the tiny model's mask is R / 255 > 0.5
    assert np.isnan(v[red_low]).all()
    assert np.isfinite(v[~red_low]).all()
    np.testing.assert_allclose(v[~red_low], (om.MOGE_DEPTH_FACTOR
                                             * om.expected(img, "moge"))[~red_low], atol=0.01)


def test_metric_flag_makes_depth_space(models: dict[str, Path]) -> None:
    prior = OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", metric=True, threads=1)
    r = prior.predict(_uniform(10, 20, 30))
    assert prior.space == "depth" and r.space == "depth" and r.metric is True


def _one_line_error(exc: pytest.ExceptionInfo[PriorError], path: Path) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg
    return msg


def test_bad_models_fail_with_one_line_naming_model(models: dict[str, Path],
                                                    tmp_path: Path) -> None:
    missing = tmp_path / "missing.onnx"
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(missing, preset="dav2")
    assert "not found" in _one_line_error(e, missing)
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(models["corrupt"], preset="dav2")
    assert "not a loadable ONNX model" in _one_line_error(e, models["corrupt"])
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(models["wrong_rank"], preset="dav2")
    msg = _one_line_error(e, models["wrong_rank"])
    assert "(1, 3, H, W)" in msg and "(1, 3, 518)" in msg and "rank 3" in msg
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(models["bad_output"], preset="dav2")
    msg = _one_line_error(e, models["bad_output"])
    assert "expects an output of shape (1, H, W)" in msg and "(1, 2, 518, 518)" in msg
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(models["moge"], preset="dav2")  # points (1, H, W, 3) is no dav2 output
    assert "found 'points'" in _one_line_error(e, models["moge"])
    with pytest.raises(PriorError) as e:
        OnnxDepthPrior(models["bad_output"], preset="moge")
    assert "points output" in _one_line_error(e, models["bad_output"])


def test_bad_output_found_only_at_run_time(tmp_path: Path) -> None:
    path = om.dav2_bad_output(tmp_path / "symbolic.onnx", size=28, symbolic_channels=True)
    prior = OnnxDepthPrior(path, preset="dav2", threads=1)  # (1, c, 28, 28) may fit
    with pytest.raises(PriorError) as e:
        prior.predict(_uniform(1, 2, 3))
    msg = _one_line_error(e, path)
    assert "output 'depth'" in msg and "found (1, 2, 28, 28)" in msg


def test_runner_rejects_bad_settings(models: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(PriorError, match="fixed at 518x518"):
        OnnxDepthPrior(models["dav2_fixed"], preset="dav2", input_size=364)
    with pytest.raises(PriorError, match="multiples of 14"):
        OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", input_size=(100, 100))
    with pytest.raises(PriorError, match="multiples of 14"):
        OnnxDepthPrior(om.dav2_fixed(tmp_path / "odd.onnx", size=500), preset="dav2")
    with pytest.raises(PriorError, match="not available"):
        OnnxDepthPrior(models["dav2_fixed"], preset="dav2", providers=["NoSuchProvider"])
    with pytest.raises(PriorError, match="threads"):
        OnnxDepthPrior(models["dav2_fixed"], preset="dav2", threads=0)
    with pytest.raises(PriorError, match="one float32 image input"):
        OnnxDepthPrior(models["moge_full"], preset="da3")  # num_tokens only for moge
    with pytest.raises(PriorError, match="uint8"):
        OnnxDepthPrior(models["dav2_fixed"], preset="dav2").predict(np.zeros((4, 4, 3)))  # type: ignore[arg-type]


def test_dynamic_views_and_input_size(models: dict[str, Path]) -> None:
    prior = OnnxDepthPrior(models["da3_5d_dynamic_n"], preset="da3", threads=1)
    assert prior.num_views == 1
    np.testing.assert_allclose(prior.predict(_uniform(9, 99, 199)).values,
                               om.expected(_uniform(9, 99, 199), "da3"), atol=0.02)
    small = OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", input_size=140, threads=1)
    assert small.input_hw((H, W)) == (140, 182)
    assert small.predict(_ramps()).values.shape == (H, W)


# ---------------------------------------------------------------- hashing and cache


class _Counting:
    """Wraps a prior and counts predict calls."""

    def __init__(self, inner: OnnxDepthPrior) -> None:
        self.inner = inner
        self.calls = 0

    @property
    def space(self) -> Space:
        return self.inner.space

    @property
    def metric(self) -> bool:
        return self.inner.metric

    @property
    def cache_key(self) -> str:
        return self.inner.cache_key

    def predict(self, rgb: npt.NDArray[np.uint8], /) -> PriorMap:
        self.calls += 1
        return self.inner.predict(rgb)


def test_cache_computes_once_per_model_and_image(models: dict[str, Path], tmp_path: Path) -> None:
    prior = _Counting(OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", threads=1))
    cache = PriorCache(prior_cache_dir(tmp_path))
    img = _ramps()
    first = cache.get_or_compute(prior, img)
    second = cache.get_or_compute(prior, img.copy())
    assert prior.calls == 1 and cache.hits == 1 and cache.misses == 1
    np.testing.assert_array_equal(first.values, second.values)
    assert second.space == "disparity" and second.metric is False
    path = cache.path_for(prior, img)
    sha = model_sha256(models["dav2_dynamic"])
    assert path.parent.parent == tmp_path / ".glassrecon" / "prior-cache"
    assert path.parent.name.startswith(sha + "-dav2-") and path.name == image_sha256(img) + ".npy"
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temp files left
    other = img.copy()
    other[0, 0, 0] ^= 1
    cache.get_or_compute(prior, other)
    assert prior.calls == 2
    # another model (other bytes) or other settings: another key
    other_model = OnnxDepthPrior(models["dav2_fixed"], preset="dav2")
    assert other_model.cache_key.split("-")[0] != sha
    sized = OnnxDepthPrior(models["dav2_dynamic"], preset="dav2", input_size=140)
    assert sized.cache_key != prior.cache_key and sized.cache_key.startswith(sha)
    # a corrupt cache file is a miss and is rewritten
    path.write_bytes(b"junk")
    assert cache.get(prior, img) is None
    again = cache.get_or_compute(prior, img)
    assert prior.calls == 3
    np.testing.assert_array_equal(again.values, first.values)
    assert cache.get(prior, img) is not None


def test_cache_rejects_unsafe_key(tmp_path: Path) -> None:
    class Bad:
        space = "depth"
        metric = False
        cache_key = "../escape"

        def predict(self, rgb: npt.NDArray[np.uint8], /) -> PriorMap:
            raise AssertionError

    with pytest.raises(PriorError, match="safe folder name"):
        PriorCache(tmp_path).get_or_compute(Bad(), _uniform(1, 2, 3))  # type: ignore[arg-type]


def test_model_hash_follows_file_content(tmp_path: Path) -> None:
    p = tmp_path / "m.onnx"
    p.write_bytes(b"a" * 100)
    first = model_sha256(p)
    assert model_sha256(p) == first
    p.write_bytes(b"b" * 100)
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10_000_000))
    assert model_sha256(p) != first
    assert image_sha256(_uniform(1, 2, 3)) != image_sha256(_uniform(1, 2, 3, h=W, w=H))
