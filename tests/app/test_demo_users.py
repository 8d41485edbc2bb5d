"""The demo's users keep their tokens across restarts (app.services.demo_users)."""

from __future__ import annotations

import json
import stat
from pathlib import Path

from app.db import open_database
from app.services import users
from app.services.demo_users import demo_tokens, tokens_path

ROLES = ("annotator", "reviewer", "admin")


def test_tokens_are_made_once_and_reused(tmp_path: Path) -> None:
    db = open_database(f"sqlite:///{tmp_path / 'a.db'}")
    try:
        users.add_user(db, "alice", "annotator")
        first = demo_tokens(db, tmp_path, ROLES)
        assert set(first) == set(ROLES)
        for role, token in first.items():
            who = users.authenticate(db, token)
            assert who is not None and (who.name, who.role) == (f"demo-{role}", role)
        path = tokens_path(tmp_path)
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        stored = json.loads(path.read_text())
        assert set(stored) == {"demo-annotator", "demo-reviewer", "demo-admin"}  # nobody else
        assert demo_tokens(db, tmp_path, ROLES) == first  # a restart: the same links
        assert len(users.list_users(db)) == 4
        # a demo token rotated by hand, a demo user disabled or given another role: fixed
        users.rotate_token(db, "demo-reviewer")
        users.update_user(db, "demo-admin", role="annotator")
        users.update_user(db, "demo-annotator", active=False)
        again = demo_tokens(db, tmp_path, ROLES)
        assert again["reviewer"] != first["reviewer"] and again["admin"] != first["admin"]
        for role, token in again.items():
            who = users.authenticate(db, token)
            assert who is not None and (who.name, who.role) == (f"demo-{role}", role)
        assert demo_tokens(db, tmp_path, ROLES) == again
        # a readable-by-all file is made private again; a broken file means new tokens
        path.chmod(0o644)
        demo_tokens(db, tmp_path, ROLES)
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        path.write_text("{not json")
        fresh = demo_tokens(db, tmp_path, ROLES)
        assert all(fresh[r] != again[r] for r in ROLES)
    finally:
        db.dispose()
