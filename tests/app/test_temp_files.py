"""Temporary files a crash left behind are removed at server start and by the commands
that write (only the project's own ``.NAME.RANDOM.tmp`` files, older than the grace
period), and the files a save writes get the mode a plain open() gives."""

from __future__ import annotations

import logging
import os
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.cli import main
from glassrecon_core.io import dataset

from .conftest import STEMS, Env, instances_of

OLD = dataset.TEMP_GRACE_S + 120


def _touch(p: Path, age_s: float) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(b"half a file")
    t = time.time() - age_s
    os.utime(p, (t, t))
    return p


def _leftovers(root: Path) -> tuple[list[Path], list[Path]]:
    stale = [
        _touch(root / "annotations" / f".{STEMS[0]}.json.a1b2c3d4.tmp", OLD),
        _touch(root / dataset.GT_DIR / f".{STEMS[0]}.npy.zz_zz_zz.tmp", OLD),
        _touch(root / dataset.COMPLETED_DIR / f".{STEMS[1]}.npy.q1w2e3r4.tmp", OLD),
        _touch(root / "priors" / "p" / f".{STEMS[1]}.npy.00000000.tmp", OLD),
        _touch(root / ".glassrecon" / "compare" / ".x.json.abcdefgh.tmp", OLD),
    ]
    kept = [
        _touch(root / "annotations" / f".{STEMS[1]}.json.inflight.tmp", 1.0),
        _touch(root / "annotations" / "my notes.tmp", OLD),
        _touch(root / "annotations" / ".hidden", OLD),
    ]
    return stale, kept


def test_server_start_removes_stale_temporary_files_and_logs_them(
    dataset_dir: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from app.main import create_app

    stale, kept = _leftovers(dataset_dir)
    with caplog.at_level(logging.WARNING, logger="glassrecon.app"):
        app = create_app(dataset=dataset_dir, reindex_interval_s=0)
    app.state.services.db.dispose()
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)
    logged = "\n".join(r.getMessage() for r in caplog.records)
    for p in stale:
        assert p.relative_to(dataset_dir).as_posix() in logged
    assert "inflight" not in logged


def test_groundtruth_removes_stale_temporary_files(
    dataset_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stale, kept = _leftovers(dataset_dir)
    assert main(["groundtruth", str(dataset_dir)]) == 0
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)
    err = capsys.readouterr().err
    assert all(str(p) in err for p in stale)


def test_export_removes_stale_temporary_files_of_its_output(env: Env, tmp_path: Path) -> None:
    out = tmp_path / "out"
    left = _touch(out / "annotations" / ".s.json.abcd1234.tmp", OLD)
    assert main(["export", str(env.root), str(out)]) == 0
    assert not left.exists()


@pytest.fixture
def umask() -> Iterator[None]:
    old = os.umask(0o022)
    yield
    os.umask(old)


@pytest.mark.parametrize(("mask", "want"), [(0o022, 0o644), (0o027, 0o640)])
def test_files_a_save_writes_are_not_0600(env: Env, umask: None, mask: int, want: int) -> None:
    os.umask(mask)
    stem = STEMS[0]
    ann = f"/api/samples/{stem}/annotation"
    items = instances_of(env.client.get(ann, headers=env.h("annotator")).json())
    r = env.client.put(ann, json={"version": 1, "instances": items}, headers=env.h("annotator"))
    assert r.status_code == 200, r.text
    paths = dataset.sample_paths(env.root, stem)
    for p in (paths.annotation, paths.gt, paths.completed):
        assert stat.S_IMODE(p.stat().st_mode) == want, p
