"""Affine alignment of a relative depth prior to metric sensor depth: the shared types and
inputs (:mod:`.common`), ``global`` least squares (:mod:`.global_fit`), the published
``local`` RANSAC (:mod:`.local`) with its exact L1 selection (:mod:`.l1bound`), ``robust``
(ours, :mod:`.robust`) with its range guard (:mod:`.range_guard`), the plain reference loop
(:mod:`.reference`), the entry point :func:`align` (:mod:`.dispatch`) and the one alignment
request every consumer makes (:mod:`.request`).
"""

from .common import (
    METHODS,
    SPACES,
    AlignDiagnostics,
    Alignment,
    LocalOptions,
    Method,
    RobustOptions,
    Space,
    apply_alignment,
    valid_pixels,
)
from .dispatch import align
from .global_fit import fit_global
from .local import LocalDraws, draw_local_samples, fit_draws, local_candidates
from .range_guard import range_ratio
from .reference import plain_local_loop
from .request import (
    MAX_SEED,
    OPTION_PREFIX,
    SPACE_CHOICES,
    AlignRequest,
    AlignRequestError,
    OptionValue,
    SpaceChoice,
    align_request,
    mask_statement,
    option_names,
    parse_option,
    requests_for,
)

__all__ = [
    "MAX_SEED",
    "METHODS",
    "OPTION_PREFIX",
    "SPACES",
    "SPACE_CHOICES",
    "AlignDiagnostics",
    "AlignRequest",
    "AlignRequestError",
    "Alignment",
    "LocalDraws",
    "LocalOptions",
    "Method",
    "OptionValue",
    "RobustOptions",
    "Space",
    "SpaceChoice",
    "align",
    "align_request",
    "apply_alignment",
    "draw_local_samples",
    "fit_draws",
    "fit_global",
    "local_candidates",
    "mask_statement",
    "option_names",
    "parse_option",
    "plain_local_loop",
    "range_ratio",
    "requests_for",
    "valid_pixels",
]
