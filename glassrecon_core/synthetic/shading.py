"""Shading of ray hits: Lambertian light (a ceiling light indoors, the sun outdoors),
per-surface colours with procedural texture (planks, tiles, facades, foliage), glass as a
tinted blend of what is behind plus a faint reflection, and the camera's RGB image
(vignetting, optical blur, image noise).
"""

from __future__ import annotations

from typing import Any, cast

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.camera import pixel_rays

from .raycast import BLOCK, Render, box_face, cast_rays
from .world import Material, PaneGeom, Scene, Sphere, hash01

__all__ = ["render_rgb", "shade"]
_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]


def shade(scene: Scene, o: _F64, d: _F64, t: _F64, idx: npt.NDArray[np.int64],
          depth: int = 0, behind_hits: tuple[_F64, npt.NDArray[np.int64]] | None = None,
          ) -> npt.NDArray[np.float32]:
    """Linear RGB (N, 3) float32 in [0, 1] of the hits (t (N,), idx (N,)) of rays o (3,)
    or (N, 3), d (N, 3) (:func:`~.raycast.cast_rays`), block by block; see
    :func:`_shade_block`."""
    n = d.shape[0]
    if n <= BLOCK:
        return _shade_block(scene, o, d, t, idx, depth, behind_hits)
    out = np.empty((n, 3), dtype=np.float32)
    for a in range(0, n, BLOCK):
        b = min(n, a + BLOCK)
        bh = None if behind_hits is None else (behind_hits[0][a:b], behind_hits[1][a:b])
        out[a:b] = _shade_block(scene, o[a:b] if o.ndim == 2 else o, d[a:b], t[a:b], idx[a:b],
                                depth, bh)
    return out


def _texture(mat: Material, p: npt.NDArray[Any], local: npt.NDArray[Any] | None,
             face_axis: npt.NDArray[np.int64] | None) -> npt.NDArray[Any]:
    """Albedo (N, 3) of material ``mat`` at world points p (N, 3) (float32 in, float32 out)."""
    base = mat.base[None, :].astype(p.dtype)
    nse = mat.noise(p)
    if mat.tex == "planks" or mat.tex == "wood":
        q = p if local is None else local
        along = q[:, 0] if mat.tex == "planks" else q[:, 1] + q[:, 0]
        idx = np.floor(along / mat.scale)
        frac = along / mat.scale - idx
        var = 0.85 + 0.3 * hash01(idx)
        grain = 1.0 + 0.05 * np.sin(q[:, 2] * 37.0 + idx * 3.1) + 0.04 * nse
        groove = np.where((frac < 0.04) | (frac > 0.96), 0.65, 1.0)
        return np.clip(base * (var * grain * groove)[:, None], 0, 1)
    if mat.tex == "tiles":
        q = p if local is None else local
        gx = q[:, 0] / mat.scale
        gz = q[:, 2] / mat.scale
        tile = hash01(np.floor(gx) * 7.0 + np.floor(gz) * 13.0)
        grout = ((gx - np.floor(gx)) < 0.05) | ((gz - np.floor(gz)) < 0.05)
        f = (0.92 + 0.12 * tile) * (1.0 + 0.03 * nse)
        return np.clip(base * np.where(grout, 0.7, f)[:, None], 0, 1)
    if mat.tex == "facade":
        q = p if local is None else local
        ax = np.zeros(len(p), dtype=np.int64) if face_axis is None else face_axis
        u = np.where(ax == 0, q[:, 2], q[:, 0])
        v = q[:, 1]
        cu = u / mat.scale - np.floor(u / mat.scale)
        cv_ = v / (mat.scale * 1.1) - np.floor(v / (mat.scale * 1.1))
        win = (cu > 0.22) & (cu < 0.78) & (cv_ > 0.25) & (cv_ < 0.8) & (ax != 1)
        col = base * (1.0 + 0.06 * nse)[:, None]
        glass = np.array([0.25, 0.32, 0.40], dtype=p.dtype)[None, :] * (1.0 + 0.2 * nse)[:, None]
        return np.clip(np.where(win[:, None], glass, col), 0, 1)
    if mat.tex == "foliage":
        hf = 0.5 + 0.5 * np.sin(p @ np.array([23.0, 31.0, 17.0], dtype=p.dtype)) * np.sin(
            p @ np.array([-19.0, 27.0, 29.0], dtype=p.dtype))
        return np.clip(base * (0.65 + 0.45 * hf + 0.15 * nse)[:, None], 0, 1)
    if mat.tex == "ground":
        return np.clip(base * (0.9 + 0.15 * nse)[:, None], 0, 1)
    return np.clip(base * (1.0 + 0.04 * nse)[:, None], 0, 1)


