"""End-to-end: ``glassrecon synth-seq``, ``correct``, ``map``, ``plan``, and the nav routes."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.cli import main
from glassrecon_core.io.dataset import list_stems, load_sample, read_depth_png
from glassrecon_core.nav.mapping import FREE, OCCUPIED, OccupancyGrid, load_occupancy_map, write_occupancy_map
from glassrecon_core.synthetic.lobby import load_layout
from tests.optional import import_or_skip

import_or_skip("open3d")
import_or_skip("skimage")


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """A 20-frame sequence through the whole pipeline (made once); the printed outputs."""
    seq = tmp_path_factory.mktemp("nav") / "seq"
    out: dict[str, str] = {}
    assert main(["synth-seq", str(seq), "--frames", "20", "--seed", "2"]) == 0
    assert main(["correct", str(seq), "--prior", "synthetic-depth"]) == 0
    for depth in ("raw", "corrected"):
        assert main(["map", str(seq), "--depth", depth, "--voxel", "0.04"]) == 0
    rc = main(["plan", str(seq / "nav/raw/map.yaml"), str(seq / "nav/corrected/map.yaml"),
               "--scene", str(seq / "nav_scene.json"), "--compare", str(seq / "nav/compare.png")])
    out["plan_rc"] = str(rc)
    return seq, out


def test_pipeline_files(pipeline: tuple[Path, dict[str, str]]) -> None:
    seq, out = pipeline
    assert out["plan_rc"] == "0"
    stems = list_stems(seq)
    assert len(stems) == 20 and (seq / "groundtruth.txt").exists() and (seq / "rgb.txt").exists()
    # corrected depth: uint16 PNG per frame in the frame's own units
    for stem in stems[::7]:
        p = seq / "corrected_depths" / f"{stem}.png"
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        assert img is not None and img.dtype == np.uint16 and img.shape == (120, 160)
        s = load_sample(seq, stem)
        d = read_depth_png(p, s.depth_scale)
        ok = (s.mask == 0) & (s.depth_m > 0) & (d > 0)
        assert abs(float(np.median(d[ok] / s.depth_m[ok])) - 1) < 0.05
    for depth in ("raw", "corrected"):
        md = seq / "nav" / depth
        for f in ("map.pgm", "map.yaml", "map.png", "mesh.ply", "cloud.ply", "map_info.json",
                  "path.png", "path.json", "path.csv"):
            assert (md / f).is_file(), f"{depth}/{f}"
        grid = load_occupancy_map(md / "map.yaml")
        info = json.loads((md / "map_info.json").read_text())
        assert info["size"] == [grid.shape[1], grid.shape[0]] and info["depth"] == depth
        assert list(grid.origin) == pytest.approx(info["origin"])
        csv = (md / "path.csv").read_text().splitlines()
        assert csv[0] == "x,y" and len(csv) >= 3
    raw = json.loads((seq / "nav/raw/path.json").read_text())
    cor = json.loads((seq / "nav/corrected/path.json").read_text())
    lay = load_layout(seq)
    direct = float(np.hypot(*np.subtract(lay.goal_xy, lay.start_xy)))
    assert raw["found"] and cor["found"]
    assert raw["length_m"] < direct + 0.3 < cor["length_m"] - 2.0  # through the glass vs around it
    # the corrected path passes through the opening, between its posts
    x0, x1 = lay.openings[0].polygon_xy[:, 0].min(), lay.openings[0].polygon_xy[:, 0].max()
    wp = np.array(cor["waypoints_xy"], dtype=np.float64)
    k = int(np.argmax(wp[:, 1] > lay.wall_y))  # first waypoint north of the wall
    a, b = wp[k - 1], wp[k]
    crossing = float(a[0] + (b[0] - a[0]) * (lay.wall_y - a[1]) / (b[1] - a[1]))
    assert x0 + 0.15 < crossing < x1 - 0.15
    cmp_img = cv2.imread(str(seq / "nav/compare.png"))
    assert cmp_img is not None and cmp_img.shape[1] > grid.shape[1] * 4 + 12


def test_cli_messages_and_errors(pipeline: tuple[Path, dict[str, str]], tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    seq, _ = pipeline
    yml = seq / "nav/raw/map.yaml"
    assert main(["plan", str(yml), "--start", "1.5", "1.5", "--goal", "1.5", "6.0", "--radius", "0.2",
                 "--out", str(tmp_path / "p.png")]) == 0
    text = capsys.readouterr().out
    assert "raw: path" in text and "m (" in text and (tmp_path / "p.json").exists()
    assert main(["plan", str(yml), "--start", "-50", "0", "--goal", "1", "1"]) == 2
    assert "start (-50.000, 0.000) is outside the map" in capsys.readouterr().err
    assert main(["plan", str(yml), str(yml), "--start", "1", "1", "--goal", "1", "2", "--out", "x.png"]) == 2
    assert "--out names one path PNG" in capsys.readouterr().err
    # a closed wall: exit code 1, "no path", files still written
    data = np.full((40, 40), FREE, dtype=np.int8)
    data[20, :] = OCCUPIED
    _, wall = write_occupancy_map(OccupancyGrid(data=data, resolution_m=0.1), tmp_path / "wall" / "map.yaml")
    assert main(["plan", str(wall), "--start", "1", "1", "--goal", "1", "3.5"]) == 1
    assert "wall: no path (start and goal are not connected)" in capsys.readouterr().out
    assert json.loads((tmp_path / "wall" / "path.json").read_text())["found"] is False
    assert main(["plan", str(wall), "--start", "1", "1.75", "--goal", "1", "3.5"]) == 2
    assert "start (1.000, 1.750) is less than 0.2 m from an obstacle" in capsys.readouterr().err
    assert main(["correct", str(seq), "--prior", "nope"]) == 2
    assert "prior 'nope' not found" in capsys.readouterr().err
    assert main(["synth-seq", str(seq), "--frames", "2", "--seed", "0"]) == 2
    assert "not empty" in capsys.readouterr().err
    empty = tmp_path / "empty"
    (empty / "images").mkdir(parents=True)
    cv2.imwrite(str(empty / "images" / "a.png"), np.zeros((8, 8, 3), np.uint8))
    assert main(["map", str(empty)]) == 2
    assert "no frame has a pose" in capsys.readouterr().err


def test_nav_routes(pipeline: tuple[Path, dict[str, str]]) -> None:
    from tests.app.conftest import make_env

    seq, _ = pipeline
    env = make_env(seq)
    try:
        c = env.client
        assert c.get("/api/nav").status_code == 401
        r = c.get("/api/nav", headers=env.h("annotator"))
        assert r.status_code == 200
        body = r.json()
        assert body["sequence"] == "seq" and body["compare"] == "/api/nav/compare.png"
        names = [m["name"] for m in body["maps"]]
        assert names == ["raw", "corrected"]
        raw, cor = body["maps"]
        assert raw["plan"]["found"] and cor["plan"]["length_m"] > raw["plan"]["length_m"]
        assert raw["image"] == "/api/nav/raw/path.png" and "mesh.ply" in raw["files"]
        img = c.get(raw["image"], headers=env.h("annotator"))
        assert img.status_code == 200 and img.headers["content-type"] == "image/png"
        assert img.content[:8] == b"\x89PNG\r\n\x1a\n"
        y = c.get("/api/nav/corrected/map.yaml", headers=env.h("reviewer"))
        assert y.status_code == 200 and "mode: trinary" in y.text
        assert c.get("/api/nav/compare.png", headers=env.h("admin")).status_code == 200
        for bad in ("/api/nav/raw/secret.txt", "/api/nav/nothere/map.png",
                    "/api/nav/..%2F..%2Fimages/map.png"):
            assert c.get(bad, headers=env.h("annotator")).status_code in (404, 422), bad
        page = c.get("/nav", headers=env.h("annotator"))
        assert page.status_code == 200 and "/static/js/nav.js" in page.text
    finally:
        env.client.close()
        env.services.db.dispose()


def test_correct_states_the_request(pipeline: tuple[Path, dict[str, str]], tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    seq, _ = pipeline
    out = tmp_path / "corr"
    assert main(["correct", str(seq), "--prior", "synthetic-depth", "--method", "robust", "--seed", "4",
                 "--use-mask", "--option", "iterations=6", "--out", str(out)]) == 0
    assert "seed 4, glass mask used" in capsys.readouterr().out
    info = json.loads((out / "correction.json").read_text())
    assert info["request"] == {"method": "robust", "space": "depth", "seed": 4, "use_mask": True,
                               "options": {"iterations": 6}}
    assert main(["correct", str(seq), "--prior", "synthetic-depth", "--option", "bogus=1",
                 "--out", str(out)]) == 2
    assert "options.bogus" in capsys.readouterr().err
