"""The paper's Tables I and II: the per-sample results of an evaluation
(:class:`SampleResult`, one :class:`MethodResult` per method) and their aggregation.

Aggregation (:func:`summarize`): per-image metrics averaged over images, for All / Easy /
Hard (the sample is *easy* or *hard* by the sensor's own AbsRel, <= 0.03 easy,
:func:`~glassrecon_core.evaluation.metrics.split_of`) and Glass. :func:`report_json`,
:func:`format_table` and :func:`csv_rows` render it; :func:`parse_methods` reads a method
list. Everything here is pure (dataclasses in and out). The align-and-score entry that
makes the results, and the one pipeline the CLI's ``eval`` and the server's benchmark jobs
run, are :mod:`glassrecon_core.evaluation.pipeline`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from glassrecon_core.alignment import AlignDiagnostics, Method
from glassrecon_core.alignment.common import MASK_NOTE, METHODS, method_label, uses_glass_mask
from glassrecon_core.alignment.registry import get_method
from glassrecon_core.alignment.request import AlignRequest
from glassrecon_core.conventions import finite_or_none
from glassrecon_core.errors import GlassReconError

from .metrics import DepthMetrics, Split, mean_metrics
from .provenance import AGREEMENT_MARK, AGREEMENT_NOTE

__all__ = [
    "GROUPS",
    "EvalSummary",
    "MethodResult",
    "SampleResult",
    "SkippedSample",
    "csv_rows",
    "format_table",
    "parse_methods",
    "report_json",
    "split_note",
    "summarize",
]

Group = Literal["all", "easy", "hard", "glass"]
GROUPS: tuple[Group, ...] = ("all", "easy", "hard", "glass")
CSV_FIELDS = ("stem", "split", "sensor_absrel", "method", "absrel", "delta1", "glass_absrel",
              "glass_delta1", "scale", "shift", "seconds", "inlier_fraction", "fallback",
              "use_mask", "mask_used", "gt_source", "independent", "sensor_pixels",
              "sensor_coverage", "sensor_glass_coverage")


@dataclass(frozen=True)
class MethodResult:
    """One method on one sample. all_m / glass: metrics over the image / over glass pixels
    (n = 0 when the sample has no glass with GT). scale, shift: the alignment; seconds:
    its wall time. request: what ran (its space resolved); whether the glass mask was
    actually used is ``diagnostics.mask_used``."""

    method: Method
    scale: float
    shift: float
    seconds: float
    all_m: DepthMetrics
    glass: DepthMetrics
    diagnostics: AlignDiagnostics
    request: AlignRequest | None = None
    #: False when the method's glass depth and the GT are planes fitted to the same sensor
    #: depth (``planes`` against clicked GT; :mod:`.provenance`): its score is agreement.
    independent: bool = True


@dataclass(frozen=True)
class SampleResult:
    """Every method on one sample. split by the sensor's AbsRel (``sensor_absrel``), decided
    on ``sensor_pixels`` pixels (valid in both sensor and GT). sensor_coverage /
    sensor_glass_coverage: share of the valid GT pixels of the image / of the glass where the
    sensor has a reading (NaN: no such GT pixel). gt_source: :func:`~.provenance.gt_source`."""

    stem: str
    split: Split
    sensor_absrel: float
    methods: Mapping[str, MethodResult] = field(default_factory=dict)
    sensor_pixels: int = 0
    sensor_coverage: float = float("nan")
    sensor_glass_coverage: float = float("nan")
    gt_source: str = "unknown"


@dataclass(frozen=True)
class SkippedSample:
    """A sample that could not be evaluated, and why (one line)."""

    stem: str
    reason: str


@dataclass(frozen=True)
class EvalSummary:
    """methods[METHOD][GROUP] = metrics averaged over the images of GROUP (all, easy,
    hard; glass: over images with glass GT); n = number of images averaged."""

    methods: Mapping[str, Mapping[str, DepthMetrics]]
    n_samples: int
    n_easy: int
    n_hard: int
    #: methods scored on at least one sample against GT from the same sensor planes
    #: (marked, kept out of the best values)
    agreement: frozenset[str] = frozenset()
    #: pixels the easy / hard split was decided on (valid in sensor and GT): min and median
    split_pixels_min: int = 0
    split_pixels_median: int = 0
    #: the sensor's mean coverage of the glass (share of glass GT pixels with a reading)
    sensor_glass_coverage: float = float("nan")


# ----------------------------------------------------------------------------- inputs


def parse_methods(text: str | Sequence[str], *, metric: bool = False) -> tuple[Method, ...]:
    """Methods from ``"global,local,robust"`` (or a sequence), validated, duplicates removed.
    ``none`` (evaluate the prior as metric depth) only when ``metric``."""
    items = [m.strip() for m in (text.split(",") if isinstance(text, str) else text)]
    out: list[Method] = []
    for m in items:
        if not m:
            continue
        if m not in METHODS:
            raise GlassReconError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
        if get_method(m).metric_only and not metric:
            raise GlassReconError(
                f"method '{m}' evaluates the prior as metric depth: the prior must be marked "
                '"metric": true in its prior.json'
            )
        if m not in out:
            out.append(m)  # type: ignore[arg-type]
    if not out:
        raise GlassReconError("no method given")
    return tuple(out)


# ----------------------------------------------------------------------------- aggregate


def summarize(results: Iterable[SampleResult], methods: Sequence[str]) -> EvalSummary:
    """Average per-image metrics over images: All, Easy, Hard (by the sensor split) and
    Glass (images with glass GT), per method."""
    res = list(results)
    table: dict[str, dict[str, DepthMetrics]] = {}
    for m in methods:
        rows = [r for r in res if m in r.methods]
        table[m] = {
            "all": mean_metrics(r.methods[m].all_m for r in rows),
            "easy": mean_metrics(r.methods[m].all_m for r in rows if r.split == "easy"),
            "hard": mean_metrics(r.methods[m].all_m for r in rows if r.split == "hard"),
            "glass": mean_metrics(r.methods[m].glass for r in rows),
        }
    px = sorted(r.sensor_pixels for r in res)
    cov = [r.sensor_glass_coverage for r in res if math.isfinite(r.sensor_glass_coverage)]
    return EvalSummary(methods=table, n_samples=len(res),
                       n_easy=sum(r.split == "easy" for r in res),
                       n_hard=sum(r.split == "hard" for r in res),
                       agreement=frozenset(m for m in methods for r in res
                                           if m in r.methods and not r.methods[m].independent),
                       split_pixels_min=px[0] if px else 0,
                       split_pixels_median=int(np.median(px)) if px else 0,
                       sensor_glass_coverage=float(np.mean(cov)) if cov else float("nan"))


def report_json(summary: EvalSummary, results: Iterable[SampleResult],
                skipped: Iterable[SkippedSample], *,
                requests: Sequence[AlignRequest] | None = None) -> dict[str, Any]:
    """``{"methods": {M: {"all"|"easy"|"hard"|"glass": {"absrel", "delta1", "n"}}},
    "samples": [{"stem", "split", M: {"absrel", "delta1", "scale", "shift", "seconds",
    "mask_used"}}], "skipped": [{"stem", "reason"}]}``, plus ``"requests": {M: request}``
    (:meth:`~glassrecon_core.alignment.request.AlignRequest.to_dict`) when given; NaN is null."""
    samples = []
    for r in results:
        row: dict[str, Any] = {"stem": r.stem, "split": r.split, "gt_source": r.gt_source,
                               "sensor_absrel": finite_or_none(r.sensor_absrel),
                               "sensor_pixels": r.sensor_pixels,
                               "sensor_coverage": finite_or_none(r.sensor_coverage),
                               "sensor_glass_coverage": finite_or_none(r.sensor_glass_coverage)}
        for m, mr in r.methods.items():
            row[m] = {"absrel": finite_or_none(mr.all_m.absrel), "delta1": finite_or_none(mr.all_m.delta1),
                      "scale": finite_or_none(mr.scale), "shift": finite_or_none(mr.shift),
                      "seconds": finite_or_none(mr.seconds), "mask_used": mr.diagnostics.mask_used,
                      "independent": mr.independent}
        samples.append(row)
    out: dict[str, Any] = {
        "methods": {m: {g: groups[g].to_json() for g in GROUPS}
                    for m, groups in summary.methods.items()},
        "samples": samples,
        "skipped": [{"stem": s.stem, "reason": s.reason} for s in skipped],
        "agreement": sorted(summary.agreement),
        "agreement_note": AGREEMENT_NOTE if summary.agreement else None,
        "split_pixels": {"min": summary.split_pixels_min, "median": summary.split_pixels_median},
        "sensor_glass_coverage": finite_or_none(summary.sensor_glass_coverage),
    }
    if requests is not None:
        out["requests"] = {r.method: r.to_dict() for r in requests}
    return out


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3f}"


def format_table(summary: EvalSummary, *, title: str = "") -> str:
    """Markdown table like the paper's Table I: All / Easy / Hard x AbsRel / delta1 per
    method (image counts in the header), plus glass-only metrics. The best value of each
    column (as printed, 3 decimals) is in bold when there are several methods. Methods
    that use the glass mask (``planes``) are marked, with a note under the table; a method
    scored against GT from its own sensor planes (``summary.agreement``) is marked ‡ and
    never bold. A last line says on how many pixels the easy / hard split was decided."""
    cols = [("all", summary.n_samples), ("easy", summary.n_easy), ("hard", summary.n_hard)]
    n_glass = max((g["glass"].n for g in summary.methods.values()), default=0)
    cols.append(("glass", n_glass))
    head = ["Method"]
    for g, n in cols:
        name = {"all": "All", "easy": "Easy", "hard": "Hard", "glass": "Glass only"}[g]
        head += [f"{name} (n={n}) AbsRel", "δ1"]
    best: dict[tuple[str, str], float] = {}
    scored = [v for m, v in summary.methods.items() if m not in summary.agreement]
    for g, _ in cols:
        a = [round(v[g].absrel, 3) for v in scored if math.isfinite(v[g].absrel)]
        d = [round(v[g].delta1, 3) for v in scored if math.isfinite(v[g].delta1)]
        if a:
            best[(g, "absrel")] = min(a)
        if d:
            best[(g, "delta1")] = max(d)
    multi = len(summary.methods) > 1
    lines = []
    if title:
        lines += [title, ""]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" + "---:|" * (len(head) - 1))
    for m, groups in summary.methods.items():
        agrees = m in summary.agreement
        cells = [method_label(m) + (f" {AGREEMENT_MARK}" if agrees else "")]
        for g, _ in cols:
            for k in ("absrel", "delta1"):
                v = getattr(groups[g], k)
                s = _fmt(v)
                if multi and not agrees and math.isfinite(v) and best.get((g, k)) == round(v, 3):
                    s = f"**{s}**"
                cells.append(s)
        lines.append("| " + " | ".join(cells) + " |")
    notes = []
    if any(uses_glass_mask(m) for m in summary.methods):
        notes.append(MASK_NOTE)
    if summary.agreement:
        notes.append(AGREEMENT_NOTE)
    notes.append(split_note(summary))
    lines += ["", *notes]
    return "\n".join(lines)


def split_note(summary: EvalSummary) -> str:
    """The line that says what the easy / hard split rests on: "easy / hard: by the
    sensor's AbsRel over the pixels with both a reading and GT (median 51234 px per sample,
    min 1200); the sensor reads 12 % of the glass"."""
    cov = summary.sensor_glass_coverage
    glass = f"; the sensor reads {100 * cov:.0f} % of the glass" if math.isfinite(cov) else ""
    return (f"easy / hard: by the sensor's AbsRel over the pixels with both a reading and GT "
            f"(median {summary.split_pixels_median} px per sample, min {summary.split_pixels_min})"
            f"{glass}")


def csv_rows(results: Iterable[SampleResult]) -> list[dict[str, Any]]:
    """One row per sample and method, columns :data:`CSV_FIELDS`."""
    rows = []
    for r in results:
        for m, mr in r.methods.items():
            rows.append({
                "stem": r.stem, "split": r.split, "sensor_absrel": finite_or_none(r.sensor_absrel),
                "method": m, "absrel": finite_or_none(mr.all_m.absrel),
                "delta1": finite_or_none(mr.all_m.delta1),
                "glass_absrel": finite_or_none(mr.glass.absrel),
                "glass_delta1": finite_or_none(mr.glass.delta1),
                "scale": mr.scale, "shift": mr.shift, "seconds": mr.seconds,
                "inlier_fraction": finite_or_none(mr.diagnostics.inlier_fraction),
                "fallback": mr.diagnostics.fallback or "",
                "use_mask": mr.request.use_mask if mr.request is not None else "",
                "mask_used": mr.diagnostics.mask_used,
                "gt_source": r.gt_source, "independent": mr.independent,
                "sensor_pixels": r.sensor_pixels,
                "sensor_coverage": finite_or_none(r.sensor_coverage),
                "sensor_glass_coverage": finite_or_none(r.sensor_glass_coverage),
            })
    return rows
