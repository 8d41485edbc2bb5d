"""Affine alignment of a relative depth prior to metric sensor depth.

The methods are registered (:mod:`.registry`: one :class:`MethodSpec` each, from which the
method names, the CLI choices, the API schema, the dispatch and the request bounds are
derived): ``global`` least squares (:mod:`.global_fit`), the published ``local`` RANSAC
(:mod:`.local`) with its exact L1 selection (:mod:`.l1bound`), ``robust`` (ours,
:mod:`.robust`) with its range guard (:mod:`.range_guard`), ``none`` (a metric prior as is,
:mod:`.metric`) and ``planes`` (robust, then the suggested pane planes, :mod:`.planes`),
imported in that order. Shared: the types and inputs (:mod:`.common`), the steps of an
affine fit (:mod:`.fit`), the bounds and work models (:mod:`.cost`), the plain reference
loop (:mod:`.reference`), the entry point :func:`align` (:mod:`.dispatch`) and the one
alignment request every consumer makes (:mod:`.request`).
"""

# The built-in methods register themselves when imported, in this order (the registry's
# order: the CLI's choices, the pages' pickers, tables): global, local, robust, none, planes.
# isort: off
from . import global_fit, local, robust, metric, planes  # noqa: F401
# isort: on
from .common import (
    SPACES,
    AlignDiagnostics,
    Alignment,
    LocalOptions,
    RobustOptions,
    Space,
    apply_alignment,
    valid_pixels,
)
from .dispatch import align
from .fit import affine_fit
from .global_fit import fit_global
from .local import LocalDraws, draw_local_samples, fit_draws, local_candidates
from .metric import fit_none
from .planes import PlanesOptions, PlanesResult, align_planes, apply_planes
from .range_guard import range_ratio
from .reference import plain_local_loop
from .registry import (
    DEFAULT_METHOD,
    MASK_MARK,
    MASK_METHODS,
    MASK_NOTE,
    METHODS,
    FitCall,
    Method,
    MethodSpec,
    OptionValue,
    default_methods,
    get_method,
    load_entry_points,
    mask_methods,
    method_label,
    method_names,
    methods,
    option_field,
    register_method,
    unregister_method,
    uses_glass_mask,
)
from .request import (
    MAX_SEED,
    OPTION_PREFIX,
    SPACE_CHOICES,
    AlignRequest,
    AlignRequestError,
    SpaceChoice,
    align_request,
    mask_statement,
    option_names,
    option_schema,
    parse_option,
    requests_for,
)
from .robust import fit_robust

__all__ = [
    "MASK_MARK",
    "MASK_METHODS",
    "MASK_NOTE",
    "MAX_SEED",
    "DEFAULT_METHOD",
    "METHODS",
    "OPTION_PREFIX",
    "SPACES",
    "SPACE_CHOICES",
    "AlignDiagnostics",
    "AlignRequest",
    "AlignRequestError",
    "Alignment",
    "FitCall",
    "LocalDraws",
    "LocalOptions",
    "Method",
    "MethodSpec",
    "OptionValue",
    "PlanesOptions",
    "PlanesResult",
    "RobustOptions",
    "Space",
    "SpaceChoice",
    "affine_fit",
    "align",
    "align_planes",
    "align_request",
    "apply_alignment",
    "apply_planes",
    "default_methods",
    "draw_local_samples",
    "fit_draws",
    "fit_global",
    "fit_none",
    "fit_robust",
    "get_method",
    "load_entry_points",
    "local_candidates",
    "mask_methods",
    "mask_statement",
    "method_label",
    "method_names",
    "methods",
    "option_field",
    "option_names",
    "option_schema",
    "parse_option",
    "plain_local_loop",
    "range_ratio",
    "register_method",
    "requests_for",
    "unregister_method",
    "uses_glass_mask",
    "valid_pixels",
]
