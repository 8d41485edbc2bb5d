"""Atomic writes of dataset files: the mode a plain open() gives (umask respected, not
mkstemp's 0600), staged multi-file writes, removal of temporary files a crash left, and
name checks that do not accept a trailing newline."""

from __future__ import annotations

import errno
import os
import stat
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from glassrecon_core.errors import DatasetError
from glassrecon_core.io import dataset
from glassrecon_core.io.dataset import StagedFiles, WriteFailed


@pytest.fixture
def umask() -> Iterator[object]:
    """Call the yielded function to set the process umask; restored afterwards."""
    old = os.umask(0o022)
    os.umask(old)
    yield os.umask
    os.umask(old)


def _mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


@pytest.mark.parametrize(("mask", "want"), [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_written_files_get_the_mode_open_would_give(
    tmp_path: Path, umask: object, mask: int, want: int
) -> None:
    os.umask(mask)
    with open(tmp_path / "plain.txt", "w") as f:  # the reference
        f.write("x")
    assert _mode(tmp_path / "plain.txt") == want
    dataset.write_json(tmp_path / "a" / "x.json", {"k": 1})
    dataset.write_npy(tmp_path / "a" / "x.npy", np.zeros((2, 2), np.float32))
    dataset.write_depth_png(tmp_path / "a" / "d.png", np.ones((4, 4)), 1000.0)
    with dataset.atomic_write(tmp_path / "a" / "raw.bin") as f:
        f.write(b"raw")
    with StagedFiles() as files:
        files.stage_json(tmp_path / "b" / "s.json", [1])
        files.commit()
    for name in ("a/x.json", "a/x.npy", "a/d.png", "a/raw.bin", "b/s.json"):
        assert _mode(tmp_path / name) == want, name


def test_an_existing_0600_file_gets_the_normal_mode_when_rewritten(
    tmp_path: Path, umask: object
) -> None:
    os.umask(0o022)
    p = tmp_path / "x.json"
    p.write_text("{}")
    p.chmod(0o600)  # written by an older version
    dataset.write_json(p, {"k": 2})
    assert _mode(p) == 0o644


def test_staged_files_leave_the_targets_alone_until_commit(tmp_path: Path) -> None:
    a, b = tmp_path / "ann" / "s.json", tmp_path / "gt" / "s.npy"
    a.parent.mkdir()
    a.write_text("old")
    with StagedFiles() as files:
        files.stage_json(a, {"new": True})
        files.stage_npy(b, np.arange(3, dtype=np.float32))
        assert files.targets == [a, b]
        assert a.read_text() == "old" and not b.exists()
        assert len(list(tmp_path.rglob(".*.tmp"))) == 2
        files.commit()
    assert a.read_text().startswith("{") and np.load(b).tolist() == [0, 1, 2]
    assert not list(tmp_path.rglob(".*.tmp"))


def test_staged_files_not_committed_are_removed(tmp_path: Path) -> None:
    a = tmp_path / "s.json"
    a.write_text("old")
    with pytest.raises(RuntimeError), StagedFiles() as files:
        files.stage_json(a, {"new": True})
        raise RuntimeError("the database refused")
    assert a.read_text() == "old" and not list(tmp_path.glob(".*.tmp"))


def test_a_failed_stage_is_write_failed_naming_the_target(tmp_path: Path) -> None:
    a, b = tmp_path / "s.json", tmp_path / "s.npy"

    def full(_f: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with StagedFiles() as files:
        files.stage_json(a, {"ok": 1})
        with pytest.raises(WriteFailed) as info:
            files.stage(b, full)
        assert info.value.errno == errno.ENOSPC and info.value.path == b
        assert isinstance(info.value, OSError) and str(b) in str(info.value)
        assert files.targets == [a]  # the first one stays staged: the caller decides
    assert not a.exists() and not list(tmp_path.glob(".*"))


def test_a_file_where_a_folder_should_be_is_write_failed(tmp_path: Path) -> None:
    (tmp_path / "annotations").write_text("a file")
    with StagedFiles() as files, pytest.raises(WriteFailed) as info:
        files.stage_json(tmp_path / "annotations" / "s.json", {})
    assert info.value.path == tmp_path / "annotations" / "s.json"
    assert info.value.errno in (errno.EEXIST, errno.ENOTDIR)


def test_a_failed_rename_removes_the_rest_and_names_its_target(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    real = os.replace

    def replace(src: str | Path, dst: str | Path) -> None:
        if Path(dst) == b:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(src))
        real(src, dst)

    files = StagedFiles()
    files.stage_json(a, 1)
    files.stage_json(b, 2)
    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(WriteFailed) as info:
        files.commit()
    assert info.value.path == b and info.value.errno == errno.EROFS
    assert a.read_text() == "1\n" and not b.exists() and not list(tmp_path.glob(".*.tmp"))
    assert files.targets == []


def _touch(p: Path, age_s: float) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(b"partial")
    t = time.time() - age_s
    os.utime(p, (t, t))
    return p


def test_remove_stale_temps_removes_only_old_temporary_files_of_the_project(
    tmp_path: Path,
) -> None:
    old = dataset.TEMP_GRACE_S + 60
    gone = [
        _touch(tmp_path / "annotations" / ".s_0001.json.k2j4_9xa.tmp", old),
        _touch(tmp_path / "evaluation_depths" / "depths_npy" / ".s_0001.npy.abcdefgh.tmp", old),
        _touch(tmp_path / ".glassrecon" / "compare" / "x" / ".a.npy.00000000.tmp", old),
        _touch(tmp_path / "maps" / "m" / ".map.ply.zzzzzzzz.tmp.ply", old),
    ]
    kept = [
        _touch(tmp_path / "annotations" / ".s_0002.json.fresh123.tmp", 5),  # a write in progress
        _touch(tmp_path / "annotations" / "notes.tmp", old),  # not ours
        _touch(tmp_path / "annotations" / ".s.json.tmp", old),  # no random part
        _touch(tmp_path / "annotations" / ".s.json.ABCDEFGH.tmp", old),  # not our alphabet
        _touch(tmp_path / "images" / "s_0001.png", old),
    ]
    (tmp_path / "annotations" / ".d.json.abcdefgh.tmp").mkdir()  # a folder: left alone
    removed = dataset.remove_stale_temps(tmp_path)
    assert removed == sorted(gone)
    assert not any(p.exists() for p in gone) and all(p.exists() for p in kept)
    assert dataset.remove_stale_temps(tmp_path) == []
    # with no grace period the fresh one goes too
    assert dataset.remove_stale_temps(tmp_path, older_than_s=0, now=time.time() + 1) == [kept[0]]


def test_a_crashed_write_leaves_a_file_that_remove_stale_temps_finds(tmp_path: Path) -> None:
    target = tmp_path / "annotations" / "s.json"
    with StagedFiles() as files:
        files.stage_json(target, {})
        (tmp,) = list(target.parent.glob(".*.tmp"))
        files._staged.clear()  # as if the process died here
    assert tmp.exists() and dataset.TEMP_NAME_RE.fullmatch(tmp.name)
    assert dataset.remove_stale_temps(tmp_path, older_than_s=0, now=time.time() + 1) == [tmp]


@pytest.mark.parametrize("name", ["x\n", "synth_0000\n", "a\nb", "x\r", " x"])
def test_names_with_a_newline_are_rejected(name: str) -> None:
    with pytest.raises(DatasetError):
        dataset.validate_stem(name)
    with pytest.raises(DatasetError):
        dataset.validate_prior_name(name)
    with pytest.raises(DatasetError):
        dataset.sample_paths("/nowhere", name)


def test_list_stems_skips_a_file_named_with_a_newline(tmp_path: Path) -> None:
    (tmp_path / "images").mkdir()
    (tmp_path / "images" / "a.png").write_bytes(b"")
    (tmp_path / "images" / "a\n.png").write_bytes(b"")
    assert dataset.list_stems(tmp_path) == ["a"]
