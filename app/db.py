"""Database connection: SQLAlchemy 2 engine, sessions, and migrations on open.

SQLite (the default, ``DATASET/.glassrecon/annotations.db``) runs in WAL mode with
``synchronous=FULL`` (a commit is on disk before the request is answered), foreign keys on
and a busy timeout; write transactions start with ``BEGIN IMMEDIATE`` so that two writers
queue instead of failing. PostgreSQL is used by URL (``postgresql+psycopg://...``).

Opening a database runs the alembic migrations up to the newest schema version.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import ArgumentError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from glassrecon_core.errors import GlassReconError

__all__ = ["Database", "DatabaseError", "make_engine", "migrate", "open_database", "sqlite_file"]

MIGRATIONS_DIR = Path(__file__).resolve().parent / "migrations"
_SQLITE_BUSY_MS = 30_000


class DatabaseError(GlassReconError):
    """The database cannot be opened, reached or migrated."""


def _parse(url: str) -> sa.engine.URL:
    try:
        return sa.engine.make_url(url)
    except ArgumentError as exc:
        raise DatabaseError(f"invalid database URL: {exc}") from None


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite ``url`` (None for another backend). DatabaseError for an
    invalid URL, and for an in-memory SQLite database, which would lose everything."""
    parsed = _parse(url)
    if parsed.get_backend_name() != "sqlite":
        return None
    if parsed.database in (None, "", ":memory:"):
        raise DatabaseError(f"{url}: an in-memory SQLite database would lose every user, "
                            "annotation and review when the process ends; give a file "
                            "(sqlite:////path/to/glassrecon.db)")
    return Path(str(parsed.database))


def make_engine(url: str, *, pool_size: int = 10) -> Engine:
    """An engine for ``url`` with this project's settings (see the module docstring)."""
    path = sqlite_file(url)  # checks the URL
    parsed = _parse(url)
    backend = parsed.get_backend_name()
    if path is not None:  # SQLite
        path.parent.mkdir(parents=True, exist_ok=True)
        engine = sa.create_engine(
            parsed,
            connect_args={"check_same_thread": False, "timeout": _SQLITE_BUSY_MS / 1000},
            pool_size=pool_size,
            max_overflow=20,
        )
        _configure_sqlite(engine)
        return engine
    if backend == "postgresql":
        try:
            return sa.create_engine(
                parsed, pool_size=pool_size, max_overflow=20, pool_pre_ping=True
            )
        except ModuleNotFoundError as exc:  # pragma: no cover - psycopg missing
            raise DatabaseError(
                f"PostgreSQL needs the psycopg driver: pip install 'psycopg[binary]' ({exc})"
            ) from None
    raise DatabaseError(f"unsupported database backend {backend!r}: use sqlite or postgresql")


def _configure_sqlite(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn: Any, _record: Any) -> None:
        dbapi_conn.isolation_level = None  # we issue BEGIN ourselves (below)
        cur = dbapi_conn.cursor()
        cur.execute(f"PRAGMA busy_timeout = {_SQLITE_BUSY_MS}")
        cur.execute("PRAGMA journal_mode = WAL")
        cur.execute("PRAGMA synchronous = FULL")
        cur.execute("PRAGMA foreign_keys = ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: sa.Connection) -> None:
        write = conn.get_execution_options().get("glassrecon_write", False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")


def _alembic_config(connection: sa.Connection) -> Any:
    from alembic.config import Config

    # alembic chats at INFO about every plugin and step; only its warnings matter here
    logging.getLogger("alembic").setLevel(logging.WARNING)

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.attributes["connection"] = connection
    return cfg


def migrate(engine: Engine, *, revision: str = "head") -> None:
    """Upgrade the schema of ``engine``'s database to ``revision`` (alembic)."""
    from alembic import command

    try:
        with engine.execution_options(glassrecon_write=True).begin() as conn:
            if conn.dialect.name == "postgresql":  # one migrator at a time
                conn.exec_driver_sql("SELECT pg_advisory_xact_lock(474101)")
            command.upgrade(_alembic_config(conn), revision)
    except OperationalError as exc:
        raise DatabaseError(f"cannot migrate the database: {exc.orig}") from None


def downgrade(engine: Engine, *, revision: str = "base") -> None:
    """Downgrade the schema (tests and maintenance only)."""
    from alembic import command

    with engine.begin() as conn:
        command.downgrade(_alembic_config(conn), revision)


def current_revision(engine: Engine) -> str | None:
    """The schema revision stored in the database, or None when it has no schema."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


class Database:
    """An engine and its sessions. ``read()`` and ``write()`` are context managers that
    yield a Session inside one transaction (committed on success, rolled back on error)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._read = sessionmaker(engine, expire_on_commit=False)
        self._write = sessionmaker(
            engine.execution_options(glassrecon_write=True), expire_on_commit=False
        )

    @property
    def url(self) -> str:
        return self.engine.url.render_as_string(hide_password=True)

    @property
    def is_sqlite(self) -> bool:
        return self.engine.dialect.name == "sqlite"

    @contextmanager
    def read(self) -> Iterator[Session]:
        with self._read() as session, session.begin():
            yield session

    @contextmanager
    def write(self) -> Iterator[Session]:
        with self._write() as session, session.begin():
            yield session

    def integrity_check(self) -> str:
        """SQLite ``PRAGMA integrity_check`` ("ok" when healthy); "ok" on other backends."""
        if not self.is_sqlite:
            return "ok"
        with self.engine.connect() as conn:
            rows = conn.exec_driver_sql("PRAGMA integrity_check").fetchall()
        return "; ".join(str(r[0]) for r in rows)

    def dispose(self) -> None:
        self.engine.dispose()


def open_database(url: str, *, upgrade: bool = True) -> Database:
    """Connect to ``url`` and (by default) migrate it to the newest schema."""
    engine = make_engine(url)
    try:
        with engine.connect():
            pass
    except OperationalError as exc:
        engine.dispose()
        raise DatabaseError(
            f"cannot open database {engine.url.render_as_string(hide_password=True)}: "
            f"{str(exc.orig).strip().splitlines()[0] if exc.orig else exc}"
        ) from None
    if upgrade:
        migrate(engine)
    return Database(engine)
