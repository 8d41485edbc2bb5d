"""The map with per-pixel uncertainty (issue 24): uncertain depth is not fused, and cells whose
only evidence is uncertain are unknown (-1, PGM 205), never free; a path avoids them by default."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from glassrecon_core import tolerances as tol
from glassrecon_core.errors import DatasetError
from glassrecon_core.nav.mapping import (
    COLOURS,
    PGM_UNKNOWN,
    UNKNOWN,
    MapError,
    OccupancyGrid,
    load_occupancy_map,
    max_sigma_for,
    read_uncertain_cells,
    read_uncertainty_file,
    render_occupancy,
    write_occupancy_map,
    write_uncertain_cells,
)
from glassrecon_core.nav.planning import plan_path
from glassrecon_core.nav.sequence import correct_sequence, load_frame, load_sequence
from glassrecon_core.synthetic.lobby import SequenceConfig, load_layout, write_synthetic_sequence
from tests.optional import import_or_skip
from tests.synth_uncertainty import UNCERTAINTY_DIR, write_see_through_uncertainty

EXTENT = (-0.5, -0.5, 7.0, 8.5)


def test_the_cut_comes_from_the_grid_and_the_robot() -> None:
    assert max_sigma_for(0.05) == pytest.approx(tol.MAP_SIGMA_RADIUS_M / tol.MAP_SIGMA_SAFETY) == 0.1
    assert max_sigma_for(0.05, radius_m=0.4) == pytest.approx(0.2)
    assert max_sigma_for(0.5) == pytest.approx(0.25)  # never under half a cell


def test_uncertain_cells_file_and_picture(tmp_path: Path) -> None:
    data = np.full((4, 6), UNKNOWN, dtype=np.int8)
    data[0, :] = 0
    unc = np.zeros((4, 6), dtype=bool)
    unc[2, 1:4] = True
    write_uncertain_cells(tmp_path / "u.png", unc)
    assert np.array_equal(read_uncertain_cells(tmp_path / "u.png", shape=(4, 6)), unc)
    assert read_uncertain_cells(tmp_path / "u.png", shape=(5, 6)) is None  # an older map's
    assert read_uncertain_cells(tmp_path / "none.png", shape=(4, 6)) is None
    img = render_occupancy(OccupancyGrid(data=data, resolution_m=0.1, uncertain=unc), scale=1)
    assert tuple(img[2, 2]) == COLOURS["uncertain"] and tuple(img[3, 3]) == COLOURS["unknown"]
    assert tuple(img[0, 0]) == COLOURS["free"]
    # map_server sees them as unknown like any other (the PGM has no third kind of unknown)
    grid = OccupancyGrid(data=data, resolution_m=0.1, uncertain=unc)
    _, yml = write_occupancy_map(grid, tmp_path / "map.yaml")
    pgm = cv2.imread(str(tmp_path / "map.pgm"), cv2.IMREAD_UNCHANGED)
    assert (pgm[unc] == PGM_UNKNOWN).all() and (load_occupancy_map(yml).data[unc] == UNKNOWN).all()


def test_read_uncertainty_file_names_the_file(tmp_path: Path) -> None:
    np.save(tmp_path / "a.npy", np.full((3, 4), 0.1, dtype=np.float32))
    assert read_uncertainty_file(tmp_path / "a.npy", shape=(3, 4)).dtype == np.float32
    with pytest.raises(DatasetError, match=r"a\.npy: uncertainty must be a float \(4, 3\)"):
        read_uncertainty_file(tmp_path / "a.npy", shape=(4, 3))
    np.save(tmp_path / "b.npy", np.array([[np.nan, 0.1]], dtype=np.float32))
    with pytest.raises(DatasetError, match=r"b\.npy: uncertainty must be finite"):
        read_uncertainty_file(tmp_path / "b.npy", shape=(1, 2))
    with pytest.raises(DatasetError, match=r"c\.npy: uncertainty map missing"):
        read_uncertainty_file(tmp_path / "c.npy", shape=(1, 2))


# ---------------------------------------------------------------- the lobby (Open3D)


@pytest.fixture(scope="module")
def see_through(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A corrected lobby walk whose glass the corrected depth sees through in every frame,
    with the uncertainty saying so (0.5 m on those pixels, 1 % of depth elsewhere)."""
    import_or_skip("open3d")
    import_or_skip("skimage")
    root = tmp_path_factory.mktemp("unc") / "seq"
    write_synthetic_sequence(root, frames=22, seed=0, config=SequenceConfig(width=160, height=120))
    assert correct_sequence(root, prior="synthetic-depth", method="robust").failed == ()
    return root, write_see_through_uncertainty(root)


