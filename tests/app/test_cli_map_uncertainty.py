"""``glassrecon map --depth corrected`` with the uncertainty maps of ``correct`` (issue 24), and
``plan``'s ``--unknown`` on the cells they leave unknown."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from glassrecon_core.nav.mapping import UNCERTAIN_CELLS, UNKNOWN, load_occupancy_map
from glassrecon_core.nav.uncertainty import uncertainty_dir
from glassrecon_core.synthetic.lobby import load_layout
from tests.optional import import_or_skip
from tests.synth_uncertainty import write_see_through_uncertainty

import_or_skip("open3d")
import_or_skip("skimage")

EXT = ["--extent", "-0.5", "-0.5", "7.0", "8.5", "--voxel", "0.04"]


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("cli-unc") / "seq"
    assert main(["synth-seq", str(root), "--frames", "20", "--seed", "2",
                 "--width", "160", "--height", "120"]) == 0
    assert main(["correct", str(root), "--prior", "synthetic-depth"]) == 0
    write_see_through_uncertainty(root)
    assert main(["map", str(root), "--depth", "corrected", *EXT]) == 0  # the uncertainty folder by default
    assert main(["map", str(root), "--depth", "corrected", "--uncertainty", "none",
                 "--out", str(root / "nav" / "plain"), *EXT]) == 0
    return root


def test_map_uses_the_uncertainty_by_default(seq: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cor, plain = seq / "nav" / "corrected", seq / "nav" / "plain"
    info = json.loads((cor / "map_info.json").read_text())
    pinfo = json.loads((plain / "map_info.json").read_text())
    assert info["uncertainty"]["dir"] == str((seq / "uncertainty").resolve())
    assert info["uncertainty"]["max_sigma_m"] == pytest.approx(0.1)
    assert 0 < info["uncertainty"]["pixels_over_cut"] < info["uncertainty"]["pixels"]
    assert pinfo["uncertainty"]["dir"] is None and pinfo["cells"]["unknown_uncertain"] == 0
    n = info["cells"]["unknown_uncertain"]
    assert n > 50 and n <= info["cells"]["unknown"]
    assert sum(info["cells"][k] for k in ("free", "occupied", "unknown")) == info["size"][0] * info["size"][1]
    # the cells file: exactly the counted cells, all unknown (205) in map.pgm
    grid = load_occupancy_map(cor / "map.yaml")
    mask = cv2.imread(str(cor / UNCERTAIN_CELLS), cv2.IMREAD_GRAYSCALE) > 127
    assert mask.shape == grid.shape and int(mask.sum()) == n and (grid.data[mask] == UNKNOWN).all()
    assert not (plain / UNCERTAIN_CELLS).exists()
    # map.png draws them darker grey (150), plain unknown stays 205
    png = cv2.cvtColor(cv2.imread(str(cor / "map.png")), cv2.COLOR_BGR2RGB)
    r, c = np.argwhere(mask)[0]
    assert tuple(png[r * 4, c * 4]) == (150, 150, 150)
    # plan: blocked by default (around the door, through the opening), free goes through the door
    lay = load_layout(seq)
    door = grid.polygon_cells(lay.glass[0].polygon_xy)
    assert grid.free[door].mean() < 0.3
    capsys.readouterr()
    assert main(["plan", str(cor / "map.yaml"), "--scene", str(seq / "nav_scene.json")]) == 0
    assert "unknown blocked" in capsys.readouterr().out
    wp = np.array(json.loads((cor / "path.json").read_text())["waypoints_xy"])
    assert json.loads((cor / "path.json").read_text())["length_m"] > 8.0
    x0, x1 = lay.openings[0].polygon_xy[:, 0].min(), lay.openings[0].polygon_xy[:, 0].max()
    k = int(np.argmax(wp[:, 1] > lay.wall_y))
    a, b = wp[k - 1], wp[k]
    assert x0 < a[0] + (b[0] - a[0]) * (lay.wall_y - a[1]) / (b[1] - a[1]) < x1
    assert main(["plan", str(cor / "map.yaml"), "--scene", str(seq / "nav_scene.json"), "--unknown", "free",
                 "--out", str(seq / "free.png")]) == 0
    assert json.loads((seq / "free.json").read_text())["length_m"] < 5.5  # straight through the door
    path = cv2.cvtColor(cv2.imread(str(cor / "path.png")), cv2.COLOR_BGR2RGB)
    assert (path == (150, 150, 150)).all(axis=-1).any()  # plan draws the uncertain cells too


def test_map_uncertainty_errors(seq: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["map", str(seq), "--depth", "raw", "--uncertainty", str(seq / "uncertainty")]) == 2
    assert "--uncertainty is the corrected depth's" in capsys.readouterr().err
    assert main(["map", str(seq), "--depth", "corrected", "--max-sigma", "0",
                 "--out", str(tmp_path / "a")]) == 2
    assert "--max-sigma must be a positive" in capsys.readouterr().err
    assert main(["map", str(seq), "--depth", "corrected", "--uncertainty", str(tmp_path / "nope")]) == 2
    capsys.readouterr()
    part = tmp_path / "part"
    shutil.copytree(seq / "uncertainty", part)
    victim = sorted(part.glob("*.npy"))[3]
    victim.unlink()
    out = tmp_path / "m"
    assert main(["map", str(seq), "--depth", "corrected", "--uncertainty", str(part), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"no uncertainty for frame '{victim.stem}'" in err[0]
    assert not out.exists()  # nothing half-written
    np.save(victim, np.zeros((2, 2), dtype=np.float32))
    assert main(["map", str(seq), "--depth", "corrected", "--uncertainty", str(part), "--out", str(out)]) == 2
    assert "uncertainty must be a float (120, 160) array" in capsys.readouterr().err


def test_default_uncertainty_folder(tmp_path: Path) -> None:  # map's default is correct's rule
    root = tmp_path / "seq"
    assert uncertainty_dir(root, None) == root / "uncertainty"
    assert uncertainty_dir(root, root / "temporal_depths") == (root / "uncertainty").absolute()
    away = tmp_path / "elsewhere"
    assert uncertainty_dir(root, away) == (away / "uncertainty").absolute()


def test_nav_api_serves_the_uncertainty_pictures(seq: Path) -> None:
    from tests.app.conftest import make_env

    env = make_env(seq)
    try:
        c = env.client
        assert c.get("/api/nav/frames/frame_0003/uncertainty.png").status_code == 401
        body = c.get("/api/nav", headers=env.h("annotator")).json()
        unc, tmp = body["uncertainty"], body["temporal"]
        npys = sorted(p.stem for p in (seq / "uncertainty").glob("*.npy"))
        assert [f["stem"] for f in unc["frames"]] == npys
        assert unc["cut_m"] == pytest.approx(0.1) and unc["sigma_max_m"] == pytest.approx(0.2)
        assert unc["depth_max_m"] == pytest.approx(5.0)
        assert tmp["mode"] == "causal" and len(tmp["frames"]) == 20 and tmp["frames"][0]["alone"] is True
        cor = next(m for m in body["maps"] if m["name"] == "corrected")
        assert cor["cells"]["unknown_uncertain"] > 0 and UNCERTAIN_CELLS in cor["files"]
        refit = next(x["stem"] for x in tmp["frames"] if x["refit"])  # its glass is see-through
        f = next(x for x in unc["frames"] if x["stem"] == refit)
        images = {}
        for url in (f["depth"], f["uncertainty"]):
            r = c.get(url, headers=env.h("annotator"))
            assert r.status_code == 200 and r.headers["content-type"] == "image/png"
            bgr = cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR)
            assert bgr.shape == (120, 160, 3)
            images[url] = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        # the colour map: TURBO's top (red) where sigma is 0.5 m (over the 0.2 m top), black where no depth
        sigma = np.load(seq / "uncertainty" / f"{refit}.npy")
        rgb = images[f["uncertainty"]]
        assert (sigma > 0.2).any() and (rgb[sigma > 0.2] == (122, 4, 3)).all()
        assert (rgb[sigma == 0] == 0).all()
        for bad, code in (("/api/nav/frames/frame_0003/secret.png", 422),
                          ("/api/nav/frames/nothere/depth.png", 404),
                          ("/api/nav/frames/..%2F..%2Fx/depth.png", 404)):
            assert c.get(bad, headers=env.h("annotator")).status_code == code, bad
    finally:
        env.client.close()
        env.services.db.dispose()
