"""The align-and-score entry of the evaluation, and the one evaluation pipeline the CLI's
``glassrecon eval`` and the server's benchmark jobs run.

Per sample (:func:`evaluate_arrays`, :func:`evaluate_sample`, :func:`evaluate_method`):
align the prior to the sensor depth with each method, then AbsRel / delta1 against the
ground truth over the whole image and over glass pixels (mask > 0). Each method runs as an
:class:`~glassrecon_core.alignment.request.AlignRequest` through
:func:`~glassrecon_core.alignment.request.align_request`, the call the compare page, the 3D
view and ``glassrecon correct`` make too; ``methods`` / ``seed`` / ``use_mask`` /
``options`` are a shorthand for one request per method
(:func:`~glassrecon_core.alignment.request.requests_for`).

A dataset (the pipeline): :func:`plan_eval` (the prior's space, the samples with GT and
the prior), :meth:`EvalPlan.task` (the per-sample work, picklable, for any executor:
in this process, worker processes, Dask), :meth:`EvalPlan.finish` (results in stem order,
the summary; :class:`EvalRun` renders the title, table, JSON report and CSV rows). The
callers only choose the samples and run the tasks. Paths in, dataclasses out.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from glassrecon_core.alignment import Alignment, Method, Space
from glassrecon_core.alignment.request import AlignRequest, align_request, requests_for
from glassrecon_core.camera import Intrinsics
from glassrecon_core.errors import AlignmentError, DatasetError, GlassReconError
from glassrecon_core.io.dataset import (
    DEFAULT_DEPTH_SCALE,
    list_stems,
    load_sample,
    prior_path,
    read_prior,
    read_prior_info,
    sample_paths,
)

from .metrics import DepthMetrics, depth_metrics, sensor_absrel, sensor_coverage, sensor_pixels, split_of
from .provenance import gt_source, shares_sensor_planes
from .table import (
    EvalSummary,
    MethodResult,
    SampleResult,
    SkippedSample,
    csv_rows,
    format_table,
    report_json,
    summarize,
)

__all__ = [
    "EvalPlan",
    "EvalRun",
    "eligible_stems",
    "evaluate_arrays",
    "evaluate_method",
    "evaluate_sample",
    "evaluate_sample_safe",
    "plan_eval",
    "request_list",
    "resolve_space",
    "sensor_facts",
]


# ----------------------------------------------------------------------------- inputs


def resolve_space(root: str | Path, prior_name: str, space: str = "auto") -> tuple[Space, bool]:
    """(space, metric) of prior ``prior_name``: ``auto`` reads ``priors/NAME/prior.json``;
    an explicit space wins, metric still comes from prior.json when it exists."""
    if space not in ("auto", "depth", "disparity"):
        raise GlassReconError(f"unknown space {space!r}; choose auto, depth or disparity")
    info_file = Path(root) / "priors" / prior_name / "prior.json"
    if space == "auto":
        info = read_prior_info(root, prior_name)
        return info.space, info.metric
    metric = read_prior_info(root, prior_name).metric if info_file.exists() else False
    return space, metric  # type: ignore[return-value]


def eligible_stems(root: str | Path, prior_name: str) -> tuple[list[str], list[str]]:
    """(stems with ground truth and prior ``prior_name``, stems lacking either), sorted."""
    ok: list[str] = []
    lacking: list[str] = []
    for stem in list_stems(root):
        has = sample_paths(root, stem).gt.exists() and prior_path(root, prior_name, stem).exists()
        (ok if has else lacking).append(stem)
    return ok, lacking


# ----------------------------------------------------------------------------- per sample


def request_list(
    requests: Sequence[AlignRequest] | None,
    methods: Sequence[Method] | None,
    *,
    seed: int = 0,
    use_mask: bool = False,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> tuple[AlignRequest, ...]:
    """The requests to evaluate: ``requests`` as given, or one per method of ``methods``
    (sharing seed, use_mask; ``options`` per method). Exactly one of the two; one
    request per method (results are keyed by method)."""
    if (requests is None) == (methods is None):
        raise GlassReconError("give either requests or methods")
    if requests is None:
        assert methods is not None
        reqs = requests_for(list(methods), seed=seed, use_mask=use_mask, options=options)
    else:
        reqs = tuple(requests)
        if not all(isinstance(r, AlignRequest) for r in reqs):
            raise GlassReconError("requests must be AlignRequest objects")
    names = [r.method for r in reqs]
    if not names:
        raise GlassReconError("no method given")
    dup = sorted({m for m in names if names.count(m) > 1})
    if dup:
        raise GlassReconError(f"method {dup[0]!r} is requested twice")
    return reqs


def evaluate_arrays(
    prior: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    gt_m: npt.NDArray[np.floating[Any]],
    glass_mask: npt.NDArray[Any] | None,
    *,
    methods: Sequence[Method] | None = None,
    space: Space,
    stem: str = "",
    seed: int = 0,
    use_mask: bool = False,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    requests: Sequence[AlignRequest] | None = None,
    intrinsics: Intrinsics | None = None,
    gt_source: str = "unknown",
) -> SampleResult:
    """Evaluate ``requests`` (or ``methods``, see :func:`request_list`) on one sample.

    prior: (H, W) float prior; raw_m: (H, W) float32 sensor depth, meters, 0 = none;
    gt_m: (H, W) float32 GT depth, meters, 0 = excluded; glass_mask: (H, W) ids, 0 = not
    glass (glass metrics; given to the aligners only when a request's ``use_mask``;
    ``planes`` always uses it, with ``intrinsics``, the sample's camera). space: the
    prior's space, for requests that say ``auto``. options: per-method options
    (:class:`~glassrecon_core.alignment.LocalOptions`, ``RobustOptions``,
    :class:`~glassrecon_core.alignment.PlanesOptions`). Raises AlignmentError (naming the
    method and stem) when a method cannot align. gt_source: where ``gt_m`` comes from
    (:mod:`.provenance`; ``clicks`` marks ``planes`` as not independent).
    """
    reqs = request_list(requests, methods, seed=seed, use_mask=use_mask, options=options)
    results: dict[str, MethodResult] = {
        r.method: evaluate_method(prior, raw_m, gt_m, glass_mask, r, space=space, stem=stem,
                                  intrinsics=intrinsics, gt_source=gt_source)[1]
        for r in reqs
    }
    return SampleResult(stem=stem, split=split_of(raw_m, gt_m),
                        sensor_absrel=sensor_absrel(raw_m, gt_m), methods=results,
                        **sensor_facts(raw_m, gt_m, glass_mask), gt_source=gt_source)


def sensor_facts(raw_m: npt.NDArray[np.floating[Any]], gt_m: npt.NDArray[np.floating[Any]],
                 glass_mask: npt.NDArray[Any] | None) -> dict[str, Any]:
    """``sensor_pixels``, ``sensor_coverage`` and ``sensor_glass_coverage`` of
    :class:`SampleResult` (arrays as in :func:`evaluate_arrays`)."""
    glass = None if glass_mask is None else np.asarray(glass_mask) > 0
    return {"sensor_pixels": sensor_pixels(raw_m, gt_m),
            "sensor_coverage": sensor_coverage(raw_m, gt_m),
            "sensor_glass_coverage": (float("nan") if glass is None
                                      else sensor_coverage(raw_m, gt_m, glass))}


def evaluate_method(
    prior: npt.NDArray[np.floating[Any]],
    raw_m: npt.NDArray[np.floating[Any]],
    gt_m: npt.NDArray[np.floating[Any]] | None,
    glass_mask: npt.NDArray[Any] | None,
    request: AlignRequest,
    *,
    space: Space,
    stem: str = "",
    intrinsics: Intrinsics | None = None,
    gt_source: str = "unknown",
) -> tuple[Alignment, MethodResult]:
    """Align as ``request`` says (:func:`~glassrecon_core.alignment.request.align_request`) and
    score it over the image and over glass.

    Arrays as in :func:`evaluate_arrays`; ``gt_m`` None gives NaN metrics (n = 0). space:
    the prior's space, used when the request says ``auto``. ``planes`` needs
    ``glass_mask`` and ``intrinsics``. Returns the alignment (its ``depth`` for pictures)
    and the scored :class:`MethodResult` (``independent`` False for ``planes`` against
    ``gt_source`` "clicks"). Raises AlignmentError naming the method and stem."""
    method = request.method
    try:
        a = align_request(prior, raw_m, request, glass_mask=glass_mask, prior_space=space,
                          intrinsics=intrinsics)
    except AlignmentError as exc:
        raise AlignmentError(f"{stem}: {method}: {exc}") from None
    none = DepthMetrics(float("nan"), float("nan"), 0)
    glass = None if glass_mask is None else np.asarray(glass_mask) > 0
    m_all = depth_metrics(a.depth, gt_m) if gt_m is not None else none
    m_glass = (depth_metrics(a.depth, gt_m, region=glass)
               if glass is not None and gt_m is not None else none)
    return a, MethodResult(method=method, scale=a.scale, shift=a.shift,
                           seconds=a.diagnostics.seconds, all_m=m_all, glass=m_glass,
                           diagnostics=a.diagnostics, request=request.with_space(space),
                           independent=not shares_sensor_planes(method, gt_source))


def evaluate_sample(
    root: str | Path,
    prior_name: str,
    stem: str,
    *,
    methods: Sequence[Method] | None = None,
    space: Space,
    seed: int = 0,
    depth_scale: float | None = None,
    default_depth_scale: float = DEFAULT_DEPTH_SCALE,
    use_mask: bool = False,
    options: Mapping[str, Mapping[str, Any]] | None = None,
    requests: Sequence[AlignRequest] | None = None,
) -> SampleResult:
    """Load sample ``stem`` of dataset ``root`` and its prior, then :func:`evaluate_arrays`
    (``requests``, or ``methods`` with seed / use_mask / options).
    depth_scale / default_depth_scale: as :func:`~glassrecon_core.io.dataset.load_sample`.
    Raises DatasetError when the sample has no GT or its files are unreadable."""
    sample = load_sample(root, stem, depth_scale=depth_scale,
                         default_depth_scale=default_depth_scale, require_mask=False)
    if sample.gt_depth_m is None:
        raise DatasetError(f"{sample_paths(root, stem).gt}: no ground truth for '{stem}'")
    prior = read_prior(root, prior_name, stem, shape=sample.shape)
    return evaluate_arrays(prior, sample.depth_m, sample.gt_depth_m, sample.mask,
                           methods=methods, space=space, stem=stem, seed=seed,
                           use_mask=use_mask, options=options, requests=requests,
                           intrinsics=sample.intrinsics, gt_source=gt_source(root, stem))


def evaluate_sample_safe(
    root: str | Path, prior_name: str, stem: str, **kwargs: Any
) -> SampleResult | SkippedSample:
    """:func:`evaluate_sample` that never raises on a bad sample: returns a
    :class:`SkippedSample` with a one-line reason instead (for worker processes)."""
    try:
        return evaluate_sample(root, prior_name, stem, **kwargs)
    except GlassReconError as exc:
        return SkippedSample(stem, str(exc))
    except Exception as exc:  # a corrupt file can fail anywhere; never kill the run
        return SkippedSample(stem, f"{type(exc).__name__}: {exc}".splitlines()[0])


# ----------------------------------------------------------------------------- a dataset


def _n(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


@dataclass(frozen=True)
class EvalRun:
    """A finished evaluation of prior ``prior`` (its ``space``, ``metric``): ``results``
    and ``skipped`` in stem order, their :class:`~.table.EvalSummary`, the ``requests``
    that ran, and how many samples lacked GT or the prior (``lacking``)."""

    prior: str
    space: Space
    metric: bool
    requests: tuple[AlignRequest, ...]
    results: tuple[SampleResult, ...]
    skipped: tuple[SkippedSample, ...]
    lacking: int
    summary: EvalSummary

    def title(self, *, which: str = "", suffix: str = "") -> str:
        """``prior P (space[, metric]): [which]N samples (easy E, hard H), S skipped[, L
        without GT or prior][suffix]``: the table's title."""
        s = self.summary
        return (f"prior {self.prior} ({self.space}{', metric' if self.metric else ''}): "
                f"{which}{_n(len(self.results), 'sample')} (easy {s.n_easy}, hard {s.n_hard}), "
                f"{len(self.skipped)} skipped"
                + (f", {self.lacking} without GT or prior" if self.lacking else "") + suffix)

    def table(self, title: str) -> str:
        """The markdown table (:func:`~.table.format_table`)."""
        return format_table(self.summary, title=title)

    def report(self) -> dict[str, Any]:
        """The JSON report (:func:`~.table.report_json`): methods, samples, skipped, requests."""
        return report_json(self.summary, self.results, self.skipped, requests=self.requests)

    def rows(self) -> list[dict[str, Any]]:
        """The per-sample CSV rows (:func:`~.table.csv_rows`, columns ``CSV_FIELDS``)."""
        return csv_rows(self.results)


@dataclass(frozen=True)
class EvalPlan:
    """What an evaluation of prior ``prior`` of dataset ``root`` runs over
    (:func:`plan_eval`): the prior's ``space`` and ``metric``, the ``stems`` with GT and
    the prior (sorted) and the ``lacking`` ones."""

    root: Path
    prior: str
    space: Space
    metric: bool
    stems: tuple[str, ...]
    lacking: tuple[str, ...]

    def task(self, requests: Sequence[AlignRequest], *, depth_scale: float | None = None,
             default_depth_scale: float = DEFAULT_DEPTH_SCALE
             ) -> Callable[[str], SampleResult | SkippedSample]:
        """The work of one sample, ``task(stem)``: :func:`evaluate_sample_safe` with
        ``requests`` (never raises on a bad sample; picklable, for worker processes).
        depth_scale / default_depth_scale: as :func:`~glassrecon_core.io.dataset.load_sample`."""
        request_list(requests, None)  # one request per method, checked before any work
        return functools.partial(evaluate_sample_safe, str(self.root), self.prior,
                                 requests=tuple(requests), space=self.space,
                                 depth_scale=depth_scale, default_depth_scale=default_depth_scale)

    def finish(self, requests: Sequence[AlignRequest],
               outcomes: Iterable[SampleResult | SkippedSample]) -> EvalRun:
        """The :class:`EvalRun` of the tasks' ``outcomes`` (any order) for ``requests``."""
        done = list(outcomes)
        results = sorted((o for o in done if isinstance(o, SampleResult)), key=lambda r: r.stem)
        skipped = sorted((o for o in done if isinstance(o, SkippedSample)), key=lambda s: s.stem)
        return EvalRun(self.prior, self.space, self.metric, tuple(requests), tuple(results),
                       tuple(skipped), len(self.lacking),
                       summarize(results, [r.method for r in requests]))


def plan_eval(root: str | Path, prior: str, *, space: str = "auto") -> EvalPlan:
    """The plan of an evaluation of prior ``prior`` of dataset ``root`` (absolute):
    its space (:func:`resolve_space`; ``space`` auto, depth or disparity) and the samples
    with ground truth and the prior (:func:`eligible_stems`). GlassReconError for an unknown
    space or a broken ``prior.json``."""
    where = Path(root).absolute()
    resolved, metric = resolve_space(where, prior, space)
    stems, lacking = eligible_stems(where, prior)
    return EvalPlan(where, prior, resolved, metric, tuple(stems), tuple(lacking))
