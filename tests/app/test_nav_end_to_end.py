"""Issue 24 end to end with the real files (no tests/synth_uncertainty.py): ``synth-seq
--prior-failures`` -> ``correct --temporal`` -> ``map --depth corrected`` (its uncertainty) ->
``plan`` -> ``/api/nav``; the same with ``correct --out`` elsewhere (map, plan and the page
find what correct wrote: one folder rule, ``nav.uncertainty.uncertainty_dir``); and an
imported TUM RGB-D recording with poses through ``correct --temporal``, ``map`` and ``plan``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io.dataset import PriorInfo, list_stems, write_prior, write_prior_info
from glassrecon_core.nav.mapping import UNCERTAIN_CELLS, load_occupancy_map
from glassrecon_core.nav.uncertainty import uncertainty_dir
from glassrecon_core.synthetic.lobby import NavLayout, SequenceConfig, generate_sequence, load_layout
from tests.app.test_correct_temporal import _tum_folder
from tests.optional import import_or_skip

import_or_skip("open3d")
import_or_skip("skimage")

PRIOR = "synthetic-depth"
EXT = ["--extent", "-0.5", "-0.5", "7.0", "8.5", "--voxel", "0.04"]


def _crossing_x(wp: np.ndarray, wall_y: float) -> float:
    """Where the path's polyline (N, 2) meters first crosses the dividing wall (y = wall_y)."""
    k = int(np.argmax(wp[:, 1] > wall_y))
    a, b = wp[k - 1], wp[k]
    return float(a[0] + (b[0] - a[0]) * (wall_y - a[1]) / (b[1] - a[1]))


