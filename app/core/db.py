"""The database: engine, sessions and migrations.

SQLite (the default, embedded) runs in WAL mode with foreign keys on and a busy
timeout, so the server, the recorder and CLI commands can share one file. The schema
is Alembic's (`app/migrations`): `upgrade_database` brings any database to the
newest revision, and the server and every command call it on start.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import InvalidRequestError
from sqlalchemy.orm.exc import StaleDataError
from sqlmodel import Session, SQLModel, create_engine

from app.core.config import Settings

SQLITE_BUSY_TIMEOUT_MS = 10_000
Row = TypeVar("Row", bound=SQLModel)


def _ensure_sqlite_folder(database_url: str) -> None:
    if database_url.startswith("sqlite"):
        path = database_url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)


def make_engine(database_url: str) -> Engine:
    """An engine for `database_url`; SQLite gets WAL, foreign keys and a busy timeout."""
    _ensure_sqlite_folder(database_url)
    if database_url.startswith("sqlite"):
        engine = create_engine(
            database_url, connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_MS / 1000}
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
            cursor.execute("PRAGMA synchronous=NORMAL")  # durable in WAL mode at commit boundaries
            cursor.close()

        return engine
    return create_engine(database_url, pool_pre_ping=True)


def alembic_config(database_url: str) -> Any:
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(resources.files("app") / "migrations"))
    config.set_main_option("sqlalchemy.url", database_url.replace("%", "%%"))
    return config


def upgrade_database(database_url: str, revision: str = "head") -> None:
    """Migrate the database at `database_url` to `revision` (the newest by default)."""
    from alembic import command

    _ensure_sqlite_folder(database_url)
    command.upgrade(alembic_config(database_url), revision)


class Database:
    """The engine of one database, upgraded on first use, and its sessions."""

    def __init__(self, settings: Settings, upgrade: bool = True) -> None:
        assert settings.database_url is not None
        self.settings = settings
        self.url = settings.database_url
        if upgrade:
            upgrade_database(self.url)
        self.engine = make_engine(self.url)

    @contextmanager
    def session(self) -> Iterator[Session]:
        with Session(self.engine, expire_on_commit=False) as session:
            yield session

    def update(self, model: type[Row], row_id: int, fields: dict[str, Any]) -> Row | None:
        """Set `fields` on one row and return it; None when there is no such row, or it was
        deleted by another session while this one changed it."""
        with self.session() as session:
            row = session.get(model, row_id)
            if row is None:
                return None
            for name, value in fields.items():
                setattr(row, name, value)
            session.add(row)
            try:
                session.commit()
                session.refresh(row)
            except (StaleDataError, InvalidRequestError):
                return None
            return row

    def dispose(self) -> None:
        self.engine.dispose()
