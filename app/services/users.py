"""Users, roles and API tokens.

A token is ``grt_`` + 43 URL-safe characters (256 random bits). Only its SHA-256 is stored;
the token is shown once, when it is made (``users add`` / ``users token``, or the admin API).
"""

from __future__ import annotations

import hashlib
import re
import secrets
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.exc import IntegrityError

from app.db import Database
from app.errors import Conflict, InvalidInput, NotFound
from app.models import ROLES, User, utcnow
from app.services import audit

__all__ = [
    "TOKEN_PREFIX",
    "UserInfo",
    "add_user",
    "authenticate",
    "get_user",
    "hash_token",
    "list_users",
    "new_token",
    "rotate_token",
    "update_user",
    "validate_name",
    "validate_role",
]

TOKEN_PREFIX = "grt_"
_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._@-]{0,63}")  # fullmatch: no trailing "\n"


@dataclass(frozen=True)
class UserInfo:
    """A user as the app sees it (never the token)."""

    id: int
    name: str
    role: str
    active: bool

    @classmethod
    def of(cls, user: User) -> UserInfo:
        return cls(id=user.id, name=user.name, role=user.role, active=user.active)

    def to_json(self) -> dict[str, Any]:
        return {"id": self.id, "name": self.name, "role": self.role, "active": self.active}


def new_token() -> str:
    """A fresh random API token."""
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def hash_token(token: str) -> str:
    """SHA-256 hex of a token (what the users table stores)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def validate_name(name: str) -> str:
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        raise InvalidInput(
            "name", f"invalid user name {name!r}: 1-64 letters, digits, '.', '_', '-', '@'"
        )
    return name


def validate_role(role: str) -> str:
    if role not in ROLES:
        raise InvalidInput("role", f"unknown role {role!r}: use one of {', '.join(ROLES)}")
    return role


def _actor_fields(actor: UserInfo | None) -> dict[str, Any]:
    if actor is None:
        return {"user_name": "(cli)"}
    return {"user_id": actor.id, "user_name": actor.name}


def add_user(
    db: Database, name: str, role: str, *, actor: UserInfo | None = None
) -> tuple[UserInfo, str]:
    """Create a user; returns it and its token (the only time the token is seen)."""
    validate_name(name)
    validate_role(role)
    token = new_token()
    try:
        with db.write() as s:
            if s.scalar(sa.select(User.id).where(User.name == name)) is not None:
                raise Conflict(f"user {name!r} already exists", name=name)
            user = User(name=name, role=role, token_hash=hash_token(token))
            s.add(user)
            s.flush()
            audit.record(s, action="user.add", target=name, after={"role": role},
                         **_actor_fields(actor))
            info = UserInfo.of(user)
    except IntegrityError:
        raise Conflict(f"user {name!r} already exists", name=name) from None
    return info, token


def _get(s: sa.orm.Session, name: str) -> User:
    user = s.scalar(sa.select(User).where(User.name == name))
    if user is None:
        raise NotFound(f"no user named {name!r}")
    return user


def get_user(db: Database, name: str) -> UserInfo:
    with db.read() as s:
        return UserInfo.of(_get(s, name))


def rotate_token(db: Database, name: str, *, actor: UserInfo | None = None) -> tuple[UserInfo, str]:
    """Give user ``name`` a new token (the old one stops working); returns it once."""
    token = new_token()
    with db.write() as s:
        user = _get(s, name)
        user.token_hash = hash_token(token)
        user.token_created_at = utcnow()
        audit.record(s, action="user.token", target=name, **_actor_fields(actor))
        return UserInfo.of(user), token


def _active_admins(s: sa.orm.Session) -> int:
    return int(
        s.scalar(
            sa.select(sa.func.count(User.id)).where(User.role == "admin", User.active.is_(True))
        )
        or 0
    )


def update_user(
    db: Database,
    name: str,
    *,
    role: str | None = None,
    active: bool | None = None,
    actor: UserInfo | None = None,
) -> UserInfo:
    """Change a user's role and/or enable/disable them. Refuses to leave no active admin
    when the change is made through the app (``actor`` given)."""
    if role is not None:
        validate_role(role)
    with db.write() as s:
        user = _get(s, name)
        before = {"role": user.role, "active": user.active}
        if role is not None:
            user.role = role
        if active is not None:
            user.active = active
        s.flush()
        if actor is not None and before["role"] == "admin" and _active_admins(s) == 0:
            raise Conflict("this change would leave no active admin")
        audit.record(s, action="user.update", target=name, before=before,
                     after={"role": user.role, "active": user.active}, **_actor_fields(actor))
        return UserInfo.of(user)


def list_users(db: Database) -> list[UserInfo]:
    with db.read() as s:
        return [UserInfo.of(u) for u in s.scalars(sa.select(User).order_by(User.name))]


def authenticate(db: Database, token: str) -> UserInfo | None:
    """The active user holding ``token``, or None."""
    if not token or len(token) > 256:
        return None
    with db.read() as s:
        user = s.scalar(sa.select(User).where(User.token_hash == hash_token(token)))
        if user is None or not user.active:
            return None
        return UserInfo.of(user)