def _through_opening(path_json: Path, lay: NavLayout) -> bool:
    plan = json.loads(path_json.read_text())
    if not plan["found"]:
        return False
    x = _crossing_x(np.array(plan["waypoints_xy"]), lay.wall_y)
    xs = lay.openings[0].polygon_xy[:, 0]
    return bool(xs.min() < x < xs.max())


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30-frame walk whose prior sees through the glass in 3 frames, written once; the
    tests copy it."""
    root = tmp_path_factory.mktemp("nav-e2e") / "walk"
    assert main(["synth-seq", str(root), "--frames", "30", "--seed", "3", "--width", "160", "--height", "120",
                 "--prior-failures", "3"]) == 0
    return root


def _api(root: Path) -> tuple[dict, list[bytes]]:
    """GET /api/nav of the app serving ``root`` and the two PNGs of the first frame the report
    says was fixed (re-fitted or pixels replaced)."""
    from tests.app.conftest import make_env

    env = make_env(root)
    try:
        h = env.h("annotator")
        body = env.client.get("/api/nav", headers=h).json()
        refit = [f["stem"] for f in (body["temporal"] or {"frames": []})["frames"]
                 if f["refit"] or f["pixels_replaced"]]
        pngs = []
        for f in (body["uncertainty"] or {"frames": []})["frames"]:
            if refit and f["stem"] == refit[0]:
                for url in (f["depth"], f["uncertainty"]):
                    r = env.client.get(url, headers=h)
                    assert r.status_code == 200, (url, r.text)
                    pngs.append(r.content)
        return body, pngs
    finally:
        env.client.close()
        env.services.db.dispose()


def test_walk_correct_temporal_map_plan_page(walk: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    root = tmp_path / "walk"
    shutil.copytree(walk, root)
    stems = list_stems(root)
    assert main(["correct", str(root), "--prior", PRIOR, "--temporal"]) == 0
    report = json.loads((root / "temporal_report.json").read_text())
    assert [f["stem"] for f in report["frames"]] == stems
    assert report["summary"]["frames_with_replaced_pixels"] >= 1
    for depth in ("raw", "corrected"):
        assert main(["map", str(root), "--depth", depth, *EXT]) == 0
    capsys.readouterr()
    assert main(["plan", str(root / "nav/raw/map.yaml"), str(root / "nav/corrected/map.yaml"),
                 "--scene", str(root / "nav_scene.json"), "--compare", str(root / "nav/compare.png")]) == 0
    info = json.loads((root / "nav/corrected/map_info.json").read_text())
    # the map read correct's own uncertainty, and it is mostly under the cut: the map is not all unknown
    assert info["uncertainty"]["dir"] == str((root / "uncertainty").resolve())
    assert info["uncertainty"]["max_sigma_m"] == pytest.approx(0.1)
    px, over = info["uncertainty"]["pixels"], info["uncertainty"]["pixels_over_cut"]
    with_depth = sum(int((np.load(root / "uncertainty" / f"{s}.npy") > 0).sum()) for s in stems)
    assert 0.9 * with_depth < px <= with_depth  # the pixels with depth (within --max-depth)
    assert 0 < over < px  # measured shares: docs/navigation.md, "Uncertainty in the map"
    raw = json.loads((root / "nav/raw/map_info.json").read_text())
    assert info["cells"]["free"] > 0.7 * raw["cells"]["free"]
    grid = load_occupancy_map(root / "nav/corrected/map.yaml")
    mask = cv2.imread(str(root / "nav/corrected" / UNCERTAIN_CELLS), cv2.IMREAD_GRAYSCALE) > 127
    assert int(mask.sum()) == info["cells"]["unknown_uncertain"]
    assert (grid.data[mask] == -1).all()
    # the corrected path goes round through the real opening; the raw one through the glass door
    lay = load_layout(root)
    assert _through_opening(root / "nav/corrected/path.json", lay)
    assert json.loads((root / "nav/raw/path.json").read_text())["length_m"] < 5.5
    # the page's API: the real uncertainty and the temporal report, its pictures served
    body, pngs = _api(root)
    assert [f["stem"] for f in body["uncertainty"]["frames"]] == stems
    assert body["uncertainty"]["cut_m"] == pytest.approx(0.1)
    assert body["temporal"]["mode"] == "causal" and len(body["temporal"]["frames"]) == len(stems)
    assert sum(f["refit"] for f in body["temporal"]["frames"]) == report["summary"]["refit"]
    assert len(pngs) == 2 and all(p[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_correct_out_elsewhere_map_plan_and_page_find_it(walk: Path, tmp_path: Path) -> None:
    root, away = tmp_path / "walk", tmp_path / "away" / "depths"
    shutil.copytree(walk, root)
    assert main(["correct", str(root), "--prior", PRIOR, "--temporal", "--out", str(away)]) == 0
    assert (away / "uncertainty").is_dir() and (away / "temporal_report.json").is_file()
    assert not (root / "uncertainty").exists() and not (root / "temporal_report.json").exists()
    assert uncertainty_dir(root, away) == away.absolute() / "uncertainty"
    assert main(["map", str(root), "--depth", "corrected", "--corrected-dir", str(away), *EXT]) == 0
    info = json.loads((root / "nav/corrected/map_info.json").read_text())
    assert info["uncertainty"]["dir"] == str((away / "uncertainty").resolve())
    assert info["corrected_dir"] == str(away.resolve())
    assert main(["plan", str(root / "nav/corrected/map.yaml"), "--scene", str(root / "nav_scene.json")]) == 0
    assert _through_opening(root / "nav/corrected/path.json", load_layout(root))
    # the page finds the report beside that uncertainty folder and the corrected depth it was mapped from
    body, pngs = _api(root)
    assert len(body["uncertainty"]["frames"]) == len(list_stems(root))
    assert body["temporal"] is not None and body["temporal"]["mode"] == "causal"
    assert len(pngs) == 2


def test_correct_out_under_the_sequence_itself(walk: Path, tmp_path: Path) -> None:
    """--out SEQUENCE (the PNGs beside images/): correct writes SEQUENCE/uncertainty and map
    --corrected-dir SEQUENCE reads it (map's own rule once took SEQUENCE/../uncertainty)."""
    root = tmp_path / "walk"
    shutil.copytree(walk, root)
    stems = list_stems(root)
    assert main(["correct", str(root), "--prior", PRIOR, "--out", str(root)]) == 0
    assert sorted(p.stem for p in (root / "uncertainty").glob("*.npy")) == stems
    assert main(["map", str(root), "--depth", "corrected", "--corrected-dir", str(root), *EXT]) == 0
    info = json.loads((root / "nav/corrected/map_info.json").read_text())
    assert info["uncertainty"]["dir"] == str((root / "uncertainty").resolve())


def test_imported_tum_recording_temporal_map_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The issue's "Done when": an imported sequence with poses (TUM RGB-D layout) through
    correct --temporal, map (with its uncertainty) and plan, which avoids the glass door."""
    synthetic = generate_sequence(3, frames=30, config=SequenceConfig(prior_failures=3))
    src = tmp_path / "recording"
    _tum_folder(synthetic, src)
    seq = tmp_path / "imported"
    assert main(["import", "tum", str(src), str(seq), "--intrinsics", str(tmp_path / "camera.json")]) == 0
    stems = list_stems(seq)
    write_prior_info(seq, PriorInfo(name=PRIOR, space="depth", model="synthetic"))
    for stem, f in zip(stems, synthetic.frames, strict=True):
        write_prior(seq, PRIOR, stem, f.prior_depth)
    assert main(["correct", str(seq), "--prior", PRIOR, "--temporal"]) == 0
    report = json.loads((seq / "temporal_report.json").read_text())
    assert report["summary"]["alone"] == 0 and report["summary"]["frames_with_replaced_pixels"] >= 1
    assert main(["map", str(seq), "--depth", "corrected", *EXT]) == 0
    info = json.loads((seq / "nav/corrected/map_info.json").read_text())
    assert info["uncertainty"]["dir"] == str((seq / "uncertainty").resolve()) and info["unposed_frames"] == []
    assert 0 < info["uncertainty"]["pixels_over_cut"] < info["uncertainty"]["pixels"]
    lay = synthetic.layout
    capsys.readouterr()
    assert main(["plan", str(seq / "nav/corrected/map.yaml"), "--start", *map(str, lay.start_xy),
                 "--goal", *map(str, lay.goal_xy)]) == 0
    assert "unknown blocked" in capsys.readouterr().out
    assert _through_opening(seq / "nav/corrected/path.json", lay)
