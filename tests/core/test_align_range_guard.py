"""Robust alignment never returns a non-positive or range-collapsing scale (issue 12).

The regression scene (tests/scenes.py ``make_wall_scene``): one fronto-parallel wall
dominates the valid pixels around a large pane that returns nothing; a constant prediction
at the wall's distance fits the wall better than the distorted prior can and beats the
correct fit under the unguarded one-sided cost (scale about 0)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import RobustOptions, Space, align, range_ratio
from glassrecon_core.errors import AlignmentError
from glassrecon_core.evaluation.metrics import depth_metrics
from tests.scenes import make_wall_scene


def _oracle_absrel(prior: np.ndarray, gt: np.ndarray, space: Space) -> float:
    """Least squares of scale and shift against the ground truth over its valid pixels, in
    the prior's space: the best any affine alignment can do."""
    return depth_metrics(align(prior, gt, "global", space=space).depth, gt).absrel


def _prior(sc: object, space: Space) -> np.ndarray:
    return sc.prior_depth if space == "depth" else sc.prior_disparity  # type: ignore[attr-defined]


# ------------------------------------------------------------------ regression scene


@pytest.mark.parametrize("seed, space", [(6, "depth"), (6, "disparity"), (5, "depth"),
                                         (2, "disparity")])
def test_wall_with_doorway_is_within_1_5x_of_the_oracle(seed: int, space: Space) -> None:
    """Before the guard robust returned a near-constant depth here (scale ~0, 2.2-3.6x the
    oracle's AbsRel); global and local are within 1.1x."""
    sc = make_wall_scene(seed)
    prior = _prior(sc, space)
    oracle = _oracle_absrel(prior, sc.gt_m, space)
    a = align(prior, sc.raw_m, "robust", space=space)
    assert depth_metrics(a.depth, sc.gt_m).absrel <= 1.5 * oracle
    assert a.scale > 0 and a.diagnostics.range_ratio > 0.5
    assert a.diagnostics.fallback == "global: range collapse"
    # the unguarded method (kept for comparison) still collapses: the scene is a real trap
    b = align(prior, sc.raw_m, "robust", space=space, range_guard=False)
    assert abs(b.diagnostics.range_ratio) < 0.01
    assert depth_metrics(b.depth, sc.gt_m).absrel > 1.5 * oracle


@pytest.mark.parametrize("space", ["depth", "disparity"])
def test_flat_wall_seen_through_a_window_keeps_its_flat_fit(space: Space) -> None:
    """The counterpart: the scene IS flat (a see-through pane in a fronto-parallel wall), so
    a near-constant fit is right and least squares, pulled by the see-through returns, is
    two orders of magnitude off. The guard must not switch to it."""
    sc = make_wall_scene(1, kind="window")
    prior = _prior(sc, space)
    oracle = _oracle_absrel(prior, sc.gt_m, space)
    a = align(prior, sc.raw_m, "robust", space=space)
    g = align(prior, sc.raw_m, "global", space=space)
    assert depth_metrics(g.depth, sc.gt_m).absrel > 50 * oracle
    assert depth_metrics(a.depth, sc.gt_m).absrel <= 1.5 * oracle
    assert a.scale > 0
    assert a.diagnostics.range_ratio >= tol.ALIGN_RANGE_MIN_RATIO * (1 - 1e-9)
    assert a.diagnostics.fallback != "global: range collapse"


def test_anti_correlated_prior_gets_the_smallest_allowed_positive_scale() -> None:
    """A prior that decreases with depth (e.g. a disparity map passed as depth) has a
    negative least-squares scale; robust returns the floor instead, never a scale <= 0."""
    sc = make_wall_scene(3)
    prior = -sc.prior_depth
    g = align(prior, sc.raw_m, "global")
    assert g.scale < 0
    a = align(prior, sc.raw_m, "robust")
    assert a.scale > 0
    assert a.diagnostics.range_ratio == pytest.approx(tol.ALIGN_RANGE_MIN_RATIO, rel=1e-9)
    assert a.diagnostics.fallback == "robust: scale raised to the range floor"
    assert np.isfinite(a.depth).all() and (a.depth >= 0).all()
    assert align(prior, sc.raw_m, "robust", range_guard=False).scale < 0


