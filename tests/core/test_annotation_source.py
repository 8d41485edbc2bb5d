"""The optional ``source`` of annotation instances: suggested / edited / manual."""

from __future__ import annotations

import numpy as np
import pytest

from glassrecon_core.annotation import (
    SOURCES,
    Annotation,
    InstanceAnnotation,
    annotation_from_json,
    annotation_to_json,
)
from glassrecon_core.errors import DatasetError


def test_source_round_trip_and_default() -> None:
    data = {"instances": [{"mask_id": 1, "points": [[1, 2]], "source": "suggested"},
                          {"mask_id": 2, "points": [[3, 4]], "source": "edited"},
                          {"mask_id": 3, "points": [[5, 6]]}]}
    a = annotation_from_json(data)
    assert [i.source for i in a.instances] == ["suggested", "edited", "manual"]
    assert all("source" not in i.extra for i in a.instances)
    assert annotation_to_json(a) == data  # manual (the default) is not written
    assert SOURCES == ("suggested", "edited", "manual")


def test_bad_source() -> None:
    with pytest.raises(DatasetError, match=r"instances\[0\]\.source must be one of"):
        annotation_from_json({"instances": [{"mask_id": 1, "points": [], "source": "robot"}]})
    with pytest.raises(DatasetError, match="source must be one of"):
        InstanceAnnotation(1, np.zeros((0, 2)), source="robot")  # type: ignore[arg-type]
    explicit = Annotation((InstanceAnnotation(1, np.zeros((0, 2)), source="manual"),))
    assert annotation_to_json(explicit) == {"instances": [{"mask_id": 1, "points": []}]}


def test_verified_source_rules() -> None:
    from glassrecon_core.annotation import verified_source

    pts = np.array([[1.0, 2.0], [5.0, 6.0], [9.0, 1.0]])
    assert verified_source("suggested", pts, pts.copy()) == "suggested"
    assert verified_source("suggested", pts + 1e-9, pts) == "suggested"
    assert verified_source("suggested", pts + [0.5, 0.0], pts) == "edited"
    assert verified_source("suggested", pts[::-1], pts) == "edited"  # order matters
    assert verified_source("suggested", pts[:2], pts) == "edited"
    assert verified_source("edited", pts, pts) == "edited"
    for claim in ("suggested", "edited"):
        assert verified_source(claim, pts, None) == "manual"
        assert verified_source(claim, pts, np.zeros((0, 2))) == "manual"
    assert verified_source("manual", pts, pts) == "manual"
