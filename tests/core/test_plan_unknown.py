"""Unknown cells (any, and the map's unknown-because-uncertain ones read back from its files)
are never planned through by default: ``unknown="blocked"`` goes around or finds no path,
``unknown="free"`` goes through."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.nav.mapping import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    OccupancyGrid,
    load_occupancy_map,
    write_occupancy_map,
)
from glassrecon_core.nav.planning import inflate, plan_path
from tests.optional import import_or_skip

import_or_skip("skimage")

RES = 0.1


def _corridor(detour: bool) -> tuple[OccupancyGrid, tuple[float, float], tuple[float, float], np.ndarray]:
    """A 1.0 m wide corridor along x; its middle (x 2.0..2.6 m) is unknown across its whole
    width. With ``detour`` a loop north of it (3 m longer) bypasses the unknown cells."""
    data = np.full((40, 50), OCCUPIED, dtype=np.int8)
    rows = slice(25, 35)  # the corridor: rows 25..34 (1.0 m), x 0.2..4.8 m
    data[rows, 2:48] = FREE
    if detour:
        data[5:15, 2:48] = FREE  # a parallel corridor to the north ...
        data[5:35, 2:12] = FREE  # ... joined to it at both ends
        data[5:35, 38:48] = FREE
    data[rows, 20:26] = UNKNOWN
    g = OccupancyGrid(data=data, resolution_m=RES, origin=(0.0, 0.0, 0.0))
    start = tuple(float(v) for v in g.center_of(30, 4))
    goal = tuple(float(v) for v in g.center_of(30, 45))
    unknown = data == UNKNOWN
    return g, start, goal, unknown  # type: ignore[return-value]


def _crosses(plan: object, cells: np.ndarray) -> bool:
    c = plan.cells  # type: ignore[attr-defined]
    return bool(cells[c[:, 0], c[:, 1]].any())


@pytest.mark.parametrize("via_files", [False, True])
def test_unknown_cells_are_never_planned_through_by_default(tmp_path: Path, via_files: bool) -> None:
    for detour in (False, True):
        g, start, goal, unknown = _corridor(detour)
        if via_files:  # as map writes it and plan reads it: the cells are -1 in map_server terms
            _, yml = write_occupancy_map(OccupancyGrid(data=g.data, resolution_m=RES, uncertain=unknown),
                                         tmp_path / f"d{int(detour)}" / "map.yaml")
            g = load_occupancy_map(yml)
            assert (g.data[unknown] == UNKNOWN).all()
        default = plan_path(g, start, goal, radius_m=0.2)
        assert default.unknown == "blocked"
        optimistic = plan_path(g, start, goal, radius_m=0.2, unknown="free")
        assert optimistic.found and _crosses(optimistic, unknown)
        if detour:  # goes around, the long way
            assert default.found and not _crosses(default, unknown)
            assert default.length_m > optimistic.length_m + 2.0
            assert not default.blocked[default.cells[:, 0], default.cells[:, 1]].any()
        else:  # the only way is through them: no path
            assert not default.found and default.reason


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.3))
def test_no_default_path_touches_an_unknown_cell(seed: int, radius: float) -> None:
    rng = np.random.default_rng(seed)
    data = np.full((24, 24), FREE, dtype=np.int8)
    data[rng.random(data.shape) < 0.15] = UNKNOWN
    data[rng.random(data.shape) < 0.05] = OCCUPIED
    data[1, 1] = data[22, 22] = FREE
    g = OccupancyGrid(data=data, resolution_m=RES)
    blocked = inflate(g, radius_m=radius)
    if blocked[1, 1] or blocked[22, 22]:
        return
    p = plan_path(g, g.center_of(1, 1), g.center_of(22, 22), radius_m=radius)  # type: ignore[arg-type]
    if p.found:
        assert not (data[p.cells[:, 0], p.cells[:, 1]] == UNKNOWN).any()
        assert not blocked[p.cells[:, 0], p.cells[:, 1]].any()
