"""The demo's users and their tokens, kept across restarts (``glassrecon demo``).

Every user's token is stored only hashed in the database, so a token cannot be shown
again. The demo prints ready-to-click sign-in links, which must keep working when the
demo restarts, so it keeps the plain tokens of its own users, and of nobody else, in
``DATASET/.glassrecon/demo-tokens.json`` ({user name: token}), readable by the owner only
(mode 0600), next to the dataset's database. On each start a stored token is used again
when it still signs its user in (same name, same role); otherwise the user is created, or
enabled and given the role and a new token, and the file is rewritten.

Why a file and not a table: the database keeps its rule "tokens only hashed" for every
user (it may be a PostgreSQL server shared with real annotators, with backups elsewhere),
no schema migration is needed, and removing the file (or ``glassrecon users token
demo-admin``) is enough to retire the demo's links.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from app.db import Database
from app.services import users

__all__ = ["DEMO_TOKENS_FILE", "demo_tokens", "demo_user_name", "tokens_path"]

#: The file, under ``DATASET/.glassrecon/``, holding the demo users' plain tokens.
DEMO_TOKENS_FILE = "demo-tokens.json"


def demo_user_name(role: str) -> str:
    """The demo user of ``role``: ``demo-<role>``."""
    return f"demo-{role}"


def tokens_path(dataset: str | Path) -> Path:
    """``DATASET/.glassrecon/demo-tokens.json``."""
    return Path(dataset) / ".glassrecon" / DEMO_TOKENS_FILE


def _read(path: Path) -> dict[str, str]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): v for k, v in data.items() if isinstance(v, str)}


def _write_private(path: Path, data: dict[str, str]) -> None:
    """Write ``data`` as JSON, atomically, readable and writable by the owner only."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(data, f, indent=1, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o600)  # an old temp file keeps its mode through O_TRUNC
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def demo_tokens(db: Database, dataset: str | Path, roles: Sequence[str]) -> dict[str, str]:
    """{role: token} of the demo users ``demo-<role>``: the stored tokens while they still
    sign their users in, else new ones (users created, enabled or given their role as
    needed), stored in :func:`tokens_path` (mode 0600) for the next start."""
    path = tokens_path(dataset)
    stored = _read(path)
    existing = {u.name: u for u in users.list_users(db)}
    out: dict[str, str] = {}
    changed = False
    for role in roles:
        name = demo_user_name(role)
        token = stored.get(name)
        who = users.authenticate(db, token) if token else None
        if token is not None and who is not None and who.name == name and who.role == role:
            out[role] = token
            continue
        if name in existing:
            u = existing[name]
            if u.role != role or not u.active:
                users.update_user(db, name, role=role, active=True)
            _, out[role] = users.rotate_token(db, name)
        else:
            _, out[role] = users.add_user(db, name, role)
        stored[name] = out[role]
        changed = True
    if changed or (path.exists() and path.stat().st_mode & 0o077):
        _write_private(path, {k: v for k, v in stored.items()
                              if k in {demo_user_name(r) for r in roles}})
    return out
