from __future__ import annotations

import numpy as np
import pytest

from glassrecon_core.evaluation.metrics import (
    DepthMetrics,
    depth_metrics,
    mean_metrics,
    sensor_absrel,
    split_of,
)


def test_perfect_prediction() -> None:
    gt = np.array([[1.0, 2.0], [3.0, 0.0]])
    m = depth_metrics(gt, gt)
    assert (m.absrel, m.delta1, m.n) == (0.0, 1.0, 3)


def test_known_values_and_misses_count() -> None:
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[1.1, np.nan], [-3.0, 5.0]])
    m = depth_metrics(pred, gt)
    # pixel 1: 0.1 rel, delta ok; pixel 2: NaN -> miss (rel 1); pixel 3: negative -> miss
    assert m.n == 3
    assert m.absrel == pytest.approx((0.1 + 1 + 1) / 3)
    assert m.delta1 == pytest.approx(1 / 3)


def test_delta_threshold_is_strict() -> None:
    gt = np.array([1.0, 1.0])
    assert depth_metrics(np.array([1.25, 1 / 1.2499]), gt).delta1 == pytest.approx(0.5)


def test_region_and_empty() -> None:
    gt = np.ones((2, 2))
    pred = np.array([[1.0, 2.0], [1.0, 1.0]])
    region = np.array([[False, True], [False, False]])
    assert depth_metrics(pred, gt, region=region).absrel == pytest.approx(1.0)
    empty = depth_metrics(pred, np.zeros((2, 2)))
    assert empty.n == 0 and np.isnan(empty.absrel)
    with pytest.raises(ValueError, match="differ"):
        depth_metrics(np.ones((2, 3)), gt)


def test_easy_hard_split_uses_pixels_valid_in_both() -> None:
    gt = np.full((10, 10), 2.0)
    raw = gt.copy()
    raw[0, :5] = 0  # holes do not count
    assert sensor_absrel(raw, gt) == 0.0
    assert split_of(raw, gt) == "easy"
    raw[1] = 2.0 * 1.5  # 10 of 95 valid pixels off by 50% -> AbsRel ~ 0.053
    assert sensor_absrel(raw, gt) == pytest.approx(0.5 * 10 / 95)
    assert split_of(raw, gt) == "hard"
    assert split_of(gt * 1.0299, gt) == "easy"
    assert split_of(gt * 1.0301, gt) == "hard"


def test_mean_over_images_skips_empty() -> None:
    ms = [DepthMetrics(0.1, 0.9, 10), DepthMetrics(0.3, 0.7, 5), DepthMetrics(float("nan"), float("nan"), 0)]
    m = mean_metrics(ms)
    assert (m.absrel, m.delta1, m.n) == (pytest.approx(0.2), pytest.approx(0.8), 2)
    assert mean_metrics([]).n == 0


def test_region_may_be_an_id_mask() -> None:
    gt = np.ones((2, 2))
    pred = np.array([[1.0, 2.0], [1.0, 1.0]])
    ids = np.array([[0, 3], [0, 0]], np.uint8)
    assert depth_metrics(pred, gt, region=ids).absrel == pytest.approx(1.0)
