"""Vectorised ray casting through a :class:`~.world.Scene`: first hits of rays (distance
and object), the rendering of a camera's geometry (first surface, what lies behind the
glass, which pane and which side of its frame each pixel sees) and the visible glass
coverage of a scene.

Rays are processed in blocks of :data:`BLOCK` so the working set stays in cache. With
directions of camera z = 1 the hit distance is the camera z-depth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import Intrinsics, pixel_rays

from .world import Box, PaneGeom, Scene, Sphere

__all__ = ["BLOCK", "Render", "box_face", "cast_rays", "glass_coverage", "render_geometry"]

#: Hits closer than this along a ray (meters) are ignored (self-intersection).
_T_EPS = 1e-7
_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]


def _slabs(o: _F64, d: _F64, half: _F64) -> tuple[_F64, _F64]:
    dd = np.where(np.abs(d) < 1e-12, np.copysign(1e-12, d), d)
    inv = 1.0 / dd
    t1 = (-half - o) * inv
    t2 = (half - o) * inv
    return np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)


def _hit_box(box: Box, o: _F64, d: _F64) -> _F64:
    rot = box.rot
    ol = (o - box.center) @ rot.T
    dl = d @ rot.T
    tn, tf = _slabs(np.broadcast_to(ol, dl.shape), dl, box.half)
    if box.inside:
        return np.where(tf > _T_EPS, tf, np.inf)
    return np.where((tn <= tf) & (tn > _T_EPS), tn, np.inf)


def box_face(box: Box, p: npt.NDArray[Any]) -> tuple[npt.NDArray[np.int64], npt.NDArray[Any],
                                                         npt.NDArray[Any]]:
    """Face index 0..5 (-x,+x,-y,+y,-z,+z), world normal (outward) and local point, in the
    dtype of p (N, 3)."""
    dt = p.dtype
    rot = box.rot.astype(dt)
    pl = p - box.center.astype(dt)
    if box.yaw != 0.0:
        pl = pl @ rot.T
    axis = np.argmax(np.abs(pl) / box.half.astype(dt), axis=1)
    comp = np.take_along_axis(pl, axis[:, None], axis=1)[:, 0]
    pos = comp > 0
    face = axis * 2 + pos
    nrm = rot[axis] * np.where(pos, 1.0, -1.0).astype(dt)[:, None]
    return face.astype(np.int64), nrm, pl


def _hit_sphere(s: Sphere, o: _F64, d: _F64) -> _F64:
    oc = np.broadcast_to(o - s.center, d.shape)
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", d, oc)
    c = np.einsum("ij,ij->i", oc, oc) - s.radius**2
    disc = b * b - a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0 = (-b - sq) / a
    t1 = (-b + sq) / a
    t = np.where(t0 > _T_EPS, t0, t1)
    return np.where((disc >= 0) & (t > _T_EPS), t, np.inf)


def _pane_local(p: PaneGeom, o: _F64, d: _F64) -> tuple[_F64, _F64, _F64]:
    """t to the pane's plane (inf if parallel/behind) and local (x, y) of the hit."""
    n = p.normal
    den = d @ n
    ok = np.abs(den) > 1e-12
    t = np.where(ok, ((p.center - o) @ n) / np.where(ok, den, 1.0), np.inf)
    t = np.where(t > _T_EPS, t, np.inf)
    hit = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d - p.center
    return t, hit @ p.ex, hit @ p.ey


def _hit_pane(p: PaneGeom, o: _F64, d: _F64) -> _F64:
    t, x, y = _pane_local(p, o, d)
    inside = (np.abs(x) <= p.a + p.fw) & (np.abs(y) <= p.b + p.fw)
    return np.where(inside, t, np.inf)


def _hit_room(scene: Scene, o: _F64, d: _F64) -> _F64:
    """Exit distance (N,) of rays from inside the (axis-aligned) room; inf through a window."""
    room = scene.room
    lo = room.center - room.half
    hi = room.center + room.half
    dd = np.where(np.abs(d) < 1e-12, 1e-12, d)
    bound = np.where(dd > 0, hi, lo)
    ta = (bound - o) / dd
    axis = np.argmin(ta, axis=1)
    t = np.take_along_axis(ta, axis[:, None], axis=1)[:, 0]
    t = np.where(t > _T_EPS, t, np.inf)
    windows = [p for p in scene.panes if p.wall_face >= 0]
    if windows:
        face = axis * 2 + (np.take_along_axis(dd, axis[:, None], axis=1)[:, 0] > 0)
        for w in windows:
            sel = np.flatnonzero((face == w.wall_face) & np.isfinite(t))
            if sel.size == 0:
                continue
            rel = (o[sel] if o.ndim == 2 else o) + t[sel, None] * d[sel] - w.center
            hole = (np.abs(rel @ w.ex) <= w.a + w.fw) & (np.abs(rel @ w.ey) <= w.b + w.fw)
            t[sel[hole]] = np.inf
    return t


