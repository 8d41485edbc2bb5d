"""GET /api/export (zip) and ``glassrecon export`` (folder): accepted samples, design layout."""

from __future__ import annotations

import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from glassrecon_core.annotation import load_annotation
from glassrecon_core.io.dataset import load_sample

from .conftest import STEMS, Env


def _accept(env: Env, stem: str) -> None:
    r = env.client.post(f"/api/samples/{stem}/review", json={"decision": "accept"},
                        headers=env.h("reviewer"))
    assert r.status_code == 200


def test_export_zip_holds_only_accepted_samples(env: Env) -> None:
    _accept(env, STEMS[0])
    _accept(env, STEMS[2])
    r = env.client.get("/api/export", headers=env.h("annotator"))
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert r.headers["x-sample-count"] == "2" and "attachment" in r.headers["content-disposition"]
    zf = zipfile.ZipFile(io.BytesIO(r.content))
    names = set(zf.namelist())
    for stem in (STEMS[0], STEMS[2]):
        for rel in (f"images/{stem}.png", f"sensor_depths/{stem}.png", f"masks/{stem}.png",
                    f"intrinsics/{stem}.json", f"annotations/{stem}.json",
                    f"evaluation_depths/depths_npy/{stem}.npy"):
            assert rel in names, rel
    assert not any(STEMS[1] in n for n in names)
    assert not any(n.startswith("priors/") for n in names)
    manifest = json.loads(zf.read("export.json"))
    assert [s["stem"] for s in manifest["samples"]] == [STEMS[0], STEMS[2]]
    assert manifest["samples"][0]["accepted_by"] == "reviewer"
    with_priors = zipfile.ZipFile(io.BytesIO(
        env.client.get("/api/export?priors=true", headers=env.h("admin")).content))
    assert f"priors/synthetic-depth/{STEMS[0]}.npy" in with_priors.namelist()
    assert "priors/synthetic-depth/prior.json" in with_priors.namelist()
    r = env.client.get("/api/export?status=labeled", headers=env.h("admin"))
    assert r.headers["x-sample-count"] == "1"
    assert env.client.get("/api/export?status=nope", headers=env.h("admin")).status_code == 422


def test_cli_export_writes_a_loadable_dataset(env: Env, tmp_path: Path) -> None:
    _accept(env, STEMS[1])
    out = tmp_path / "out"
    assert main(["export", str(env.root), str(out)]) == 0
    sample = load_sample(out, STEMS[1])
    orig = load_sample(env.root, STEMS[1])
    assert np.array_equal(sample.depth_m, orig.depth_m) and sample.gt_depth_m is not None
    ann = load_annotation(out / "annotations" / f"{STEMS[1]}.json")
    assert len(ann.instances) == len(orig.annotation.instances if orig.annotation else [])
    assert sorted(p.stem for p in (out / "images").iterdir()) == [STEMS[1]]
    assert json.loads((out / "export.json").read_text())["samples"][0]["stem"] == STEMS[1]


def test_export_of_a_dataset_folder_named_in_any_script(tmp_path: Path, synth_template: Path) -> None:
    import shutil

    from .conftest import make_env

    root = tmp_path / "数据集"
    shutil.copytree(synth_template, root)
    env = make_env(root)
    try:
        r = env.client.get("/api/export?status=labeled", headers=env.h("annotator"))
        assert r.status_code == 200
        cd = r.headers["content-disposition"]
        assert cd.startswith('attachment; filename="') and "filename*=UTF-8''%E6%95%B0" in cd
    finally:
        env.client.close()
        env.services.db.dispose()


def test_cli_export_never_mixes_into_a_folder_with_files(
    env: Env, tmp_path: Path, synth_template: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """OUT with files (another dataset, an earlier export) is refused unless --overwrite:
    it would get this export's files mixed with its own; nothing accepted is said."""
    other = tmp_path / "other dataset"
    shutil.copytree(synth_template, other)
    before = sorted(p.relative_to(other) for p in other.rglob("*"))
    assert main(["export", str(env.root), str(other)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("glassrecon export: error: OUT is not empty")
    assert "--overwrite" in err[0]
    assert sorted(p.relative_to(other) for p in other.rglob("*")) == before  # untouched

    out = tmp_path / "out"
    assert main(["export", str(env.root), str(out)]) == 0
    assert "no sample has status accepted" in capsys.readouterr().err
    _accept(env, STEMS[1])
    assert main(["export", str(env.root), str(out)]) == 2
    assert "OUT is not empty" in capsys.readouterr().err
    assert main(["export", str(env.root), str(out), "--overwrite"]) == 0
    assert capsys.readouterr().err == ""
    assert json.loads((out / "export.json").read_text())["samples"][0]["stem"] == STEMS[1]
