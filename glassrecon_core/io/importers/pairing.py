"""Choosing frames of a recording: thinning a stream, pairing colour and depth by stamp.

Stamps are float64 seconds (any origin, the same for both streams). Pairing is TUM
``associate.py``'s: every candidate pair within ``max_dt_s`` is ranked by its time
difference and taken greedily, so each frame is used at most once and each pair is the
nearest still free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from glassrecon_core.errors import GlassReconError

__all__ = ["Pairing", "associate", "thin"]

_I64 = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Pairing:
    """first, second: (K,) int64 indices into the two stamp arrays, pairs in order of
    ``first``; dt_s: (K,) float64 seconds, second minus first."""

    first: _I64
    second: _I64
    dt_s: npt.NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.first.size)


def associate(a_s: npt.ArrayLike, b_s: npt.ArrayLike, *, max_dt_s: float) -> Pairing:
    """Pair stamps ``a_s`` (N,) with stamps ``b_s`` (M,), seconds, one to one: candidates with
    ``|b - a| <= max_dt_s``, taken greedily by increasing ``|b - a|`` (ties: lower indices
    first). Unordered input is fine."""
    a = np.asarray(a_s, dtype=np.float64).reshape(-1)
    b = np.asarray(b_s, dtype=np.float64).reshape(-1)
    if not (np.isfinite(max_dt_s) and max_dt_s >= 0):
        raise GlassReconError(f"max_dt must be a non-negative number of seconds, got {max_dt_s}")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise GlassReconError("associate: stamps must be finite")
    empty = np.zeros(0, dtype=np.int64)
    if a.size == 0 or b.size == 0:
        return Pairing(empty, empty.copy(), np.zeros(0))
    order = np.argsort(b, kind="stable")
    bs = b[order]
    lo = np.searchsorted(bs, a - max_dt_s, side="left")
    hi = np.searchsorted(bs, a + max_dt_s, side="right")
    counts = hi - lo
    if int(counts.sum()) == 0:
        return Pairing(empty, empty.copy(), np.zeros(0))
    ii = np.repeat(np.arange(a.size, dtype=np.int64), counts)
    starts = np.repeat(lo - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    jj_sorted = np.arange(ii.size, dtype=np.int64) + starts
    jj = order[jj_sorted].astype(np.int64)
    diff = np.abs(b[jj] - a[ii])
    rank = np.lexsort((jj, ii, diff))
    used_a = np.zeros(a.size, dtype=bool)
    used_b = np.zeros(b.size, dtype=bool)
    fa: list[int] = []
    fb: list[int] = []
    for k in rank:
        i, j = int(ii[k]), int(jj[k])
        if used_a[i] or used_b[j]:
            continue
        used_a[i] = used_b[j] = True
        fa.append(i)
        fb.append(j)
    first = np.asarray(fa, dtype=np.int64)
    second = np.asarray(fb, dtype=np.int64)
    o = np.argsort(first, kind="stable")
    first, second = first[o], second[o]
    return Pairing(first, second, b[second] - a[first])


def thin(stamps_s: npt.ArrayLike, *, every: int = 1, hz: float | None = None) -> _I64:
    """Indices (sorted by stamp) of the frames kept from stamps (N,) seconds.

    every: keep every N-th frame in time order (1: all). hz: keep at most one frame per slot
    of ``1 / hz`` seconds on a grid from the first stamp, the one nearest the slot's time
    (a steady rate even when the stream jitters). Both may be given (``every`` first)."""
    t = np.asarray(stamps_s, dtype=np.float64).reshape(-1)
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise GlassReconError(f"every must be a whole number >= 1, got {every!r}")
    order = np.argsort(t, kind="stable").astype(np.int64)
    kept = order[:: int(every)]
    if hz is None or kept.size == 0:
        return kept
    if not (np.isfinite(hz) and hz > 0):
        raise GlassReconError(f"hz must be a positive number, got {hz!r}")
    tk = t[kept]
    slot = np.round((tk - tk[0]) * hz).astype(np.int64)
    off = np.abs(tk - (tk[0] + slot / hz))
    best: dict[int, int] = {}
    for k in range(kept.size):
        s = int(slot[k])
        if s not in best or off[k] < off[best[s]]:
            best[s] = k
    return kept[np.sort(np.fromiter(best.values(), dtype=np.int64, count=len(best)))]