def _bound(obj: Box | Sphere | PaneGeom) -> tuple[_F64, float]:
    """Bounding sphere (centre, radius) of an object."""
    if isinstance(obj, Sphere):
        return obj.center, obj.radius
    if isinstance(obj, PaneGeom):
        return obj.center, math.hypot(obj.a + obj.fw, obj.b + obj.fw) * 1.001
    return obj.center, float(np.linalg.norm(obj.half)) * 1.001


def _candidates(o: _F64, d: _F64, dd: _F64, obj: Box | Sphere | PaneGeom,
                ) -> npt.NDArray[np.intp]:
    """Indices of the rays that may hit ``obj`` (they meet its bounding sphere)."""
    c, r = _bound(obj)
    v = c - o
    if v.ndim == 1:
        dv = d @ v
        vv = float(v @ v)
        if vv <= r * r:
            return np.arange(d.shape[0])
        ok = (dv > 0) & (dv * dv >= dd * (vv - r * r))
    else:
        dv = np.einsum("ij,ij->i", d, v)
        vv2 = np.einsum("ij,ij->i", v, v)
        ok = (vv2 <= r * r) | ((dv > 0) & (dv * dv >= dd * (vv2 - r * r)))
    return np.flatnonzero(ok)


def _cast_block(
    scene: Scene, o: _F64, d: _F64, *, skip: Sequence[int] = ()
) -> tuple[_F64, npt.NDArray[np.int64]]:
    """First hit distance t (N,) (z-depth when d has camera z = 1) and object index (N,).

    o: (3,) or (N, 3) ray origins; d: (N, 3) directions. Outdoor objects are only tested
    on rays that leave the room (through a window hole, or that start outside)."""
    n = d.shape[0]
    best = np.full(n, np.inf)
    idx = np.full(n, -1, dtype=np.int64)
    dd = np.einsum("ij,ij->i", d, d)
    objects = scene.objects
    n_in = 1 + len(scene.furniture) + len(scene.supports)
    n_out = len(scene.outdoor)
    if 0 not in skip:
        best = _hit_room(scene, o, d)
        idx = np.where(np.isfinite(best), 0, -1).astype(np.int64)
    out_rays = np.flatnonzero(~np.isfinite(best))
    for i, obj in enumerate(objects):
        if i == 0 or i in skip:
            continue
        outdoor = n_in <= i < n_in + n_out
        if outdoor:
            if out_rays.size == 0:
                continue
            if i == n_in:  # the shell: no culling, every leaving ray hits it
                sel = out_rays
            else:
                oo = o[out_rays] if o.ndim == 2 else o
                sel = out_rays[_candidates(oo, d[out_rays], dd[out_rays], obj)]
        else:
            sel = _candidates(o, d, dd, obj)
        if sel.size == 0:
            continue
        os_ = o[sel] if o.ndim == 2 else o
        ds = d[sel]
        if isinstance(obj, PaneGeom):
            t = _hit_pane(obj, os_, ds) - 1e-9  # a pane wins a tie with what it is mounted on
        elif isinstance(obj, Sphere):
            t = _hit_sphere(obj, os_, ds)
        else:
            t = _hit_box(obj, os_, ds)
        better = t < best[sel]
        best[sel[better]] = t[better]
        idx[sel[better]] = i
    return best, idx


#: Rays are processed in blocks of this many, so the working set stays in cache.
BLOCK = 1 << 16


def cast_rays(
    scene: Scene, o: _F64, d: _F64, *, skip: Sequence[int] = ()
) -> tuple[_F64, npt.NDArray[np.int64]]:
    """:func:`_cast_block` over blocks of rays (same result, less memory traffic)."""
    n = d.shape[0]
    if n <= BLOCK:
        return _cast_block(scene, o, d, skip=skip)
    t = np.empty(n)
    idx = np.empty(n, dtype=np.int64)
    for a in range(0, n, BLOCK):
        b = min(n, a + BLOCK)
        t[a:b], idx[a:b] = _cast_block(scene, o[a:b] if o.ndim == 2 else o, d[a:b], skip=skip)
    return t, idx


