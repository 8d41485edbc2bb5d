"""The exact L1 selection of ``local``: which of C candidates (s_c, t_c) has the lowest
``sum |s_c p + t_c - y|`` over N valid pixels, in O(N + C * groups) memory and without a
C x N matrix, returning exactly what the plain loop's :func:`l1_error` would pick.

The quantity bounded here is the prediction's error ``s p + t - y`` (the negative of the
residual of :func:`~.common.rel_residual`; the L1 score does not depend on the sign).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from glassrecon_core import tolerances as tol

__all__ = ["l1_error", "select_l1"]


def l1_error(s: float, t: float, p: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> float:
    """sum |s * p + t - y| over the valid pixels: THE score of the published method.
    Shared by the plain loop and the vectorised selection (identical arithmetic)."""
    return float(np.abs(s * p + t - y).sum())


def _cum0(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Prefix sums with a leading 0: out[k] = sum of x[:k]."""
    out = np.empty(x.size + 1)
    out[0] = 0.0
    np.cumsum(x, out=out[1:])
    return out


def select_l1(
    s: npt.NDArray[np.float64],
    t: npt.NDArray[np.float64],
    p: npt.NDArray[np.float64],
    y: npt.NDArray[np.float64],
    *,
    groups: int = 64,
    bins: int = 256,
    screen_pixels: int = 256,
    chunk_elems: int = 1 << 20,
) -> tuple[int, float, int]:
    """Index of the candidate with the lowest ``sum |s_c p + t_c - y|`` (first on ties),
    its score, and how many candidates needed explicit residual windows.

    s, t: (C,) candidates; p, y: (N,) float64 valid pixels. Exact: returns what
    ``argmin([l1_error(s_c, t_c, p, y) for c])`` returns, in O(N + C * groups) memory
    (never a C x N matrix):

    1. reference c0 = best candidate on a fixed random pixel subsample; its prediction
       errors e0 = s0 p + t0 - y;
    2. pixels are bucketed into ``groups`` uniform bins of p times ``bins`` uniform bins
       of e0 (clipped at +-R, R = 8 x median |e0|) and laid out bucket by bucket (one
       radix sort), with prefix sums of e0, |e0| and p. For candidate c the deviation
       d = (s - s0) p + (t - t0) lies in [dlo, dhi] over a group's p range, so every
       pixel in an e0 bin below bin(-dhi) has e = e0 + d < 0 and every pixel in a bin
       above bin(-dlo) has e > 0 (bin() is monotone): their sum |e| is exact from prefix
       sums. Only the buckets between (a narrow window for candidates near c0) are
       uncertain, bounded by |sum e| <= sum |e| <= sum |e0| + n max |d|;
    3. candidates whose lower bound exceeds the best upper bound are dropped; the others
       get their windows summed explicitly (vectorised, chunked);
    4. all within a rounding margin of the best are rescored with :func:`l1_error`
       (the plain loop's arithmetic) and the lowest, first in index order, wins.
    """
    c_total = s.size
    n = p.size
    if c_total == 1:
        return 0, l1_error(float(s[0]), float(t[0]), p, y), 0
    p1 = float(np.abs(p).sum())
    y1 = float(np.abs(y).sum())
    # every computed bound / score below is within `margin` of the true value
    margin = tol.ALIGN_SCORE_REL_EPS * (np.abs(s) * p1 + np.abs(t) * n + y1)
    # 1. reference on a fixed random subsample
    sub_idx = np.random.default_rng(0).integers(0, n, size=min(n, screen_pixels))
    ps, ys = p[sub_idx], y[sub_idx]
    sub = np.empty(c_total)
    chunk = max(1, chunk_elems // max(ps.size, 1))
    for a in range(0, c_total, chunk):
        b = min(c_total, a + chunk)
        sub[a:b] = np.abs(s[a:b, None] * ps[None, :] + (t[a:b, None] - ys[None, :])).sum(axis=1)
    c0 = int(np.argmin(sub))
    s0, t0 = float(s[c0]), float(t[c0])
    e0 = s0 * p + t0 - y
    # 2. buckets: group by p, bin by e0
    g, nb = max(1, min(groups, n // 256)), bins
    pmin, pmax = float(p.min()), float(p.max())
    gscale = g / (pmax - pmin) if pmax > pmin else 0.0
    gid = np.minimum(((p - pmin) * gscale).astype(np.int64), g - 1)
    ae_sub = np.abs(e0[sub_idx])
    R = 8.0 * float(np.median(ae_sub)) if ae_sub.size else 1.0
    if not (R > 0 and math.isfinite(R)):
        R = max(float(np.abs(e0).max()), 1e-12)
    escale = nb / (2.0 * R)

    def ebin(v: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        # monotone in v (IEEE add / multiply by a positive constant, floor, clip)
        return np.clip(np.floor((v + R) * escale), 0, nb - 1).astype(np.int64)

    key = (gid * nb + ebin(e0)).astype(np.uint16 if g * nb <= 1 << 16 else np.int64)
    order = np.argsort(key, kind="stable")  # radix sort for uint16
    cell_start = np.zeros(g * nb + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=g * nb), out=cell_start[1:])
    del key, gid
    E = e0[order]
    P = p[order]
    del order, e0
    cE, cP, cA = _cum0(E), _cum0(P), _cum0(np.abs(E))
    gs = cell_start[0:g * nb:nb]  # (g,) group starts / ends
    ge = cell_start[nb:g * nb + 1:nb]
    nonempty = ge > gs
    pl = np.zeros(g)
    ph = np.zeros(g)
    for gi in np.flatnonzero(nonempty):
        seg = P[gs[gi]:ge[gi]]
        pl[gi], ph[gi] = seg.min(), seg.max()
    ds = (s - s0)[None, :]
    dt = (t - t0)[None, :]
    d1 = ds * pl[:, None] + dt
    d2 = ds * ph[:, None] + dt
    dlo, dhi = np.minimum(d1, d2), np.maximum(d1, d2)  # (g, C)
    base = (np.arange(g) * nb)[:, None]
    i1 = cell_start[base + ebin(-dhi)]  # first uncertain pixel per (group, candidate)
    i2 = cell_start[base + ebin(-dlo) + 1]  # one past the last
    st, en = gs[:, None], ge[:, None]
    neg = -((cE[i1] - cE[st]) + ds * (cP[i1] - cP[st]) + dt * (i1 - st))
    pos = (cE[en] - cE[i2]) + ds * (cP[en] - cP[i2]) + dt * (en - i2)
    known = (neg + pos).sum(axis=0)
    w_n = i2 - i1
    w_sum = (cE[i2] - cE[i1]) + ds * (cP[i2] - cP[i1]) + dt * w_n
    w_abs = cA[i2] - cA[i1]
    w_dmax = np.maximum(np.abs(dlo), np.abs(dhi))
    lb = known + np.abs(w_sum).sum(axis=0)
    ub = known + (w_abs + w_n * w_dmax).sum(axis=0)
    best_ub = float(np.min(ub + 2.0 * margin))
    alive = np.flatnonzero(lb - 2.0 * margin <= best_ub)
    # 3. explicit windows of the surviving candidates, chunked by window size
    exact = np.full(c_total, np.inf)
    w_tot = w_n[:, alive].sum(axis=0)
    a = 0
    while a < alive.size:
        b = a + 1
        tot = int(w_tot[a])
        while b < alive.size and tot + int(w_tot[b]) <= chunk_elems:
            tot += int(w_tot[b])
            b += 1
        cs = alive[a:b]
        lens = w_n[:, cs].T.ravel()  # candidate-major
        first = i1[:, cs].T.ravel()
        owner = np.repeat(np.repeat(np.arange(cs.size), g), lens)
        offs = np.arange(int(lens.sum())) - np.repeat(np.cumsum(lens) - lens, lens)
        idx = np.repeat(first, lens) + offs
        vals = np.abs(E[idx] + (s[cs] - s0)[owner] * P[idx] + (t[cs] - t0)[owner])
        exact[cs] = known[cs] + np.bincount(owner, weights=vals, minlength=cs.size)
        a = b
    # 4. confirm with the plain score
    best_i = int(np.argmin(exact))
    best = float(exact[best_i])
    finalists = np.flatnonzero(exact <= best + 2.0 * margin[best_i] + 2.0 * margin)
    win, win_score = -1, math.inf
    for cf in finalists:  # index order: strict < keeps the first on ties
        v = l1_error(float(s[cf]), float(t[cf]), p, y)
        if v < win_score:
            win, win_score = int(cf), v
    return win, win_score, int(alive.size)
