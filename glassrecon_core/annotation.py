"""Annotations: clicked pixels per glass instance, and their JSON form.

JSON (design layout, ``annotations/<stem>.json``)::

    {"instances": [{"mask_id": 1, "points": [[u, v], ...], "source": "suggested"}, ...]}

u = column, v = row, pixel centres at integers. ``source`` (optional) says where an
instance's points came from: ``suggested`` (a machine suggestion accepted unchanged, see
:mod:`glassrecon_core.suggest`), ``edited`` (a suggestion the annotator then changed) or
``manual`` (clicked by hand); absent means ``manual`` (files written before it existed),
and ``manual`` is not written back. Extra keys are kept in ``extra`` and written back, so a
file written by another tool survives a round trip.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import numpy.typing as npt

from . import tolerances as tol
from .errors import DatasetError

__all__ = [
    "Annotation",
    "InstanceAnnotation",
    "SOURCES",
    "Source",
    "annotation_from_json",
    "annotation_to_json",
    "load_annotation",
    "verified_source",
]

Source = Literal["suggested", "edited", "manual"]
#: Where an instance's points came from (see the module docstring).
SOURCES: tuple[Source, ...] = get_args(Source)


def verified_source(claim: Source, points: npt.NDArray[np.floating[Any]],
                    suggested: npt.NDArray[np.floating[Any]] | None) -> Source:
    """The source an instance may keep, given what was suggested for its pane.

    claim: what the client says; points: (N, 2) its pixels (u, v); suggested: (M, 2) the
    suggestion's pixels for the same mask id (None or M = 0: nothing was suggested).
    ``suggested`` only for the suggestion's own points (in order, to
    ``tolerances.SOURCE_SAME_POINTS_PX``); a claimed
    suggestion that differs is ``edited``; ``suggested`` or ``edited`` with nothing
    suggested is ``manual``; ``manual`` stays ``manual``.
    """
    if claim == "manual":
        return "manual"
    if suggested is None or len(suggested) == 0:
        return "manual"
    if claim == "suggested":
        p, q = np.asarray(points, dtype=np.float64), np.asarray(suggested, dtype=np.float64)
        same = p.shape == q.shape and bool(np.all(np.abs(p - q) <= tol.SOURCE_SAME_POINTS_PX))
        return "suggested" if same else "edited"
    return "edited"


@dataclass(frozen=True)
class InstanceAnnotation:
    """Clicked points of one glass instance.

    mask_id: instance id in the instance mask (1..K); 0 or None means "match by hull".
    points: (N, 2) float64 pixels, columns (u, v). source: ``suggested``, ``edited`` or
    ``manual`` (the default).
    """

    mask_id: int | None
    points: npt.NDArray[np.float64]
    extra: Mapping[str, Any] = field(default_factory=dict)
    source: Source = "manual"

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise DatasetError(
                f"instance {self.mask_id}: source must be one of {', '.join(SOURCES)}, "
                f"got {self.source!r}")
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.size == 0:
            pts = pts.reshape(0, 2)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise DatasetError(f"instance {self.mask_id}: points must be [[u, v], ...]")
        pts.setflags(write=False)
        object.__setattr__(self, "points", pts)


@dataclass(frozen=True)
class Annotation:
    """All instance annotations of one sample."""

    instances: tuple[InstanceAnnotation, ...]
    extra: Mapping[str, Any] = field(default_factory=dict)

    def for_mask(self, mask_id: int) -> InstanceAnnotation | None:
        """The annotation whose mask_id is ``mask_id``, or None."""
        for inst in self.instances:
            if inst.mask_id == mask_id:
                return inst
        return None


def _finite_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def annotation_from_json(data: Any, *, where: str = "annotation") -> Annotation:
    """Parse and validate the JSON object of an annotation. Errors name ``where``."""
    if not isinstance(data, Mapping):
        raise DatasetError(f"{where}: expected a JSON object with 'instances'")
    raw = data.get("instances")
    if not isinstance(raw, Sequence) or isinstance(raw, str):
        raise DatasetError(f"{where}: 'instances' must be a list")
    instances = []
    for i, item in enumerate(raw):
        loc = f"{where}: instances[{i}]"
        if not isinstance(item, Mapping):
            raise DatasetError(f"{loc} must be an object")
        mask_id = item.get("mask_id")
        if mask_id is not None and (
            isinstance(mask_id, bool) or not isinstance(mask_id, int) or mask_id < 0
        ):
            raise DatasetError(f"{loc}.mask_id must be a non-negative integer, got {mask_id!r}")
        pts = item.get("points")
        if not isinstance(pts, Sequence) or isinstance(pts, str):
            raise DatasetError(f"{loc}.points must be a list of [u, v]")
        for j, p in enumerate(pts):
            if (
                not isinstance(p, Sequence)
                or isinstance(p, str)
                or len(p) != 2
                or not all(_finite_number(c) for c in p)
            ):
                raise DatasetError(f"{loc}.points[{j}] must be [u, v] finite numbers, got {p!r}")
        source = item.get("source", "manual")
        if source not in SOURCES:
            raise DatasetError(
                f"{loc}.source must be one of {', '.join(SOURCES)}, got {source!r}")
        extra = {k: v for k, v in item.items() if k not in ("mask_id", "points", "source")}
        instances.append(
            InstanceAnnotation(
                mask_id=mask_id or None,
                points=np.asarray(pts, dtype=np.float64).reshape(-1, 2),
                extra=extra,
                source=source,
            )
        )
    extra = {k: v for k, v in data.items() if k != "instances"}
    return Annotation(instances=tuple(instances), extra=extra)


def annotation_to_json(annotation: Annotation) -> dict[str, Any]:
    """The JSON object of an annotation (design layout)."""
    out: dict[str, Any] = dict(annotation.extra)
    out["instances"] = [
        {
            **dict(inst.extra),
            "mask_id": inst.mask_id,
            "points": [[_plain(u), _plain(v)] for u, v in inst.points.tolist()],
            **({"source": inst.source} if inst.source != "manual" else {}),
        }
        for inst in annotation.instances
    ]
    return out


def _plain(x: float) -> float | int:
    return int(x) if float(x).is_integer() else float(x)


def load_annotation(path: str | Path) -> Annotation:
    """Read ``annotations/<stem>.json``; errors name the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(f"{p}: cannot read annotation ({exc.strerror})") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{p}: invalid JSON at line {exc.lineno}: {exc.msg}") from exc
    return annotation_from_json(data, where=str(p))