@dataclass(frozen=True)
class Render:
    """What a camera sees, per pixel (all (H, W)): first-hit z-depth ``t`` (meters) and
    object index, pane number on glass / on its frame (-1 elsewhere), frame side, and the
    first hit behind the glass (``behind_t`` z-depth, == ``t`` off glass)."""

    t: _F64  # (H, W) first-hit z-depth
    idx: npt.NDArray[np.int64]  # (H, W) object index
    glass: npt.NDArray[np.int64]  # (H, W) pane number 0..K-1 on glass, -1 elsewhere
    frame: npt.NDArray[np.int64]  # (H, W) pane number on its frame, -1 elsewhere
    side: npt.NDArray[np.int64]  # (H, W) frame side 0..3 (left, right, bottom, top), -1 corner/none
    behind_t: _F64  # (H, W)
    behind_idx: npt.NDArray[np.int64]


def render_geometry(scene: Scene, intr: Intrinsics) -> Render:
    """Cast one ray per pixel of ``intr`` from the scene's camera (see :class:`Render`)."""
    rays_cam = pixel_rays(intr).reshape(-1, 3)
    d = rays_cam @ scene.r_wc.T
    o = scene.cam_pos
    t, idx = cast_rays(scene, o, d)
    n = d.shape[0]
    glass = np.full(n, -1, dtype=np.int64)
    frame = np.full(n, -1, dtype=np.int64)
    side = np.full(n, -1, dtype=np.int64)
    fp = scene.first_pane
    for k, p in enumerate(scene.panes):
        sel = np.flatnonzero(idx == fp + k)
        if sel.size == 0:
            continue
        rel = o + t[sel, None] * d[sel] - p.center
        x, y = rel @ p.ex, rel @ p.ey
        g = (np.abs(x) < p.a) & (np.abs(y) < p.b)
        glass[sel[g]] = k
        fr = sel[~g]
        frame[fr] = k
        xf, yf = x[~g], y[~g]
        s = np.full(fr.size, -1, dtype=np.int64)
        s[(xf <= -p.a) & (np.abs(yf) < p.b)] = 0
        s[(xf >= p.a) & (np.abs(yf) < p.b)] = 1
        s[(yf <= -p.b) & (np.abs(xf) < p.a)] = 2
        s[(yf >= p.b) & (np.abs(xf) < p.a)] = 3
        side[fr] = s
    behind_t = t.copy()
    behind_idx = idx.copy()
    for k in range(len(scene.panes)):
        sel = np.flatnonzero(glass == k)
        if sel.size:
            pts = o + t[sel, None] * d[sel]
            tb, ib = cast_rays(scene, pts, d[sel], skip=[fp + k])
            behind_t[sel] = t[sel] + tb
            behind_idx[sel] = ib
    # t along d is the camera z-depth because d has camera z = 1 (rotation keeps it)
    shape = intr.shape
    return Render(t.reshape(shape), idx.reshape(shape), glass.reshape(shape), frame.reshape(shape),
                   side.reshape(shape), behind_t.reshape(shape), behind_idx.reshape(shape))


def glass_coverage(scene: Scene, max_side: int = 96) -> tuple[float, list[int]]:
    """Visible glass fraction and per-pane glass pixel counts at low resolution."""
    intr = scene.intr
    s = min(1.0, max_side / max(intr.width, intr.height))
    w, h = max(8, int(round(intr.width * s))), max(8, int(round(intr.height * s)))
    small = intr.scaled(w, h)
    d = pixel_rays(small).reshape(-1, 3) @ scene.r_wc.T
    o = scene.cam_pos
    t, idx = cast_rays(scene, o, d)
    fp = scene.first_pane
    counts = []
    for k, p in enumerate(scene.panes):
        sel = np.flatnonzero(idx == fp + k)
        rel = o + t[sel, None] * d[sel] - p.center
        g = (np.abs(rel @ p.ex) < p.a) & (np.abs(rel @ p.ey) < p.b)
        counts.append(int(g.sum()))
    return sum(counts) / (w * h), counts
