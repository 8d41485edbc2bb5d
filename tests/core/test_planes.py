from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from glassrecon_core.errors import DegenerateGeometryError
from glassrecon_core.planes import Plane, fit_plane


def _basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def test_recovers_a_known_plane() -> None:
    n = np.array([0.3, -0.2, -0.9])
    n /= np.linalg.norm(n)
    d = 2.5
    e1, e2 = _basis(n)
    rng = np.random.default_rng(0)
    ab = rng.uniform(-1, 1, size=(20, 2))
    pts = -d * n + ab[:, :1] * e1 + ab[:, 1:] * e2
    fit = fit_plane(pts)
    np.testing.assert_allclose(np.linalg.norm(fit.plane.normal), 1.0)
    # orientation convention: offset >= 0 (camera on the positive side)
    sign = np.sign(fit.plane.offset) * np.sign(d)
    np.testing.assert_allclose(fit.plane.normal * sign, n, atol=1e-12)
    assert fit.plane.offset == pytest.approx(d)
    assert fit.rms_m < 1e-12
    assert fit.residuals_m.shape == (20,)


def test_residuals_are_signed_point_to_plane_distances() -> None:
    pts = np.array([[0, 0, 2.0], [1, 0, 2.0], [0, 1, 2.0], [1, 1, 2.0]])
    pts_noisy = pts + np.array([[0, 0, 0.01], [0, 0, -0.01], [0, 0, -0.01], [0, 0, 0.01]])
    fit = fit_plane(pts_noisy)
    np.testing.assert_allclose(np.abs(fit.residuals_m), 0.01, atol=1e-12)
    assert fit.rms_m == pytest.approx(0.01)
    assert fit.plane.offset == pytest.approx(2.0)
    np.testing.assert_allclose(fit.plane.normal, [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize(
    ("pts", "match"),
    [
        (np.zeros((2, 3)), "at least 3 points, got 2"),
        (np.array([[0, 0, 1], [1, 1, 1], [2, 2, 1.0]]), "collinear"),
        (np.array([[0, 0, 1], [1, 0, 1], [2, 1e-5, 1], [3, 0, 1.0]]), "collinear"),
        (np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1.0]]), "coincide"),
        (np.array([[0, 0, np.nan], [1, 0, 1], [0, 1, 1.0]]), "NaN"),
        (np.zeros((4, 2)), r"\(N, 3\)"),
    ],
)
def test_degenerate_point_sets_are_refused(pts: np.ndarray, match: str) -> None:
    with pytest.raises(DegenerateGeometryError, match=match):
        fit_plane(pts, where="sample s1 instance 2")


def test_error_names_where() -> None:
    with pytest.raises(DegenerateGeometryError, match="^sample s1 instance 2: "):
        fit_plane(np.zeros((1, 3)), where="sample s1 instance 2")


unit = arrays(np.float64, 3, elements=st.floats(-1, 1)).filter(lambda v: np.linalg.norm(v) > 0.2)


@settings(max_examples=60, deadline=None)
@given(n=unit, d=st.floats(0.2, 20), seed=st.integers(0, 2**31 - 1))
def test_fit_to_coplanar_points_has_zero_residual(n: np.ndarray, d: float, seed: int) -> None:
    n = n / np.linalg.norm(n)
    e1, e2 = _basis(n)
    ab = np.random.default_rng(seed).uniform(-3, 3, size=(8, 2))
    pts = -d * n + ab[:, :1] * e1 + ab[:, 1:] * e2
    fit = fit_plane(pts)
    assert fit.rms_m < 1e-9 * max(1.0, d)
    assert abs(abs(float(fit.plane.normal @ n)) - 1) < 1e-9


def test_plane_normalises_and_refuses_zero_normal() -> None:
    p = Plane(np.array([0, 0, 2.0]), 1.0)
    np.testing.assert_allclose(p.normal, [0, 0, 1])
    with pytest.raises(DegenerateGeometryError):
        Plane(np.zeros(3), 1.0)


def test_non_numeric_points_and_a_plane_through_the_camera() -> None:
    import math

    from glassrecon_core.errors import DegenerateGeometryError
    from glassrecon_core.planes import fit_plane

    with pytest.raises(DegenerateGeometryError, match=r"clicks: points must be \(N, 3\) numbers"):
        fit_plane([["a", "b", "c"]] * 3, where="clicks")  # a bare ValueError before
    plane = fit_plane([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]).plane
    assert plane.offset == 0.0 and math.copysign(1.0, plane.offset) == 1.0  # was -0.0
