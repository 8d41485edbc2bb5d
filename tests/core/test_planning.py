"""Planning: inflation, shortest paths (checked against networkx), drawing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from glassrecon_core.nav.mapping import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from glassrecon_core.nav.planning import PlanningError, compose_side_by_side, draw_plan, inflate, plan_path
from tests.optional import import_or_skip

import_or_skip("skimage")

RES = 0.1


def _grid(data: np.ndarray) -> OccupancyGrid:
    return OccupancyGrid(data=data.astype(np.int8), resolution_m=RES, origin=(0.0, 0.0, 0.0))


def _xy(g: OccupancyGrid, r: int, c: int) -> tuple[float, float]:
    x, y = g.center_of(r, c)
    return float(x), float(y)


def test_inflation_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    data = np.full((25, 30), FREE, dtype=np.int8)
    data[rng.random(data.shape) < 0.03] = OCCUPIED
    g = _grid(data)
    for radius in (0.0, 0.1, 0.25, 0.37):
        got = inflate(g, radius_m=radius)
        occ = np.argwhere(data == OCCUPIED)
        rr, cc = np.mgrid[0:25, 0:30]
        # distance from a cell centre to the nearest point of an obstacle square
        ddy = np.abs(rr[..., None] - occ[:, 0])
        ddx = np.abs(cc[..., None] - occ[:, 1])
        d = np.min(np.hypot(np.maximum(ddx - 0.5, 0), np.maximum(ddy - 0.5, 0)), axis=-1)
        want = (data == OCCUPIED) | (d * RES < radius - 1e-6)
        assert np.array_equal(got, want), radius


def test_a_diagonal_corner_blocks_the_robot() -> None:
    data = np.full((13, 13), FREE, dtype=np.int8)
    data[6, 6] = OCCUPIED
    g = _grid(data)
    blocked = inflate(g, radius_m=3.6 * RES)
    # cell (+3, +3): centre 4.24 cells from the obstacle's centre but only 3.54 from its corner
    assert blocked[9, 9] and blocked[3, 3]
    assert not blocked[10, 10]


def test_path_through_a_gap_and_unknown_policy() -> None:
    data = np.full((40, 40), FREE, dtype=np.int8)
    data[20, :] = OCCUPIED
    data[20, 30:36] = FREE  # a 0.6 m gap
    g = _grid(data)
    start, goal = _xy(g, 35, 5), _xy(g, 5, 5)
    p = plan_path(g, start, goal, radius_m=0.15)
    assert p.found and not p.blocked[p.cells[:, 0], p.cells[:, 1]].any()
    assert (p.cells[:, 0] == 20).any() and set(p.cells[p.cells[:, 0] == 20, 1]) <= set(range(30, 36))
    # the gap shrinks below the robot: no path
    q = plan_path(g, start, goal, radius_m=0.35)
    assert not q.found and q.length_m == 0.0 and q.cells.shape == (0, 2) and q.reason
    # unknown cells in the gap: blocked by default, passable when unknown is free
    data2 = data.copy()
    data2[20, 30:36] = UNKNOWN
    g2 = _grid(data2)
    assert not plan_path(g2, start, goal, radius_m=0.15).found
    assert plan_path(g2, start, goal, radius_m=0.15, unknown="free").found


def test_smoothed_path_on_open_grid_is_the_straight_line() -> None:
    g = _grid(np.full((30, 50), FREE, dtype=np.int8))
    a, b = _xy(g, 25, 3), _xy(g, 4, 44)
    p = plan_path(g, a, b, radius_m=0.0)
    assert p.waypoints_xy.shape[0] == 2
    assert math.isclose(p.length_m, math.dist(a, b), rel_tol=1e-9)
    raw = plan_path(g, a, b, radius_m=0.0, smooth=False)
    assert math.dist(a, b) <= raw.length_m <= math.dist(a, b) * 1.0824 + 1e-9


def test_grid_path_length_matches_networkx_dijkstra() -> None:
    nx = import_or_skip("networkx")
    rng = np.random.default_rng(3)
    for trial in range(6):
        data = np.where(rng.random((24, 28)) < 0.22, OCCUPIED, FREE).astype(np.int8)
        data[1, 1] = data[22, 26] = FREE
        g = _grid(data)
        blocked = inflate(g, radius_m=0.0)
        graph = nx.Graph()
        for r, c in np.argwhere(~blocked):
            for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
                r2, c2 = r + dr, c + dc
                if 0 <= r2 < 24 and 0 <= c2 < 28 and not blocked[r2, c2]:
                    graph.add_edge((r, c), (r2, c2), weight=math.hypot(dr, dc))
        try:
            want = nx.dijkstra_path_length(graph, (1, 1), (22, 26)) * RES
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            want = None
        p = plan_path(g, _xy(g, 1, 1), _xy(g, 22, 26), radius_m=0.0, smooth=False)
        if want is None:
            assert not p.found, trial
        else:
            assert p.found and math.isclose(p.length_m, want, rel_tol=1e-9), trial
            steps = np.abs(np.diff(p.cells, axis=0))
            assert steps.max() <= 1 and not blocked[p.cells[:, 0], p.cells[:, 1]].any()


def test_bad_start_goal_and_options() -> None:
    data = np.full((10, 10), FREE, dtype=np.int8)
    data[5, 5] = OCCUPIED
    g = _grid(data)
    with pytest.raises(PlanningError, match="start .* outside the map"):
        plan_path(g, (-1.0, 0.5), (0.5, 0.5))
    with pytest.raises(PlanningError, match="goal .* is in an obstacle"):
        plan_path(g, (0.15, 0.15), _xy(g, 5, 5), radius_m=0.0)
    with pytest.raises(PlanningError, match="is less than 0.2 m from an obstacle"):
        plan_path(g, (0.15, 0.15), _xy(g, 5, 6), radius_m=0.2)
    with pytest.raises(PlanningError, match="radius"):
        inflate(g, radius_m=-1)


def test_drawing() -> None:
    data = np.full((20, 30), FREE, dtype=np.int8)
    data[:, 15] = OCCUPIED
    data[8:12, 15] = FREE
    g = _grid(data)
    p = plan_path(g, _xy(g, 10, 2), _xy(g, 10, 27), radius_m=0.1)
    img = draw_plan(g, p, scale=4, title="test", overlays=[(np.array([[1.0, 0.5], [1.6, 0.5], [1.6, 1.5]]),
                                                                "glass")])
    assert img.dtype == np.uint8 and img.shape == (20 * 4 + 28, 30 * 4, 3)
    red = (img[..., 0] > 200) & (img[..., 1] < 60) & (img[..., 2] < 60)
    assert red.sum() > 50
    both = compose_side_by_side([img, img[:50]])
    assert both.shape == (img.shape[0], img.shape[1] * 2 + 12, 3)
