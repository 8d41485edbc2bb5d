"""Pairing colour and depth by stamp, thinning, slerp, trajectories and the tf tree."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.errors import GlassReconError
from glassrecon_core.io.importers.layout import RecordingError, stamp_stem
from glassrecon_core.io.importers.pairing import associate, thin
from glassrecon_core.io.importers.transforms import TfTree, Trajectory, pose_matrix, slerp
from glassrecon_core.nav.sequence import matrix_to_quaternion, quaternion_to_matrix


def test_associate_nearest_within_max_dt() -> None:
    a = [0.0, 0.0333, 0.0667, 0.1]
    b = [0.004, 0.037, 0.2, 0.095]
    p = associate(a, b, max_dt_s=0.02)
    assert p.first.tolist() == [0, 1, 3] and p.second.tolist() == [0, 1, 3]
    assert p.dt_s == pytest.approx([0.004, 0.0037, -0.005])


def test_associate_is_one_to_one_and_takes_the_nearest_pair_first() -> None:
    # both colour frames are within 20 ms of the one depth frame: the nearer one gets it
    p = associate([0.0, 0.010], [0.006], max_dt_s=0.02)
    assert p.first.tolist() == [1] and p.second.tolist() == [0]
    assert len(associate([], [1.0], max_dt_s=1)) == 0
    with pytest.raises(GlassReconError, match="max_dt"):
        associate([0.0], [0.0], max_dt_s=-1)


def _greedy_reference(a: list[float], b: list[float], max_dt: float) -> set[tuple[int, int]]:
    cands = sorted((abs(bj - ai), i, j) for i, ai in enumerate(a) for j, bj in enumerate(b)
                   if abs(bj - ai) <= max_dt)
    ua: set[int] = set()
    ub: set[int] = set()
    out = set()
    for _, i, j in cands:
        if i not in ua and j not in ub:
            ua.add(i)
            ub.add(j)
            out.add((i, j))
    return out


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 400), max_size=25), st.lists(st.integers(0, 400), max_size=25),
       st.integers(0, 30))
def test_associate_matches_the_brute_force_greedy(a_ms: list[int], b_ms: list[int], dt_ms: int) -> None:
    a = [x / 1000 for x in a_ms]
    b = [x / 1000 for x in b_ms]
    p = associate(a, b, max_dt_s=dt_ms / 1000 + 1e-9)
    got = set(zip(p.first.tolist(), p.second.tolist(), strict=True))
    assert got == _greedy_reference(a, b, dt_ms / 1000 + 1e-9)
    assert len(set(p.second.tolist())) == len(p)


def test_thin_every_and_hz() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(30) / 30 + rng.uniform(-0.004, 0.004, 30)
    t[0] = 0.0
    assert thin(t, every=3).tolist() == list(range(0, 30, 3))
    k = thin(t, hz=10)
    # the frame nearest each 0.1 s slot, despite the jitter (the last slot, 1.0 s, gets frame 29)
    assert k.tolist() == [*range(0, 30, 3), 29]
    assert np.diff(t[k][:-1]).min() > 0.09
    # unordered stamps: indices into the input, in time order
    assert thin([0.2, 0.0, 0.1], every=2).tolist() == [1, 0]
    with pytest.raises(GlassReconError, match="every"):
        thin(t, every=0)
    with pytest.raises(GlassReconError, match="hz"):
        thin(t, hz=-1.0)


def test_stamp_stems_sort_in_time_order() -> None:
    stamps = [12_500_000_000, 1_700_000_000_000_000_001, 99_000_000_000, 5]
    stems = [stamp_stem(s) for s in stamps]
    assert stems[0] == "0000000012.500000000"
    assert sorted(stems) == [stamp_stem(s) for s in sorted(stamps)]
    assert float(stems[1]) == pytest.approx(1.7e9)


def _rz(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])


def test_slerp_halfway_and_shortest_arc() -> None:
    q0 = matrix_to_quaternion(np.eye(3))
    q1 = matrix_to_quaternion(_rz(math.pi / 2))
    assert np.allclose(quaternion_to_matrix(slerp(q0, q1, 0.5)), _rz(math.pi / 4))
    assert np.allclose(quaternion_to_matrix(slerp(q0, -q1, 0.25)), _rz(math.pi / 8))  # q and -q
    assert np.allclose(quaternion_to_matrix(slerp(q1, q1 * 1.0001, 0.5)), _rz(math.pi / 2))


def test_trajectory_interpolates_and_never_extrapolates() -> None:
    tr = Trajectory()  # samples added out of order on purpose
    tr.add(1.0, [1, 0, 0], matrix_to_quaternion(_rz(0.5)))
    tr.add(0.0, [0, 0, 0], matrix_to_quaternion(_rz(0.0)))
    tr.add(3.0, [3, 2, 0], matrix_to_quaternion(_rz(1.5)))
    m = tr.at(0.25)
    assert m is not None and np.allclose(m, pose_matrix([0.25, 0, 0], matrix_to_quaternion(_rz(0.125))))
    m = tr.at(2.0)
    assert m is not None and np.allclose(m[:3, 3], [2, 1, 0]) and np.allclose(m[:3, :3], _rz(1.0))
    assert tr.at(-0.1) is None and tr.at(3.01) is None
    assert tr.at(3.01, tolerance_s=0.02) is not None
    assert tr.at(2.0, max_gap_s=1.5) is None  # the samples around 2.0 are 2 s apart
    assert tr.span_s == (0.0, 3.0)


def test_tf_tree_composes_the_chain_both_ways() -> None:
    tree = TfTree()
    t_a = pose_matrix([1, 0, 0], matrix_to_quaternion(_rz(0.3)))
    t_b = pose_matrix([0, 2, 0], matrix_to_quaternion(_rz(-0.1)))
    tree.add("/map", "odom", 0.0, t_a[:3, 3], matrix_to_quaternion(t_a[:3, :3]), static=True)
    for s in (0.0, 1.0):
        m = pose_matrix([s, 0, 0], matrix_to_quaternion(_rz(s)))
        tree.add("odom", "base", s, m[:3, 3], matrix_to_quaternion(m[:3, :3]), static=False)
    tree.add("base", "cam", 0.0, t_b[:3, 3], matrix_to_quaternion(t_b[:3, :3]), static=True)
    want = t_a @ pose_matrix([0.5, 0, 0], matrix_to_quaternion(_rz(0.5))) @ t_b
    got = tree.lookup("map", "/cam", 0.5)
    assert got is not None and np.allclose(got, want)
    back = tree.lookup("cam", "map", 0.5)
    assert back is not None and np.allclose(back @ want, np.eye(4))
    assert tree.lookup("map", "cam", 1.5) is None  # the moving link ends at 1 s
    assert tree.frames == ["base", "cam", "map", "odom"]
    with pytest.raises(RecordingError, match="no frame 'world'.*base, cam, map, odom"):
        tree.lookup("world", "cam", 0.5)
    tree.add("other_root", "lonely", 0.0, [0, 0, 0], [0, 0, 0, 1], static=True)
    with pytest.raises(RecordingError, match="no chain between 'map' and 'lonely'"):
        tree.check("map", "lonely")
