"""``glassrecon users ...`` on SQLite (by --dataset) and PostgreSQL (by --db)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from app.cli import main
from app.db import open_database
from app.services.users import authenticate
from app.settings import default_db_url


def test_users_add_prints_the_token_alone_on_the_last_line(dataset_dir: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "app", "users", "add", "ann", "--role", "annotator",
         "--dataset", str(dataset_dir)],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 0, r.stderr
    token = r.stdout.splitlines()[-1]
    assert token.startswith("grt_") and token == token.strip() and " " not in token
    assert (dataset_dir / ".glassrecon" / "annotations.db").is_file()
    db = open_database(default_db_url(dataset_dir))
    user = authenticate(db, token)
    assert user is not None and user.name == "ann" and user.role == "annotator"
    db.dispose()


def test_users_commands(db_url: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["users", "add", "rev", "--role", "reviewer", "--db", db_url]) == 0
    first = capsys.readouterr().out.splitlines()[-1]
    assert main(["users", "add", "boss", "--role", "admin", "--db", db_url]) == 0
    capsys.readouterr()
    assert main(["users", "list", "--db", db_url]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert listing == ["boss\tadmin\tactive", "rev\treviewer\tactive"]
    assert main(["users", "add", "rev", "--role", "admin", "--db", db_url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["glassrecon users: error: user 'rev' already exists"]
    assert main(["users", "token", "rev", "--db", db_url]) == 0
    second = capsys.readouterr().out.splitlines()[-1]
    db = open_database(db_url)
    assert authenticate(db, first) is None and authenticate(db, second) is not None
    assert main(["users", "disable", "rev", "--db", db_url]) == 0
    assert authenticate(db, second) is None
    assert main(["users", "enable", "rev", "--db", db_url]) == 0
    assert authenticate(db, second) is not None
    db.dispose()
    assert main(["users", "token", "ghost", "--db", db_url]) == 2


def test_users_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["users", "list", "--dataset", str(tmp_path / "nope")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["users", "list", "--db", "mysql://x/y"]) == 2
    assert "unsupported" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["users", "add", "x", "--role", "king", "--db", "sqlite://"])
    with pytest.raises(SystemExit):
        main(["users", "add", "x", "--role", "admin"])  # neither --dataset nor --db


def test_serve_rejects_a_non_dataset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", str(tmp_path)]) == 2
    assert "no images/ folder" in capsys.readouterr().err


def test_users_on_a_database_that_is_not_there(tmp_path: Path, dataset_dir: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """A mistyped --db (or a dataset never served) is named, not made into an empty database
    that lists nobody; only ``users add`` creates one. An in-memory URL is refused (it would
    end with the command), in one line."""
    typo = tmp_path / "typo" / "annotations.db"
    for argv in (["list"], ["token", "ann"], ["disable", "ann"], ["enable", "ann"]):
        assert main(["users", *argv, "--db", f"sqlite:///{typo}"]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("glassrecon users: error: no database at ") and str(typo) in err
        assert not typo.parent.exists()
    assert main(["users", "list", "--dataset", str(dataset_dir)]) == 2
    assert "no database at" in capsys.readouterr().err
    assert not (dataset_dir / ".glassrecon").exists()
    for url in ("sqlite://", "sqlite:///:memory:"):
        assert main(["users", "list", "--db", url]) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and "in-memory" in lines[0], lines
    assert main(["users", "add", "ann", "--role", "annotator", "--db", f"sqlite:///{typo}"]) == 0
    assert typo.is_file()
    capsys.readouterr()
    assert main(["users", "disable", "ann", "--db", f"sqlite:///{typo}"]) == 0
