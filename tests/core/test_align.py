"""Alignment: global / local (published) / robust (ours) / none, depth and disparity."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core import tolerances as tol
from glassrecon_core.alignment import (
    Alignment,
    LocalOptions,
    Method,
    RobustOptions,
    Space,
    align,
    apply_alignment,
    draw_local_samples,
    fit_draws,
    plain_local_loop,
    valid_pixels,
)
from glassrecon_core.alignment.l1bound import l1_error, select_l1
from glassrecon_core.errors import AlignmentError, GlassReconError

H, W = 96, 128
S_TRUE, T_TRUE = 0.8, 0.3


def _room(h: int = H, w: int = W, seed: int = 0) -> np.ndarray:
    """Smooth positive 'true depth' field, 1.5 .. 5 m."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    a = rng.uniform(0.5, 1.5, 4)
    return 2.0 + a[0] * u + a[1] * v + 0.4 * np.sin(6 * a[2] * u) * np.cos(4 * a[3] * v)


def _prior_of(true: np.ndarray, s: float = S_TRUE, t: float = T_TRUE) -> np.ndarray:
    """The prior that maps to ``true`` under s * prior + t."""
    return ((true - t) / s).astype(np.float64)


def _see_through(true: np.ndarray, frac: float, seed: int = 0, noise: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Raw depth with a block of ``frac`` of the pixels seeing 0.5-3 m behind the true
    surface (glass), plus relative noise; returns (raw, glass mask)."""
    rng = np.random.default_rng(seed)
    h, w = true.shape
    glass = np.zeros((h, w), bool)
    gw = int(round(w * frac))
    glass[:, w - gw:] = True  # a pane over the right part of the image
    raw = true * (1 + noise * rng.standard_normal(true.shape))
    behind = 0.5 + 2.5 * rng.random(true.shape)
    raw[glass] = true[glass] + behind[glass]
    return raw, glass


# ------------------------------------------------------------------ exact recovery


@pytest.mark.parametrize("method", ["global", "local", "robust"])
@pytest.mark.parametrize("space", ["depth", "disparity"])
def test_exact_recovery_without_outliers(method: Method, space: Space) -> None:
    true = _room()
    if space == "depth":
        prior = _prior_of(true)
    else:  # disparity prior: 1/true = s * prior + t
        prior = (1.0 / true - 0.05) / 0.4
    a = align(prior, true, method, space=space, seed=3)
    s_want, t_want = (S_TRUE, T_TRUE) if space == "depth" else (0.4, 0.05)
    assert a.scale == pytest.approx(s_want, rel=1e-9)
    assert a.shift == pytest.approx(t_want, rel=1e-9, abs=1e-11)
    np.testing.assert_allclose(a.depth, true, rtol=1e-5)
    assert isinstance(a, Alignment) and a.method == method and a.space == space
    assert a.depth.dtype == np.float32 and a.depth.shape == true.shape
    assert a.diagnostics.n_valid == true.size
    assert a.diagnostics.inlier_fraction == 1.0


def test_none_returns_metric_prior_as_is() -> None:
    prior = _room().astype(np.float32)
    prior[0, 0] = np.nan
    prior[0, 1] = -1.0
    a = align(prior, np.zeros_like(prior), "none")  # no sensor depth needed
    assert (a.scale, a.shift, a.method) == (1.0, 0.0, "none")
    assert a.depth[0, 0] == 0 and a.depth[0, 1] == 0
    np.testing.assert_array_equal(a.depth[1:], prior[1:])
    d = align(1.0 / prior[1:], np.zeros_like(prior[1:]), "none", space="disparity")
    np.testing.assert_allclose(d.depth, prior[1:], rtol=1e-6)


# ------------------------------------------------------------------ robust


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_robust_recovers_scale_shift_with_40pct_see_through(seed: int) -> None:
    """40 % of the valid pixels see 0.5-3 m behind the glass; Kinect-like 0.3 % noise."""
    true = _room(seed=seed)
    raw, glass = _see_through(true, 0.40, seed=seed, noise=0.003)
    prior = _prior_of(true)
    assert glass.mean() == pytest.approx(0.40, abs=0.01)
    a = align(prior, raw, "robust", seed=seed)
    assert a.scale == pytest.approx(S_TRUE, rel=0.01)
    assert a.shift == pytest.approx(T_TRUE, rel=0.01)
    assert a.diagnostics.inlier_fraction == pytest.approx(0.60, abs=0.02)
    # the scenario is hard: least squares over every pixel is far off
    g = align(prior, raw, "global")
    assert abs(g.scale / S_TRUE - 1) > 0.05 or abs(g.shift / T_TRUE - 1) > 0.05


def test_robust_is_exact_with_40pct_see_through_and_no_noise() -> None:
    true = _room(seed=8)
    raw, _ = _see_through(true, 0.40, seed=8)
    a = align(_prior_of(true), raw, "robust", seed=0)
    assert a.scale == pytest.approx(S_TRUE, rel=1e-6)
    assert a.shift == pytest.approx(T_TRUE, rel=1e-6)


def test_robust_survives_see_through_majority_where_local_fails() -> None:
    """60 % of the valid pixels see 0.5-3 m behind the glass: the L1 score of the
    published method prefers lines through the wrong returns; the one-sided score does not."""
    true = _room(seed=4)
    raw, _ = _see_through(true, 0.60, seed=4, noise=0.005)
    prior = _prior_of(true)
    r = align(prior, raw, "robust", seed=0)
    loc = align(prior, raw, "local", seed=0)
    assert r.scale == pytest.approx(S_TRUE, rel=0.01) and r.shift == pytest.approx(T_TRUE, rel=0.02)
    err_r = np.abs(r.depth - true).mean()
    err_l = np.abs(loc.depth - true).mean()
    assert err_r < 0.2 * err_l


def test_robust_disparity_with_see_through() -> None:
    true = _room(seed=5)
    raw, _ = _see_through(true, 0.45, seed=5, noise=0.005)
    prior = (1.0 / true - 0.05) / 0.4
    a = align(prior, raw, "robust", space="disparity", seed=1)
    assert a.scale == pytest.approx(0.4, rel=0.01)
    assert a.shift == pytest.approx(0.05, rel=0.03)
    assert np.abs(a.depth / true - 1).mean() < 0.01


def test_robust_uses_mask_when_given() -> None:
    true = _room(seed=6)
    raw, glass = _see_through(true, 0.5, seed=6)
    prior = _prior_of(true)
    a = align(prior, raw, "robust", mask=glass.astype(np.uint8), seed=0)
    assert a.diagnostics.mask_used
    assert a.diagnostics.n_valid == int((~glass).sum())
    assert a.scale == pytest.approx(S_TRUE, rel=1e-9)
    b = align(prior, raw, "robust", mask=glass, use_mask=False, seed=0)
    assert not b.diagnostics.mask_used and b.diagnostics.n_valid == raw.size
    # a mask covering (almost) everything is ignored rather than starving the fit
    c = align(prior, raw, "robust", mask=np.ones_like(glass), seed=0)
    assert not c.diagnostics.mask_used


def test_robust_options_are_validated_and_documented() -> None:
    with pytest.raises(AlignmentError, match="unknown option"):
        align(_prior_of(_room()), _room(), "robust", bogus=1)
    with pytest.raises(AlignmentError, match="inlier_threshold"):
        RobustOptions(inlier_threshold=0.0)
    with pytest.raises(AlignmentError, match="front_cap"):
        RobustOptions(front_cap=0.5)
    with pytest.raises(AlignmentError, match="polish must be"):
        RobustOptions(polish="l2")  # type: ignore[arg-type]
    with pytest.raises(AlignmentError, match="polish_keep"):
        RobustOptions(polish_keep=2.0)
    with pytest.raises(AlignmentError, match="sample_size"):
        align(_prior_of(_room()), _room(), "local", sample_size=1)
    with pytest.raises(AlignmentError, match="takes no options"):
        align(_prior_of(_room()), _room(), "global", rows=3)
    doc = RobustOptions.__doc__ or ""
    for f in RobustOptions.__dataclass_fields__:
        assert f in doc, f"RobustOptions docstring does not document {f}"


# ------------------------------------------------------------------ local == plain loop


def _noisy_case(seed: int, h: int = H, w: int = W) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    true = _room(h, w, seed=seed)
    raw, _ = _see_through(true, 0.3, seed=seed, noise=0.01)
    raw[rng.random(raw.shape) < 0.05] = 0.0  # holes
    raw = np.round(raw * 4000) / 4000  # uint16 quantisation
    prior = _prior_of(true) * (1 + 0.02 * rng.standard_normal(true.shape))
    prior[rng.random(raw.shape) < 0.01] = np.nan
    return prior.astype(np.float32), raw.astype(np.float32)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("space", ["depth", "disparity"])
def test_local_equals_plain_loop(seed: int, space: Space) -> None:
    prior, raw = _noisy_case(seed)
    if space == "disparity":
        prior = (1.0 / np.where(prior > 0, prior, np.nan)).astype(np.float32)
    a = align(prior, raw, "local", space=space, seed=seed)
    b = plain_local_loop(prior, raw, space=space, seed=seed)
    assert a.diagnostics.chosen_candidate == b.diagnostics.chosen_candidate >= 0
    assert a.diagnostics.chosen_patch == b.diagnostics.chosen_patch
    assert (a.scale, a.shift) == (b.scale, b.shift)
    assert a.diagnostics.score == b.diagnostics.score
    assert a.diagnostics.n_candidates == b.diagnostics.n_candidates
    np.testing.assert_array_equal(a.depth, b.depth)


def test_local_equals_plain_loop_with_shared_draws_and_options() -> None:
    prior, raw = _noisy_case(7)
    ok = valid_pixels(prior, raw)
    draws = draw_local_samples(ok, rows=3, cols=5, iterations=40, sample_size=6, seed=11)
    kw: dict[str, Any] = dict(rows=3, cols=5, iterations=40, sample_size=6)
    a = align(prior, raw, "local", draws=draws, **kw)
    b = plain_local_loop(prior, raw, draws=draws, **kw)
    assert a.diagnostics.chosen_candidate == b.diagnostics.chosen_candidate
    assert (a.scale, a.shift) == (b.scale, b.shift)
    # the same seed gives the same draws inside align
    c = align(prior, raw, "local", seed=11, **kw)
    assert (c.scale, c.shift) == (a.scale, a.shift)


def test_local_picks_the_first_of_tied_candidates() -> None:
    """Noise-free affine data: all candidates fit exactly; the plain loop keeps the
    first strictly-better one, and so must the vectorised selection."""
    true = _room(48, 64)
    prior = _prior_of(true)
    a = align(prior, true, "local", seed=0)
    b = plain_local_loop(prior, true, seed=0)
    assert a.diagnostics.chosen_candidate == b.diagnostics.chosen_candidate


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 3000),
    c=st.integers(1, 60),
    seed=st.integers(0, 2**31 - 1),
    outliers=st.floats(0.0, 0.7),
    dup=st.booleans(),
)
def test_select_l1_is_exact(n: int, c: int, seed: int, outliers: float, dup: bool) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1, 3, n)
    if rng.random() < 0.2:
        p = np.round(p, 1)  # many equal prior values
    y = 1.7 * p + 0.4 + 0.05 * rng.standard_normal(n)
    k = rng.random(n) < outliers
    y[k] += rng.uniform(0.5, 5, k.sum())
    s = 1.7 + 0.3 * rng.standard_normal(c)
    t = 0.4 + 0.3 * rng.standard_normal(c)
    if dup and c > 2:
        s[c // 2], t[c // 2] = s[0], t[0]  # exact tie: first must win
    if rng.random() < 0.2:
        s[-1] = s[0]  # same slope as another candidate
    scores = [l1_error(float(a), float(b), p, y) for a, b in zip(s, t, strict=True)]
    want = int(np.argmin(scores))
    got, score, _ = select_l1(s, t, p, y, groups=int(rng.integers(1, 80)),
                               bins=int(rng.integers(1, 300)))
    assert got == want
    assert score == scores[want]


# ------------------------------------------------------------------ draws


def test_draws_follow_the_published_grid() -> None:
    h, w = 50, 67  # not multiples of 4: rows 48-49 and cols 64-66 are never sampled
    valid = np.ones((h, w), bool)
    valid[:12, :16] = False  # patch 0 empty
    valid[12:24, 16:32] = False
    valid[12, 16:25] = True  # patch 5 has 9 valid pixels < 10: skipped
    d = draw_local_samples(valid, seed=0)
    assert d.indices.shape == (14 * 100, 10)
    assert d.n_patches_skipped == 2
    rows, cols = d.indices // w, d.indices % w
    assert rows.max() < 48 and cols.max() < 64
    assert valid.ravel()[d.indices].all()
    for k in range(d.indices.shape[0]):
        assert np.unique(d.indices[k]).size == 10
        pr, pc = divmod(int(d.patch[k]), 4)
        assert ((rows[k] // 12) == pr).all() and ((cols[k] // 16) == pc).all()
    # deterministic by seed, different for another seed
    d2 = draw_local_samples(valid, seed=0)
    np.testing.assert_array_equal(d.indices, d2.indices)
    assert not np.array_equal(d.indices, draw_local_samples(valid, seed=1).indices)


def test_draws_without_replacement_are_uniform() -> None:
    valid = np.zeros((4, 4), bool)
    valid[0, :3] = True  # patch (0, 0) of a 1x1 grid: 3 valid pixels, draws of 2
    d = draw_local_samples(valid, rows=1, cols=1, iterations=3000, sample_size=2, seed=0)
    pairs = np.sort(d.indices, axis=1)
    _, counts = np.unique(pairs, axis=0, return_counts=True)
    assert counts.size == 3 and counts.min() > 850  # each of the 3 pairs ~1000 times
    big = np.ones((12, 12), bool)  # rejection path (n >= 4 m^2)
    d = draw_local_samples(big, rows=1, cols=1, iterations=2000, sample_size=3, seed=0)
    assert all(np.unique(r).size == 3 for r in d.indices)
    hist = np.bincount(d.indices.ravel(), minlength=144)  # ~41.7 each
    assert hist.min() > 15 and hist.max() < 75


def test_fit_draws_skips_degenerate_draws() -> None:
    prior = np.ones((4, 4))
    prior[0, 0] = 2.0
    raw = np.full((4, 4), 3.0)
    idx = np.array([[1, 2, 3], [0, 1, 2]])
    s, t, ok = fit_draws(prior, raw, idx)
    assert not ok[0] and ok[1]
    assert s[0] == 0 and t[0] == 0
    assert s[1] == pytest.approx(0.0) and t[1] == pytest.approx(3.0)


# ------------------------------------------------------------------ disparity and output


def test_disparity_round_trip() -> None:
    true = _room(seed=2)
    disp_prior = 2.5 * (1.0 / true) - 0.1  # affine in disparity
    for method in ("global", "local", "robust"):
        a = align(disp_prior, true, method, space="disparity", seed=0)
        np.testing.assert_allclose(a.depth, true, rtol=1e-5)
        np.testing.assert_allclose(apply_alignment(disp_prior, a.scale, a.shift, space="disparity"),
                                   a.depth)


def test_disparity_near_zero_or_negative_gives_zero() -> None:
    prior = np.array([[1.0, 0.0, -1.0, 1e-9, np.nan, np.inf]])
    d = apply_alignment(prior, 1.0, 0.0, space="disparity")
    assert d.tolist() == [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
    assert np.isfinite(d).all() and (d >= 0).all()
    assert apply_alignment(prior, -2.0, 0.5).tolist() == [[0.0, 0.5, 2.5, 0.5, 0.0, 0.0]]


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("method", ["global", "local", "robust"])
def test_all_invalid_raises(method: Method) -> None:
    prior = _prior_of(_room())
    for raw in (np.zeros((H, W)), np.full((H, W), np.nan), np.full((H, W), 150.0)):
        with pytest.raises(AlignmentError, match="valid pixel"):
            align(prior, raw, method)
    with pytest.raises(AlignmentError, match="valid pixel"):
        align(np.full((H, W), np.nan), _room(), method)


@pytest.mark.parametrize("method", ["global", "local", "robust"])
def test_constant_prior_raises(method: Method) -> None:
    with pytest.raises(AlignmentError, match="constant"):
        align(np.full((H, W), 0.3), _room(), method)


def test_nan_prior_pixels_are_excluded() -> None:
    true = _room()
    prior = _prior_of(true)
    prior[::3, ::2] = np.nan
    for method in ("global", "local", "robust"):
        a = align(prior, true, method)
        assert a.scale == pytest.approx(S_TRUE, rel=1e-9)
        assert a.diagnostics.n_valid == int(np.isfinite(prior).sum())
        assert (a.depth[::3, ::2] == 0).all()


def test_sparse_valid_local_falls_back_to_global() -> None:
    true = _room()
    raw = np.zeros_like(true)
    raw[5, :9] = true[5, :9]  # 9 valid pixels: no patch has 10
    a = align(_prior_of(true), raw, "local")
    assert a.diagnostics.fallback == "global: no candidate"
    assert a.diagnostics.n_candidates == 0
    assert a.scale == pytest.approx(S_TRUE) and a.shift == pytest.approx(T_TRUE)
    b = plain_local_loop(_prior_of(true), raw)
    assert (b.scale, b.shift) == pytest.approx((a.scale, a.shift))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(method="median"), "unknown method"),
        (dict(method="local", space="log"), "unknown space"),
        (dict(method="local", prior=np.ones((3, 4, 2))), "2-D"),
        (dict(method="local", prior=np.ones((5, 4))), "prior is 4x5"),
        (dict(method="local", mask=np.ones((2, 2))), "glass mask"),
        (dict(method="local", valid=np.ones((2, 2), bool)), "valid mask"),
        (dict(method="local", prior=np.array([["a"] * 4] * 3)), "numeric"),
    ],
)
def test_bad_input_messages(kwargs: dict[str, Any], match: str) -> None:
    args: dict[str, Any] = dict(prior=np.ones((3, 4)), raw=np.ones((3, 4)))
    args.update(kwargs)
    prior, raw, method = args.pop("prior"), args.pop("raw"), args.pop("method")
    with pytest.raises(AlignmentError, match=match) as exc:
        align(prior, raw, method, **args)
    assert isinstance(exc.value, GlassReconError) and isinstance(exc.value, ValueError)


def test_valid_pixels_rule() -> None:
    prior = np.array([[1.0, 1.0, np.nan, 1.0, 1.0, 1.0]])
    raw = np.array([[0.01, 0.02, 1.0, 99.9, 100.0, np.inf]])
    assert valid_pixels(prior, raw).tolist() == [[False, True, False, True, False, False]]
    assert tol.DEPTH_VALID_MIN_M == 0.01 and tol.DEPTH_VALID_MAX_M == 100.0


# ------------------------------------------------------------------ determinism, diagnostics


@pytest.mark.parametrize("method", ["local", "robust"])
def test_deterministic_by_seed(method: Method) -> None:
    prior, raw = _noisy_case(3)
    a = align(prior, raw, method, seed=5)
    b = align(prior, raw, method, seed=5)
    assert (a.scale, a.shift) == (b.scale, b.shift)
    np.testing.assert_array_equal(a.depth, b.depth)
    c = align(prior, raw, method, seed=6)
    assert a.diagnostics.n_candidates > 0 and c.diagnostics.n_candidates > 0


def test_diagnostics_are_json_ready() -> None:
    prior, raw = _noisy_case(1)
    for method in ("global", "local", "robust", "none"):
        d = align(prior, raw, method).diagnostics.to_json()
        assert set(d) >= {"n_valid", "n_candidates", "chosen_candidate", "chosen_patch",
                          "inlier_fraction", "fallback", "seconds"}
        assert all(not (isinstance(v, float) and not math.isfinite(v)) for v in d.values())
    assert LocalOptions().rows == 4 and LocalOptions().iterations == 100