def _shade_block(scene: Scene, o: _F64, d: _F64, t: _F64, idx: npt.NDArray[np.int64],
                 depth: int = 0, behind_hits: tuple[_F64, npt.NDArray[np.int64]] | None = None,
                 ) -> npt.NDArray[np.float32]:
    """Linear RGB (N, 3) in [0, 1] of the hits (t, idx) of rays (o, d); glass recursively
    blends what lies behind it (up to two panes deep). behind_hits: the first hits (t from
    o, object index) behind the glass when already known (rays from one origin)."""
    n = d.shape[0]
    f32 = np.float32
    out = np.zeros((n, 3), dtype=f32)
    objects = scene.objects
    d32 = d.astype(f32)
    dn = d32 / np.linalg.norm(d32, axis=1, keepdims=True)
    counts = np.bincount(idx + 1, minlength=len(objects) + 1)
    for i in np.flatnonzero(counts) - 1:
        sel = np.flatnonzero(idx == i)
        if i < 0:
            out[sel] = 0.5
            continue
        obj = objects[int(i)]
        p64 = (o[sel] if o.ndim == 2 else o) + t[sel, None] * d[sel]
        p = p64.astype(f32)
        ds = dn[sel]
        if isinstance(obj, PaneGeom):
            rel = p64 - obj.center
            x, y = rel @ obj.ex, rel @ obj.ey
            glass = (np.abs(x) < obj.a) & (np.abs(y) < obj.b)
            col = np.empty((len(sel), 3), dtype=f32)
            fsel = ~glass
            if fsel.any():
                mat = scene.materials[obj.frame_mat]
                alb = _texture(mat, p[fsel], None, None)
                nrm = np.broadcast_to(obj.normal.astype(f32), (int(fsel.sum()), 3))
                col[fsel] = alb * _light(scene, p[fsel], nrm, ds[fsel], mat.outdoor)[:, None]
            if glass.any():
                gsel = sel[glass]
                if behind_hits is not None:
                    behind = shade(scene, o, d[gsel], behind_hits[0][gsel], behind_hits[1][gsel],
                                    depth + 1)
                elif depth < 2:
                    tb, ib = cast_rays(scene, p64[glass], d[gsel], skip=[int(i)])
                    behind = shade(scene, p64[glass], d[gsel], tb, ib, depth + 1)
                else:
                    behind = np.broadcast_to(np.array([0.5, 0.55, 0.6], dtype=f32), (len(gsel), 3))
                xs = (x[glass] / max(obj.a, 1e-6)).astype(f32)
                ys = (y[glass] / max(obj.b, 1e-6)).astype(f32)
                refl = 0.05 + 0.06 * (0.5 + 0.25 * (xs + ys))
                band = np.exp(-(((xs * 0.8 - ys * 0.6) - 0.35) / 0.12) ** 2) * 0.12
                a = obj.alpha
                col[glass] = (
                    (1 - a) * 0.9 * behind + a * obj.tint[None, :].astype(f32) + (refl + band)[:, None]
                )
            out[sel] = col
            continue
        if isinstance(obj, Sphere):
            nrm = (p - obj.center.astype(f32)) / f32(obj.radius)
            mat = scene.materials[obj.mat]
            alb = _texture(mat, p, None, None)
            out[sel] = alb * _light(scene, p, nrm, ds, mat.outdoor)[:, None]
            continue
        face, nrm, local = box_face(obj, p)
        for f in np.flatnonzero(np.bincount(face, minlength=6)):
            fs = face == f
            mat = scene.materials[obj.mats[int(f)]]
            if mat.tex == "sky":
                up = np.clip(ds[fs, 1], 0, 1)
                col = ((1 - up)[:, None] * np.array([0.85, 0.9, 0.95], dtype=f32)
                       + up[:, None] * mat.base.astype(f32))
                out[sel[fs]] = col
                continue
            alb = _texture(mat, p[fs], local[fs], face[fs] // 2)
            out[sel[fs]] = alb * _light(scene, p[fs], nrm[fs], ds[fs], mat.outdoor)[:, None]
    return np.clip(out, 0.0, 1.0)


def _light(scene: Scene, p: npt.NDArray[Any], nrm: npt.NDArray[Any], dn: npt.NDArray[Any],
           outdoor: bool) -> npt.NDArray[Any]:
    """Lambertian shading factor (N,) with the normal flipped to face the viewer."""
    dt = p.dtype
    nn = np.where((np.einsum("ij,ij->i", nrm, dn) > 0)[:, None], -nrm, nrm)
    if outdoor:
        lam = np.clip(nn @ scene.sun.astype(dt), 0, 1)
        return 0.55 + 0.55 * lam
    to_l = scene.light.astype(dt) - p
    dist = np.linalg.norm(to_l, axis=1)
    lam = np.clip(np.einsum("ij,ij->i", nn, to_l) / np.maximum(dist, 1e-6), 0, 1)
    return 0.38 + 0.85 * lam / (1.0 + (dist / 5.0) ** 2)


def render_rgb(scene: Scene, geo: Render, rng: np.random.Generator, noise: bool) -> npt.NDArray[np.uint8]:
    """The camera's image (H, W, 3) uint8 RGB of a rendered view ``geo``: shading,
    vignetting, a slight optical blur and (``noise``) image noise drawn from ``rng``."""
    intr = scene.intr
    d = pixel_rays(intr).reshape(-1, 3) @ scene.r_wc.T
    col = shade(scene, scene.cam_pos, d, geo.t.reshape(-1), geo.idx.reshape(-1),
                 behind_hits=(geo.behind_t.reshape(-1), geo.behind_idx.reshape(-1)))
    img = col.reshape(intr.height, intr.width, 3).astype(np.float32)
    # vignetting, slight blur (optics), sensor noise
    vv, uu = np.mgrid[0:intr.height, 0:intr.width].astype(np.float32)
    r2 = ((uu - intr.cx) / intr.width) ** 2 + ((vv - intr.cy) / intr.height) ** 2
    img *= (1.0 - 0.35 * r2)[..., None]
    sigma = 0.5 * intr.width / 640.0
    img = np.asarray(cv2.GaussianBlur(img, (0, 0), sigmaX=max(sigma, 0.3)), dtype=np.float32)
    if noise:
        img += np.float32(0.012) * rng.standard_normal(img.shape, dtype=np.float32)
    return cast(npt.NDArray[np.uint8], np.clip(np.round(img * 255.0), 0, 255).astype(np.uint8))
