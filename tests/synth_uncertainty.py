"""Test helper: a corrected synth-seq walk whose glass is see-through in some frames, with the
per-pixel uncertainty that says so, written as ``correct --temporal`` writes it (issue 24's
file contract): ``SEQUENCE/uncertainty/<stem>.npy`` (float32 meters, one sigma, image size,
finite, 0 exactly where the corrected depth is 0) and ``SEQUENCE/temporal_report.json``.

The map and plan tests consume these files without waiting for the temporal correction: the
corrected depth of the chosen frames is replaced on their glass pixels by the sensor's
see-through reading (what a prior that sees through the glass gives), and those pixels get
``glass_sigma_m``; every other pixel gets ``clean_sigma_rel`` of its depth.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from glassrecon_core.io.dataset import load_sample, read_depth_png, write_depth_png, write_json, write_npy
from glassrecon_core.nav.sequence import corrected_depth_path, load_sequence

__all__ = ["UNCERTAINTY_DIR", "write_see_through_uncertainty"]

UNCERTAINTY_DIR = "uncertainty"


def write_see_through_uncertainty(root: Path, *, frames: Iterable[str] | None = None,
                                  glass_sigma_m: float = 0.5, clean_sigma_rel: float = 0.01,
                                  out_dir: Path | None = None) -> list[str]:
    """Make ``frames`` (default: all) of the corrected sequence ``root`` see through their
    glass, and write every frame's uncertainty and a temporal report. Returns the frames
    made see-through (those with glass pixels)."""
    seq = load_sequence(root)
    chosen = set(seq.stems if frames is None else frames)
    unc = out_dir if out_dir is not None else root / UNCERTAINTY_DIR
    failed = []
    report = []
    for k, stem in enumerate(seq.stems):
        s = load_sample(root, stem, require_mask=False)
        p = corrected_depth_path(root, stem)
        d = read_depth_png(p, s.depth_scale)
        glass = s.mask > 0
        see = stem in chosen and bool(glass.any())
        if see:
            d = np.where(glass, s.depth_m, d).astype(np.float32)
            write_depth_png(p, d, s.depth_scale)
            d = read_depth_png(p, s.depth_scale)  # as the map reads it (uint16 rounding)
            failed.append(stem)
        sigma = (np.float32(clean_sigma_rel) * d).astype(np.float32)
        if see:
            sigma[glass] = np.float32(glass_sigma_m)
        sigma[d <= 0] = 0.0
        write_npy(unc / f"{stem}.npy", sigma.astype(np.float32))
        report.append({"stem": stem, "scale": 1.0 + 0.01 * (k % 5), "shift": 0.02 * (k % 3) - 0.02,
                       "consistency": 0.2 if see else 0.95, "refit": see,
                       "pixels_replaced": int(glass.sum()) if see else 0, "alone": k == 0,
                       "reason": "first frame" if k == 0 else None})
    write_json(root / "temporal_report.json", {
        "mode": "causal", "method": "robust", "frames": report,
        "summary": {"frames": len(report), "refit": len(failed)}})
    return failed
