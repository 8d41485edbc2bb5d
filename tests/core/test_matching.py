from __future__ import annotations

import numpy as np
import pytest

from glassrecon_core.errors import MatchError
from glassrecon_core.matching import hull_mask, instance_ids, match_instance, ring_mask


def test_binary_mask_split_by_8_connectivity_in_raster_order() -> None:
    m = np.zeros((10, 12), dtype=np.uint8)
    m[6:9, 1:3] = 255  # first pixel at row 6
    m[1:3, 8:11] = 255  # first pixel at row 1 -> id 1
    m[3, 11] = 255  # touches the second blob diagonally -> same instance (8-connected)
    m[8, 9] = 255  # alone -> id 3
    ids = instance_ids(m)
    assert ids.dtype == np.int32
    assert ids[1, 8] == 1 and ids[3, 11] == 1
    assert ids[6, 1] == 2 and ids[8, 9] == 3
    assert set(np.unique(ids)) == {0, 1, 2, 3}


def test_instance_masks_are_kept() -> None:
    m = np.zeros((4, 4), dtype=np.uint8)
    m[0, 0] = 3
    m[3, 3] = 7
    ids = instance_ids(m)
    assert ids[0, 0] == 3 and ids[3, 3] == 7


def test_empty_mask() -> None:
    assert instance_ids(np.zeros((3, 3), np.uint8)).max() == 0


def test_hull_mask_fills_the_convex_hull() -> None:
    h = hull_mask([[1, 1], [8, 1], [8, 5], [1, 5]], (8, 10))
    assert h.sum() == 8 * 5
    assert h[3, 4] and not h[6, 4]


def test_hull_matching_picks_the_right_pane_of_two() -> None:
    ids = np.zeros((100, 200), np.int32)
    ids[20:80, 10:90] = 1
    ids[20:80, 110:190] = 2
    # frame clicks around pane 2 (just outside it) -> hull covers pane 2 mostly
    clicks = [[106, 16], [194, 16], [194, 84], [106, 84]]
    m = match_instance(clicks, ids)
    assert m.mask_id == 2
    assert m.ratio == pytest.approx((60 * 80) / (89 * 69))  # hull is 89x69 px, pane 80x60
    assert m.ratios[1] == 0.0


def test_no_match_below_threshold_says_why() -> None:
    ids = np.zeros((50, 50), np.int32)
    ids[0:5, 0:5] = 1
    with pytest.raises(MatchError, match="sample a: .*best: instance 1 with 0.000"):
        match_instance([[30, 30], [45, 30], [45, 45]], ids, where="sample a")
    with pytest.raises(MatchError, match="no points"):
        match_instance(np.zeros((0, 2)), ids)
    with pytest.raises(MatchError, match="no glass instance"):
        match_instance([[1, 1], [3, 1], [3, 3]], np.zeros((10, 10), np.int32))


def test_ring_is_outside_and_thin() -> None:
    m = np.zeros((20, 20), bool)
    m[5:15, 5:15] = True
    r = ring_mask(m, width_px=2)
    assert not (r & m).any()
    assert r[3, 3] and r[16, 16] and not r[2, 10]


def test_instance_stats_counts_and_boxes() -> None:
    from glassrecon_core.matching import instance_stats

    ids = np.zeros((10, 12), np.int32)
    ids[2:5, 3:7] = 1
    ids[6, 10] = 4
    st = instance_stats(ids)
    assert [(s.mask_id, s.pixel_count, s.bbox) for s in st] == [(1, 12, (3, 2, 7, 5)), (4, 1, (10, 6, 11, 7))]
    assert instance_stats(np.zeros((3, 3), np.int32)) == []


def test_a_single_id_other_than_255_is_an_instance_mask() -> None:
    m = np.zeros((6, 10), np.uint8)
    m[1:3, 1:3] = 2
    m[1:3, 6:9] = 2  # one pane split by a mullion keeps its id
    ids = instance_ids(m)
    assert set(np.unique(ids)) == {0, 2}


def test_instance_stats_many_instances_one_pass() -> None:
    from glassrecon_core.matching import instance_stats

    ids = np.zeros((40, 50), np.int32)
    for k in range(1, 101):
        r, c = divmod(k - 1, 10)
        ids[4 * r : 4 * r + 2, 5 * c : 5 * c + 3] = k
    st = instance_stats(ids)
    assert len(st) == 100 and all(s.pixel_count == 6 for s in st)
    assert st[11].bbox == (5, 4, 8, 6)  # id 12: row 1, column 1
