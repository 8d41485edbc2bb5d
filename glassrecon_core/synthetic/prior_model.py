"""Synthetic relative priors built from the true depth the way real networks err: a
monotone bend with distance, blurred depth edges, low-frequency multiplicative distortion,
local bumps, small noise, (often) a pane partly seen through (the paper's failure case (a)),
then an unknown affine map (scale log-uniform in [0.05, 20]). In depth space (like DA3 /
MoGe) or in disparity space (like DAV2).
"""

from __future__ import annotations

import math
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from glassrecon_core.conventions import Space

from .world import smooth_field

__all__ = ["PRIOR_QUALITIES", "PriorQuality", "make_prior"]

#: How badly the synthetic priors err.
PriorQuality = Literal["good", "typical", "poor"]
PRIOR_QUALITIES: tuple[PriorQuality, ...] = ("good", "typical", "poor")
_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]


def _prior_params(quality: PriorQuality) -> dict[str, float]:
    """Distortion strengths per prior quality (calibrated so that a global least-squares fit
    of a "typical" depth prior to clean non-glass depth leaves AbsRel ~0.02-0.05)."""
    if quality == "good":
        return {"gamma": 0.1, "lowfreq": 0.025, "blur": 1.0, "noise": 0.003, "seethrough": 0.0,
                "bumps": 0.015}
    if quality == "typical":
        return {"gamma": 0.3, "lowfreq": 0.1, "blur": 2.0, "noise": 0.005, "seethrough": 0.15,
                "bumps": 0.03}
    return {"gamma": 0.45, "lowfreq": 0.16, "blur": 3.5, "noise": 0.01, "seethrough": 0.7,
            "bumps": 0.07}


def make_prior(true: _F64, behind: _F64, glass: npt.NDArray[np.int64], n_panes: int,
               quality: PriorQuality, space: Space,
               rng: np.random.Generator, see_through: bool = False,
               fail_glass: bool = False) -> tuple[_F32, float, float]:
    """A relative prior (H, W) float32 in ``space`` and the (scale, shift) of its final
    affine map. true, behind: (H, W) float64 z-depth of the first surface and of what lies
    behind the glass, meters; glass: (H, W) pane number 0..n_panes-1 on glass, -1 elsewhere.
    see_through: always see through one pane, strongly (SceneConfig.prior_see_through).
    fail_glass: the prior reads the surface *behind* every pane in view (``behind`` on all
    glass pixels), as a network that sees through the glass does now and then (synth-seq
    ``--prior-failures``); it draws nothing more from ``rng``, so the rest of the prior's
    distortion is the one the same frame gets without it."""
    prm = _prior_params(quality)
    h, w = true.shape
    z = np.minimum(true, 80.0).astype(np.float64)
    # the network partly sees through a pane (paper failure case (a)); the draw comes
    # first so that see_through=False consumes the generator exactly as before
    if n_panes and (rng.random() < prm["seethrough"] or see_through):
        k = int(rng.integers(n_panes))
        g = glass == k
        if g.any():
            strong = quality == "poor" or see_through
            strength = rng.uniform(0.5, 1.0) if strong else rng.uniform(0.1, 0.3)
            wmap = np.clip(0.5 + 0.8 * smooth_field(rng, (h, w), 3), 0, 1) * strength
            # blended in disparity: a far background pulls the depth less than linearly
            mix = 1.0 / ((1 - wmap) / np.maximum(z, 1e-3) + wmap / np.maximum(np.minimum(behind, 80.0), 1e-3))
            z = np.where(g, mix, z)
    if fail_glass:
        z = np.where(glass >= 0, np.minimum(behind, 80.0), z)
    x = z if space == "depth" else 1.0 / np.maximum(z, 1e-3)
    # edges: the prior blurs across depth discontinuities
    sigma = prm["blur"] * rng.uniform(0.6, 1.2) * w / 640.0
    x = cv2.GaussianBlur(x.astype(np.float32), (0, 0), sigmaX=max(sigma, 0.3)).astype(np.float64)
    # monotone bend: a power with exponent around 1, blended with a log
    gamma = 1.0 + rng.uniform(0.3, 1.0) * prm["gamma"] * (1 if rng.random() < 0.5 else -1)
    xm = float(np.median(x))
    xn = x / xm
    bent = xn**gamma
    beta = rng.uniform(0, 0.3) * prm["gamma"] / 0.3
    bent = (1 - min(beta, 0.6)) * bent + min(beta, 0.6) * np.log1p(xn) / math.log(2.0)
    # low-frequency multiplicative distortion and local bumps (textureless / thin parts)
    bent *= 1.0 + prm["lowfreq"] * smooth_field(rng, (h, w), 2)
    bent *= 1.0 + prm["bumps"] * smooth_field(rng, (h, w), 5)
    # pixel noise (slightly correlated)
    nz = np.asarray(cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0),
                                     sigmaX=0.7), dtype=np.float64)
    bent *= 1.0 + prm["noise"] * nz / max(float(nz.std()), 1e-6)
    bent = np.maximum(bent, 1e-4)
    scale = float(math.exp(rng.uniform(math.log(0.05), math.log(20.0))))
    lo = float(bent.min())
    med = float(np.median(bent))
    shift = float(scale * rng.uniform(-0.8 * lo, 0.5 * med))
    prior = scale * bent + shift
    return prior.astype(np.float32), scale, shift
