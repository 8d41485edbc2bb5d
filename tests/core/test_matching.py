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


def _two_panes() -> np.ndarray:
    ids = np.zeros((20, 20), np.int32)
    ids[2:8, 2:8] = 1
    ids[12:18, 12:18] = 3
    return ids


@pytest.mark.parametrize(
    ("points", "ids", "match"),
    [
        ([[np.nan, 3], [6, 3], [6, 6]], _two_panes(), "x: point 1 is not finite"),
        ([[3, 3], [np.inf, 3], [6, 6]], _two_panes(), "x: point 2 is not finite"),
        ([[3, 3, 3], [6, 3, 3]], _two_panes(), r"x: points must be \(N, 2\)"),
        ([[3, 3]], np.ones(5, np.int32), r"x: the instance mask must be \(H, W\)"),
        ([[3, 3], [6, 3], [6, 6]], _two_panes() * 0.5, "x: instance ids must be integers"),
        ([[3, 3], [6, 3], [6, 6]], np.where(_two_panes() == 3, -1, _two_panes()),
         "x: instance ids must lie in"),
    ],
)
def test_hostile_match_inputs_are_match_errors(points: list, ids: np.ndarray, match: str) -> None:
    # Before: NaN clicks were cast to INT_MIN and matched anyway (ratio 0.75), a (N, 3) array
    # was silently reshaped, float ids made "instance 0" the match, a 1-D mask raised
    # IndexError and negative ids a numpy error (or were matched).
    with pytest.raises(MatchError, match=match):
        match_instance(points, ids, where="x")


def test_far_points_do_not_wrap_around_int32() -> None:
    ids = _two_panes()
    near = match_instance([[1e3, 3], [6, 3], [6, 6]], ids)
    far = match_instance([[1e12, 3], [6, 3], [6, 6]], ids)  # wrapped to garbage before
    assert far.ratio == pytest.approx(near.ratio) and far.mask_id == near.mask_id == 1


def test_sparse_huge_ids_match_without_a_table_up_to_the_largest_id() -> None:
    ids = _two_panes().astype(np.int64)
    ids[ids == 3] = 2_000_000_000
    got = match_instance([[13, 13], [16, 13], [16, 16]], ids)
    assert got.mask_id == 2_000_000_000 and got.ratio == 1.0


def test_match_is_independent_of_id_numbering() -> None:
    ids = _two_panes()
    renum = np.select([ids == 1, ids == 3], [41, 7], 0).astype(np.int32)
    for pts in ([[3, 3], [6, 3], [6, 6]], [[13, 13], [16, 13], [16, 16]], [[3, 3], [14, 14], [3, 14]]):
        a, b = match_instance(pts, ids), match_instance(pts, renum)
        assert sorted(a.ratios.values())[-2] < a.ratio  # no tie (ties go to the lower id)
        assert {1: 41, 3: 7}[a.mask_id] == b.mask_id and a.ratio == b.ratio


@pytest.mark.parametrize(
    "mask",
    [np.full((3, 3), 0.5), np.array([[0, -3], [1, 0]], np.int16), np.array([[0, 4_000_000_000]], np.uint32)],
)
def test_instance_ids_refuse_non_integer_negative_or_overflowing_ids(mask: np.ndarray) -> None:
    # uint32 4e9 wrapped to -294967296 in int32; float NaN crashed; negative ids were kept
    with pytest.raises(MatchError, match="instance_ids: instance ids must"):
        instance_ids(mask)