def test_range_ratio_definition() -> None:
    """1 for an exact affine prior (both spaces), 0 for a constant prediction, negative for
    a negative scale; same value as the diagnostics of every method."""
    rng = np.random.default_rng(0)
    true = 1.5 + 3.0 * rng.random((40, 50))
    assert range_ratio((true - 0.3) / 0.8, true, 0.8) == pytest.approx(1.0, rel=1e-9)
    disp_prior = (1.0 / true - 0.05) / 0.4
    assert range_ratio(disp_prior, true, 0.4, space="disparity") == pytest.approx(1.0, rel=1e-9)
    assert range_ratio(true, true, 0.0) == 0.0
    assert range_ratio(true, true, -2.0) == pytest.approx(-2.0)
    for method in ("global", "local", "robust"):
        a = align(disp_prior, true, method, space="disparity")
        assert a.diagnostics.range_ratio == pytest.approx(
            range_ratio(disp_prior, true, a.scale, space="disparity"), rel=1e-12)
    assert np.isnan(align(true, true, "none").diagnostics.range_ratio)
    with pytest.raises(AlignmentError, match="valid pixel"):
        range_ratio(true, np.zeros_like(true), 1.0)


def test_range_guard_options_are_validated() -> None:
    with pytest.raises(AlignmentError, match="range_guard"):
        RobustOptions(range_guard=1)  # type: ignore[arg-type]
    with pytest.raises(AlignmentError, match="collapse_ratio"):
        RobustOptions(collapse_ratio=-0.1)
    with pytest.raises(AlignmentError, match="collapse_band"):
        RobustOptions(collapse_band=0.0)


# ------------------------------------------------------------------ property


def _field(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smooth random field in [-1, 1]."""
    v, u = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    f = sum(np.sin(rng.uniform(1, 6) * u + rng.uniform(1, 6) * v + rng.uniform(0, 6.3))
            for _ in range(3))
    return np.asarray(f / max(float(np.abs(f).max()), 1e-9))


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    space=st.sampled_from(["depth", "disparity"]),
    wall=st.floats(0.0, 0.98),
    glass=st.floats(0.0, 0.7),
    see_through=st.booleans(),
    distortion=st.floats(0.0, 0.15),
    negative=st.booleans(),
)
def test_robust_scale_is_positive_and_never_range_collapsing(
        seed: int, space: Space, wall: float, glass: float, see_through: bool,
        distortion: float, negative: bool) -> None:
    """Random scenes: a room (gradient + waves) of which ``wall`` of the image is one flat
    surface, a pane over ``glass`` of it (see-through 0.2-5 m behind, or no return), a prior
    distorted by up to 15 % (anti-correlated with depth when ``negative``), noise, holes."""
    rng = np.random.default_rng(seed)
    h, w = 48, 64
    true = 1.0 + 4.0 * rng.random() + rng.uniform(-1, 1) * _field(rng, h, w) * 0.8
    true = np.maximum(true, 0.3)
    flat = np.zeros((h, w), bool)
    flat[:, : int(round(wall * w))] = True
    true[flat] = float(rng.uniform(1.0, 6.0))
    raw = true * (1 + 0.003 * rng.standard_normal((h, w)))
    pane = np.zeros((h, w), bool)
    pane[: int(round(0.8 * h)), w - int(round(glass * w)):] = True
    raw[pane] = (true + rng.uniform(0.2, 5.0, (h, w)))[pane] if see_through else 0.0
    raw[rng.random((h, w)) < 0.02] = 0.0
    x = true if space == "depth" else 1.0 / true
    x = x * (1 + distortion * _field(rng, h, w)) * (1 + 0.005 * rng.standard_normal((h, w)))
    scale = float(np.exp(rng.uniform(np.log(0.05), np.log(20.0)))) * (-1 if negative else 1)
    prior = scale * x + scale * rng.uniform(-0.5, 0.5) * float(np.abs(x).min())
    a = align(prior, raw, "robust", space=space, seed=seed % 1000)
    assert a.scale > 0
    ratio = range_ratio(prior, raw, a.scale, space=space)
    assert ratio == pytest.approx(a.diagnostics.range_ratio, rel=1e-12)
    assert ratio >= tol.ALIGN_RANGE_MIN_RATIO * (1 - 1e-9)
    assert np.isfinite(a.depth).all() and (a.depth >= 0).all()