def _grid(root: Path, *, sigma: str | None, **kw: object) -> tuple[OccupancyGrid, object]:
    from glassrecon_core.nav.mapping import FusedMap, occupancy_grid

    seq = load_sequence(root)
    fm = FusedMap(voxel_m=0.04, **kw)  # type: ignore[arg-type]
    for stem, t in zip(seq.stems, seq.T_world_camera, strict=True):
        f = load_frame(root, stem, depth="corrected")
        s = None
        if sigma == "files":
            s = read_uncertainty_file(root / UNCERTAINTY_DIR / f"{stem}.npy", shape=f.depth_m.shape)
        elif sigma is not None:
            s = np.full(f.depth_m.shape, float(sigma), dtype=np.float32)
        fm.integrate(f.depth_m, f.intrinsics, t, rgb=f.rgb, sigma_m=s)
    return occupancy_grid(fm, resolution_m=0.05, band_m=(0.1, 1.8), extent_xy=EXTENT), fm


def test_see_through_glass_is_unknown_not_free_and_the_path_goes_around(
        see_through: tuple[Path, list[str]], tmp_path: Path) -> None:
    root, failed = see_through
    assert len(failed) >= 10
    lay = load_layout(root)
    plain, _ = _grid(root, sigma=None)
    g, fm = _grid(root, sigma="files")
    door = g.polygon_cells(lay.glass[0].polygon_xy)
    # without the uncertainty the see-through depth clears the door: the path goes through it
    assert plain.free[door].mean() > 0.8
    p0 = plan_path(plain, lay.start_xy, lay.goal_xy, radius_m=0.2)
    assert p0.found and door[p0.cells[:, 0], p0.cells[:, 1]].any()
    # with it, the door's cells are unknown because only uncertain depth saw them
    assert g.uncertain is not None and g.uncertain.shape == g.shape
    assert g.uncertain[door].mean() > 0.6 and g.free[door].mean() < 0.25
    assert not (g.uncertain & ~g.unknown).any()  # never free, never occupied
    assert fm.sigma_pixels[1] > 0 and fm.sigma_pixels[1] < fm.sigma_pixels[0] / 2  # type: ignore[attr-defined]
    # everything else is as certain as before: the extra unknown cells are the uncertain ones
    assert int(g.unknown.sum()) - int(plain.unknown.sum()) <= int(g.uncertain.sum())
    # through the map_server files: unknown (-1), so the planner's policy decides
    _, yml = write_occupancy_map(g, tmp_path / "map.yaml")
    back = load_occupancy_map(yml)
    assert (back.data[g.uncertain] == UNKNOWN).all()
    blocked = plan_path(back, lay.start_xy, lay.goal_xy, radius_m=0.2)
    assert blocked.found and not door[blocked.cells[:, 0], blocked.cells[:, 1]].any()
    opening = back.polygon_cells(lay.openings[0].polygon_xy)
    assert opening[blocked.cells[:, 0], blocked.cells[:, 1]].any()
    assert blocked.length_m > p0.length_m + 2.0
    free = plan_path(back, lay.start_xy, lay.goal_xy, radius_m=0.2, unknown="free")
    assert free.found and door[free.cells[:, 0], free.cells[:, 1]].any()


def test_the_cut_decides_which_samples_are_evidence(see_through: tuple[Path, list[str]]) -> None:
    root, _ = see_through
    plain, _ = _grid(root, sigma=None)
    under, fm_under = _grid(root, sigma="0.099")  # every pixel just under the 0.1 m cut: as without
    assert np.array_equal(under.data, plain.data) and not under.uncertain.any()  # type: ignore[union-attr]
    assert fm_under.sigma_pixels[1] == 0  # type: ignore[attr-defined]
    over, fm_over = _grid(root, sigma="0.101", min_weight=0.0)  # every pixel over it: nothing is known
    assert not over.free.any() and not over.occupied.any()
    assert over.uncertain.sum() > 0.9 * (plain.free | plain.occupied).sum()  # type: ignore[union-attr]
    assert fm_over.surface_points()[0].shape[0] == 0  # type: ignore[attr-defined]
    wider, _ = _grid(root, sigma="0.101", max_sigma_m=0.2)  # a wider cut takes them again
    assert np.array_equal(wider.data, plain.data)


def test_uncertainty_inputs_are_checked(see_through: tuple[Path, list[str]]) -> None:
    from glassrecon_core.nav.mapping import FusedMap

    root, _ = see_through
    f = load_frame(root, load_sequence(root).stems[0], depth="corrected")
    fm = FusedMap(voxel_m=0.05)
    with pytest.raises(MapError, match="uncertainty has shape"):
        fm.integrate(f.depth_m, f.intrinsics, np.eye(4), sigma_m=np.zeros((3, 3)))
    bad = np.zeros(f.depth_m.shape, dtype=np.float32)
    bad[0, 0] = np.inf
    with pytest.raises(MapError, match="finite"):
        fm.integrate(f.depth_m, f.intrinsics, np.eye(4), sigma_m=bad)
    with pytest.raises(MapError, match="uncertainty cut"):
        FusedMap(voxel_m=0.05, max_sigma_m=0.0)
