"""Relative error maps, outlines, colour scale."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.errors import GlassReconError
from glassrecon_core.evaluation import errormap
from glassrecon_core.evaluation.colormap import colorize
from glassrecon_core.evaluation.metrics import depth_metrics


def _pair(seed: int = 0, shape: tuple[int, int] = (30, 40)) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 5.0, shape).astype(np.float32)
    gt[rng.random(shape) < 0.1] = 0.0  # excluded
    pred = (gt * rng.uniform(0.8, 1.2, shape)).astype(np.float32)
    pred[rng.random(shape) < 0.05] = 0.0  # misses
    pred[0, 0] = np.nan
    pred[0, 1] = -1.0
    pred[0, 2] = np.inf
    return pred, gt


def test_relative_error_is_the_absrel_term() -> None:
    pred, gt = _pair()
    e = errormap.relative_error(pred, gt)
    m = depth_metrics(pred, gt)
    assert e.valid.sum() == m.n
    assert e.absrel == pytest.approx(m.absrel, rel=1e-6)
    assert e.rel.dtype == np.float32 and np.isfinite(e.rel).all()
    assert (e.rel[~e.valid] == 0).all()
    assert (e.rel[e.miss] == 1.0).all()
    hit = e.valid & ~e.miss
    np.testing.assert_allclose(e.rel[hit], np.abs(pred[hit] - gt[hit]) / gt[hit], rtol=1e-6)


def test_relative_error_marks_misses_and_invalid_gt() -> None:
    gt = np.array([[1.0, 2.0, 0.0, np.nan]], np.float32)
    pred = np.array([[1.5, 0.0, 3.0, 1.0]], np.float32)
    e = errormap.relative_error(pred, gt)
    assert e.valid.tolist() == [[True, True, False, False]]
    assert e.miss.tolist() == [[False, True, False, False]]
    assert e.rel.tolist() == [[0.5, 1.0, 0.0, 0.0]]
    empty = errormap.relative_error(np.ones((2, 2)), np.zeros((2, 2)))
    assert np.isnan(empty.absrel) and not empty.valid.any()


def test_relative_error_rejects_bad_shapes() -> None:
    with pytest.raises(GlassReconError, match="differ"):
        errormap.relative_error(np.ones((2, 3)), np.ones((3, 2)))
    with pytest.raises(GlassReconError, match=r"\(H, W\)"):
        errormap.relative_error(np.ones((2, 3, 1)), np.ones((2, 3, 1)))


@settings(max_examples=60, deadline=None)
@given(st.floats(min_value=1e-6, max_value=1e6, allow_nan=False))
def test_nice_ceiling_is_the_smallest_125_at_or_above(x: float) -> None:
    v = errormap.nice_ceiling(x)
    assert v * (1 + 1e-6) >= x
    mant = v / 10 ** np.floor(np.log10(v) + 1e-12)
    assert round(mant, 9) in (1.0, 2.0, 5.0)
    # the next smaller 1-2-5 number is below x
    smaller = {1.0: v / 2, 2.0: v / 2, 5.0: v * 2 / 5}[round(mant, 9)]
    assert smaller < x * (1 + 1e-9)


def test_nice_ceiling_values() -> None:
    assert [errormap.nice_ceiling(x) for x in (0.03, 0.1, 0.11, 0.2, 0.21, 0.7, 1.0, 3.0)] == [
        0.05, 0.1, 0.2, 0.2, 0.5, 1.0, 1.0, 5.0]
    with pytest.raises(GlassReconError):
        errormap.nice_ceiling(0.0)


def test_shared_error_max_covers_every_map() -> None:
    pred, gt = _pair()
    a = errormap.relative_error(pred, gt)
    b = errormap.relative_error(gt * 1.5, gt)  # 50 % everywhere
    only_a = errormap.shared_error_max([a])
    both = errormap.shared_error_max([a, b])
    assert both >= only_a
    assert both == 0.5
    assert errormap.shared_error_max([]) == errormap.DEFAULT_ERROR_MAX
    perfect = errormap.relative_error(gt, gt)
    assert errormap.shared_error_max([perfect]) == 0.01  # floor
    assert errormap.shared_error_max([errormap.relative_error(gt * 9, gt)]) == 1.0  # cap


def _two_panes() -> np.ndarray:
    m = np.zeros((20, 30), np.int32)
    m[3:9, 4:12] = 1
    m[3:9, 12:20] = 2  # touches pane 1
    m[12:20, 0:6] = 3  # touches the image border
    return m


def test_outline_mask_is_the_instance_boundary() -> None:
    m = _two_panes()
    line = errormap.outline_mask(m)
    assert not line[m == 0].any()  # drawn inside the panes only
    inner = np.zeros_like(line)
    inner[4:8, 5:11] = True
    assert not line[inner].any()  # interior of pane 1 untouched
    assert line[3, 4:12].all() and line[8, 4:12].all()  # top and bottom rows of pane 1
    assert line[5, 11] and line[5, 12]  # shared edge of panes 1 and 2, both sides
    assert not line[19, 2] and not line[15, 0]  # the image border is no boundary
    assert line[12, 2] and line[15, 5]
    thick = errormap.outline_mask(m, thickness=3)
    assert thick.sum() > line.sum() and (thick | ~line).all()
    with pytest.raises(GlassReconError, match="thickness"):
        errormap.outline_mask(m, thickness=0)


def test_error_image_colours_and_outlines() -> None:
    m = _two_panes()
    gt = np.full(m.shape, 2.0, np.float32)
    gt[0, :] = 0.0  # no GT: black
    pred = gt * 1.1
    e = errormap.relative_error(pred, gt)
    img = errormap.error_image(e, vmax=0.2)
    assert img.shape == (*m.shape, 3) and img.dtype == np.uint8
    assert (img[0] == 0).all()
    np.testing.assert_array_equal(img[5, 25], colorize(np.array([[0.1]]), vmin=0, vmax=0.2)[0, 0])
    out = errormap.error_image(e, vmax=0.2, instances=m)
    line = errormap.outline_mask(m)
    assert (out[line] == 255).all()
    halo = np.zeros_like(line)
    halo[2, 5] = True  # just above pane 1
    assert (out[halo] == 0).all()
    far = np.zeros_like(line)
    far[15, 25] = True
    np.testing.assert_array_equal(out[far], img[far])
    assert errormap.outline_thickness((480, 640)) == 2 and errormap.outline_thickness((120, 160)) == 1
    with pytest.raises(GlassReconError, match="vmax"):
        errormap.error_image(e, vmax=0.0)
    with pytest.raises(GlassReconError, match="differ"):
        errormap.draw_outlines(img, m[:-1])
