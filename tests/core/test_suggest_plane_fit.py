"""One plane fit (issue 25): the suggestions' ring plane makes its planes with planes.py,
its three-point MSAC hypotheses (``planes_through``) as its least-squares refits
(``fit_plane``); no other module of glassrecon_core computes a plane of its own."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.planes import fit_plane, planes_through

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_planes_through_agrees_with_fit_plane_on_three_points(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-2, 2, size=(8, 3, 3)) + np.array([0.0, 0.0, 3.0])
    nrm, off, good = planes_through(pts[:, 0], pts[:, 1], pts[:, 2])
    for i in range(8):
        fit = fit_plane(pts[i], collinear_ratio=0.0)
        assert good[i]
        assert np.allclose(nrm[i], fit.plane.normal, atol=1e-9) and abs(off[i] - fit.plane.offset) < 1e-9
        assert off[i] >= 0 and abs(np.linalg.norm(nrm[i]) - 1) < 1e-12


def test_a_degenerate_triple_is_not_good() -> None:
    a = np.array([[0.0, 0, 1], [0, 0, 1]])
    b = np.array([[1.0, 0, 1], [0, 0, 1]])
    c = np.array([[2.0, 0, 1], [0, 1, 2]])  # collinear; coincident a, b
    nrm, off, good = planes_through(a, b, c)
    assert good.tolist() == [False, False] and np.isfinite(nrm).all() and np.isfinite(off).all()


def test_no_plane_is_computed_outside_planes_py() -> None:
    """``np.cross`` of two point differences or an SVD of points is a plane fit: only
    planes.py has one (the synthetic world's cross products build its boxes, not fits)."""
    bad = []
    for p in sorted((ROOT / "glassrecon_core" / "suggest").rglob("*.py")):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Attribute) and node.attr in ("cross", "svd"):
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert bad == []
