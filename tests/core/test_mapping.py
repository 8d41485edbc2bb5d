"""Mapping: map_server files, grid geometry, TSDF fusion, and the glass-door result."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from glassrecon_core.errors import DatasetError
from glassrecon_core.nav.mapping import (
    FREE,
    OCCUPIED,
    PGM_FREE,
    PGM_OCCUPIED,
    PGM_UNKNOWN,
    UNKNOWN,
    MapError,
    OccupancyGrid,
    load_occupancy_map,
    up_rotation,
    write_occupancy_map,
)
from glassrecon_core.nav.planning import plan_path
from glassrecon_core.nav.sequence import correct_sequence, load_frame, load_sequence
from glassrecon_core.synthetic.lobby import SequenceConfig, load_layout, write_synthetic_sequence
from tests.optional import import_or_skip


def test_map_files_round_trip_and_map_server_format(tmp_path: Path) -> None:
    data = np.full((5, 7), UNKNOWN, dtype=np.int8)
    data[1, 2] = OCCUPIED
    data[3, :] = FREE
    g = OccupancyGrid(data=data, resolution_m=0.05, origin=(-1.25, 2.5, 0.0))
    pgm, yml = write_occupancy_map(g, tmp_path / "m" / "map.yaml")
    raw = pgm.read_bytes()
    assert raw.startswith(b"P5\n")
    img = cv2.imread(str(pgm), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.shape == (5, 7)
    assert img[1, 2] == PGM_OCCUPIED and img[3, 0] == PGM_FREE and img[0, 0] == PGM_UNKNOWN
    text = yml.read_text()
    for line in ("image: map.pgm", "resolution: 0.050000", "origin: [-1.250000, 2.500000, 0.000000]",
                 "negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196", "mode: trinary"):
        assert line in text.splitlines()
    back = load_occupancy_map(yml)
    assert np.array_equal(back.data, data) and back.resolution_m == 0.05 and back.origin == (-1.25, 2.5, 0.0)


def test_reader_applies_map_server_thresholds(tmp_path: Path) -> None:
    values = np.array([[0, 89, 90, 100, 204, 205, 206, 250, 255]], dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "t.pgm"), values)
    (tmp_path / "t.yaml").write_text(
        "image: 't.pgm'  # quoted\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = load_occupancy_map(tmp_path / "t.yaml")
    p = (255 - values[0].astype(float)) / 255
    want = np.where(p > 0.65, OCCUPIED, np.where(p < 0.196, FREE, UNKNOWN))
    assert np.array_equal(g.data[0], want)
    assert list(g.data[0]) == [100, 100, -1, -1, -1, -1, 0, 0, 0]
    (tmp_path / "n.yaml").write_text("image: t.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 1\n")
    gn = load_occupancy_map(tmp_path / "n.yaml")  # negate: white is occupied
    assert gn.data[0, 0] == FREE and gn.data[0, -1] == OCCUPIED
    (tmp_path / "bad.yaml").write_text("image: t.pgm\nresolution: -1\norigin: [0, 0, 0]\n")
    with pytest.raises(DatasetError, match="resolution must be a positive number"):
        load_occupancy_map(tmp_path / "bad.yaml")
    (tmp_path / "bad2.yaml").write_text("image: nothere.pgm\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(DatasetError, match="nothere.pgm: map image missing"):
        load_occupancy_map(tmp_path / "bad2.yaml")


@settings(max_examples=60, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-np.pi, np.pi), st.floats(0.01, 0.5),
       st.integers(0, 29), st.integers(0, 19))
def test_cell_geometry(ox: float, oy: float, yaw: float, res: float, r: int, c: int) -> None:
    g = OccupancyGrid(data=np.zeros((30, 20), dtype=np.int8), resolution_m=res, origin=(ox, oy, yaw))
    x, y = g.center_of(r, c)
    rr, cc = g.cell_of(x, y)
    assert (int(rr), int(cc)) == (r, c)
    if yaw == 0.0:
        # the origin is the lower-left corner of the lower-left cell (row H-1, col 0)
        x0, y0 = g.center_of(29, 0)
        assert np.isclose(x0, ox + res / 2) and np.isclose(y0, oy + res / 2)


def test_up_rotations_are_proper() -> None:
    for up in ("+z", "-z", "+y", "-y", "+x", "-x"):
        r = up_rotation(up)  # type: ignore[arg-type]
        assert np.allclose(r @ r.T, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
        axis = {"x": 0, "y": 1, "z": 2}[up[1]]
        assert r[2, axis] == (1 if up[0] == "+" else -1)


# ---------------------------------------------------------------- fusion (Open3D)

@pytest.fixture(scope="module")
def o3d() -> object:
    """Open3D, or skip (only these tests need it)."""
    return import_or_skip("open3d")


@pytest.fixture(scope="module")
def lobby(tmp_path_factory: pytest.TempPathFactory, o3d: object) -> Path:
    root = tmp_path_factory.mktemp("lobby") / "seq"
    write_synthetic_sequence(root, frames=22, seed=0, config=SequenceConfig(width=160, height=120))
    rep = correct_sequence(root, prior="synthetic-depth", method="robust")
    assert rep.failed == ()
    return root


def _fuse(root: Path, depth: str, **kw: object) -> object:
    from glassrecon_core.nav.mapping import FusedMap

    seq = load_sequence(root)
    fm = FusedMap(voxel_m=0.04, **kw)  # type: ignore[arg-type]
    for stem, t in zip(seq.stems, seq.T_world_camera, strict=True):
        f = load_frame(root, stem, depth=depth)  # type: ignore[arg-type]
        fm.integrate(f.depth_m, f.intrinsics, t, rgb=f.rgb)
    return fm


@pytest.mark.slow
def test_glass_door_open_in_raw_map_closed_in_corrected(lobby: Path, tmp_path: Path) -> None:
    from glassrecon_core.nav.mapping import occupancy_grid

    lay = load_layout(lobby)
    results = {}
    for depth in ("raw", "corrected"):
        fm = _fuse(lobby, depth)
        grid = occupancy_grid(fm, resolution_m=0.05, band_m=(0.1, 1.8))  # type: ignore[arg-type]
        # through the map_server files, as a navigation stack would read them
        _, yml = write_occupancy_map(grid, tmp_path / depth / "map.yaml")
        grid = load_occupancy_map(yml)
        plan = plan_path(grid, lay.start_xy, lay.goal_xy, radius_m=0.2, unknown="blocked")
        assert plan.found, depth
        door = grid.polygon_cells(lay.glass[0].polygon_xy)
        glass = np.zeros(grid.shape, dtype=bool)
        for fp in lay.glass:
            glass |= grid.polygon_cells(fp.polygon_xy)
        opening = grid.polygon_cells(lay.openings[0].polygon_xy)
        rr, cc = plan.cells[:, 0], plan.cells[:, 1]
        results[depth] = (plan, int(door[rr, cc].sum()), int(glass[rr, cc].sum()), int(opening[rr, cc].sum()),
                          grid, door)
    raw_plan, raw_door, _, raw_open, raw_grid, raw_door_cells = results["raw"]
    cor_plan, _, cor_glass, cor_open, cor_grid, cor_door_cells = results["corrected"]
    # raw: the sensor reads through the door, the map leaves it free, the path goes through it
    assert raw_door > 0 and raw_open == 0
    assert raw_grid.free[raw_door_cells].mean() > 0.5
    dx, dy = np.subtract(lay.goal_xy, lay.start_xy)
    assert raw_plan.length_m < np.hypot(dx, dy) + 0.3
    # corrected: the door is an obstacle, the path avoids all glass and takes the real opening
    assert cor_grid.occupied[cor_door_cells].mean() > 0.5
    assert cor_glass == 0 and cor_open > 0
    assert cor_plan.length_m > raw_plan.length_m + 2.0


def test_fused_map_exports_ply_and_finds_the_floor(lobby: Path, tmp_path: Path, o3d: Any) -> None:
    from glassrecon_core.nav.mapping import estimate_floor, occupancy_grid

    fm = _fuse(lobby, "raw")
    mesh_p = fm.write_ply(tmp_path / "mesh.ply", kind="mesh")  # type: ignore[attr-defined]
    cloud_p = fm.write_ply(tmp_path / "cloud.ply", kind="points")  # type: ignore[attr-defined]
    mesh = o3d.io.read_triangle_mesh(str(mesh_p))
    cloud = o3d.io.read_point_cloud(str(cloud_p))
    assert len(mesh.triangles) > 1000 and len(cloud.points) > 1000
    pts = np.asarray(cloud.points)
    lay = load_layout(lobby)
    x0, y0, x1, y1 = lay.bounds_xy
    inside = (pts[:, 0] > x0 - 0.1) & (pts[:, 0] < x1 + 0.1) & (pts[:, 1] > y0 - 0.1) & (pts[:, 1] < y1 + 0.1)
    assert inside.mean() > 0.99  # the map is where the lobby is (poses and frames agree)
    p, n, _ = fm.surface_points()  # type: ignore[attr-defined]
    assert abs(estimate_floor(p, n, below=1.0)) < 0.03
    g = occupancy_grid(fm, floor_z="auto", extent_xy=(0.0, 0.0, 2.0, 1.0))  # type: ignore[arg-type]
    assert g.shape == (20, 40) and abs(g.info["floor_z"]) < 0.03
    with pytest.raises(MapError, match="height band"):
        occupancy_grid(fm, band_m=(1.0, 0.5))  # type: ignore[arg-type]


def test_fusion_validates_inputs(lobby: Path) -> None:
    from glassrecon_core.nav.mapping import FusedMap

    with pytest.raises(MapError, match="voxel size"):
        FusedMap(voxel_m=0.0)
    fm = FusedMap(voxel_m=0.05)
    f = load_frame(lobby, load_sequence(lobby).stems[0])
    with pytest.raises(MapError, match="4x4"):
        fm.integrate(f.depth_m, f.intrinsics, np.eye(3))
    with pytest.raises(MapError, match="intrinsics are"):
        fm.integrate(f.depth_m[:10], f.intrinsics, np.eye(4))


def test_drop_depth_edges_removes_smeared_edges_only() -> None:
    from glassrecon_core.nav.mapping import drop_depth_edges

    d = np.full((10, 12), 2.0, dtype=np.float32)
    d[:, 6:] = 6.0
    d[:, 5] = 4.0  # a blurred edge pixel floating between the two surfaces
    d[0, 0] = 0.0
    d[:, :4] += np.linspace(0, 0.03, 4, dtype=np.float32)  # a gentle slope stays
    out = drop_depth_edges(d, 0.1)
    assert (out[:, 4:7] == 0).all()  # both sides of each jump
    assert np.array_equal(out[:, 1:4], d[:, 1:4]) and np.array_equal(out[:, 8:], d[:, 8:])
    assert out[0, 0] == 0 and out[1, 0] == d[1, 0]  # a hole is no edge
