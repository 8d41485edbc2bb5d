"""The 3D view's uncertainty colours (issue 24): every cloud coloured by the corrected depth's
per-pixel uncertainty (``uncertainty/<stem>.npy``), without viser (a recording scene)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.viewer.scene import SceneView, ViewOptions, build_sample_scene, cloud_node, read_frame_uncertainty
from glassrecon_core.io import dataset
from glassrecon_core.pointcloud import NO_REFERENCE_RGB, error_colors
from glassrecon_core.synthetic import SceneConfig, write_synthetic_dataset


class _Handle:
    def __init__(self, name: str, **kw: Any) -> None:
        self.name = name
        self.visible = kw.get("visible", True)
        self.colors = kw.get("colors")
        self.point_size = kw.get("point_size", 0.0)
        self.position = (0.0, 0.0, 0.0)

    def remove(self) -> None:
        pass


class _Scene:
    """Records what SceneView sends (the handful of SceneApi calls it makes)."""

    def __init__(self) -> None:
        self.nodes: dict[str, _Handle] = {}

    def _add(self, name: str, *args: Any, **kw: Any) -> _Handle:
        if len(args) >= 2 and "colors" not in kw:
            kw["colors"] = args[1]
        h = _Handle(name, **kw)
        self.nodes[name] = h
        return h

    add_frame = add_point_cloud = add_mesh_simple = add_line_segments = _add
    add_label = add_icosphere = add_camera_frustum = _add


@pytest.fixture(scope="module")
def sample_and_sigma(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dataset.Sample, np.ndarray]:
    root = tmp_path_factory.mktemp("viewer_unc") / "ds"
    write_synthetic_dataset(root, count=1, seed=0, config=SceneConfig(width=160, height=120))
    s = dataset.load_sample(root, "synth_0000")
    sigma = np.where(s.depth_m > 0, np.float32(0.02), np.float32(0.0)).astype(np.float32)
    sigma[s.mask > 0] = 0.5
    sigma[:10, :] = 0.0  # no corrected depth there
    dataset.write_npy(root / "uncertainty" / "synth_0000.npy", sigma)
    return root, s, sigma


def test_uncertainty_colours_every_cloud_by_its_pixels_sigma(
        sample_and_sigma: tuple[Path, dataset.Sample, np.ndarray]) -> None:
    root, s, sigma = sample_and_sigma
    got = read_frame_uncertainty(root, "synth_0000", s.shape)
    assert got is not None and np.array_equal(got, sigma)
    assert read_frame_uncertainty(root, "synth_0000", (10, 10)) is None  # does not fit the frame
    assert read_frame_uncertainty(root, "nothere", s.shape) is None
    assert read_frame_uncertainty(None, "x", (1, 1)) is None
    scene = build_sample_scene(s, uncertainty_m=got)
    fake = _Scene()
    view = SceneView(fake)  # type: ignore[arg-type]
    view.show(scene, ViewOptions(color_mode="rgb"))
    raw = scene.layer("raw")
    assert raw is not None
    h = fake.nodes[cloud_node("raw")]
    assert np.array_equal(h.colors, raw.cloud.rgb)
    view.set_options(ViewOptions(color_mode="uncertainty", error_max_m=0.1))
    px = raw.cloud.pixels
    per_point = sigma[px[:, 1], px[:, 0]]
    assert np.array_equal(h.colors, error_colors(per_point, vmax_m=0.1, valid=per_point > 0))
    glass = per_point >= 0.5
    assert glass.any() and (h.colors[glass] == (122, 4, 3)).all()  # over the range: TURBO's top
    assert (per_point == 0).any() and (h.colors[per_point == 0] == NO_REFERENCE_RGB).all()
    # the range slider re-colours; back to RGB restores the photo colours
    view.set_options(ViewOptions(color_mode="uncertainty", error_max_m=1.0))
    assert not (h.colors[glass] == (122, 4, 3)).all()
    view.set_options(ViewOptions(color_mode="rgb"))
    assert np.array_equal(h.colors, raw.cloud.rgb)
    # without an uncertainty map every point is grey (no reference), not a fake colour
    plain = build_sample_scene(s)
    assert plain.uncertainty_m is None
    view.show(plain, ViewOptions(color_mode="uncertainty"))
    assert (fake.nodes[cloud_node("raw")].colors == NO_REFERENCE_RGB).all()


def test_uncertainty_of_a_sequence_corrected_elsewhere(tmp_path: Path) -> None:
    """``correct --out DIR`` outside the sequence writes DIR/uncertainty; once ``map
    --corrected-dir DIR`` made the corrected map from it (the one the nav page shows), the 3D
    view colours the served sequence's frames by those maps too (it read only
    SEQUENCE/uncertainty, so every point was grey)."""
    from app.cli import main
    from tests.optional import import_or_skip

    import_or_skip("open3d")
    root, away = tmp_path / "walk", tmp_path / "away" / "depths"
    assert main(["synth-seq", str(root), "--frames", "6", "--seed", "3", "--width", "160", "--height", "120",
                 "--prior-failures", "1"]) == 0
    stem = dataset.list_stems(root)[2]
    s = dataset.load_sample(root, stem)
    assert main(["correct", str(root), "--prior", "synthetic-depth", "--temporal", "--out", str(away)]) == 0
    assert not (root / "uncertainty").exists()
    assert read_frame_uncertainty(root, stem, s.shape) is None  # no map names DIR yet: nothing to go by
    assert main(["map", str(root), "--depth", "corrected", "--corrected-dir", str(away),
                 "--voxel", "0.04"]) == 0
    got = read_frame_uncertainty(root, stem, s.shape)
    assert got is not None
    assert np.array_equal(got, np.load(away / "uncertainty" / f"{stem}.npy"))
    fake = _Scene()
    view = SceneView(fake)  # type: ignore[arg-type]
    view.show(build_sample_scene(s, uncertainty_m=got), ViewOptions(color_mode="uncertainty"))
    colours = fake.nodes[cloud_node("raw")].colors
    assert colours is not None and (colours != NO_REFERENCE_RGB).any(axis=1).mean() > 0.5
