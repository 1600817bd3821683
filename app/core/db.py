"""The database: engine, sessions and migrations.

SQLite (the default, embedded) runs in WAL mode with foreign keys on and a busy
timeout, so the server, the recorder and CLI commands can share one file. PostgreSQL
(`postgresql+psycopg://...`) is the choice when a team outgrows one machine: pooled
connections are pinged before use, so a server restart costs the next request nothing.
The schema is Alembic's (`app/migrations`): `upgrade_database` brings any database to
the newest revision, and the server and every command call it on start.

`retry_on_disconnect` is for long-lived processes (workers): a call that loses its
connection is tried again until the database is back or a deadline passes, or at once
gives up when the process is shutting down (`Database.shutting_down`), so that SIGTERM
is never held up by a database that is away.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import resources
from pathlib import Path
from typing import Any, ParamSpec, TypeVar

from sqlalchemy import event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import DBAPIError, DisconnectionError, InvalidRequestError
from sqlalchemy.exc import OperationalError as SQLOperationalError
from sqlalchemy.orm.exc import StaleDataError
from sqlmodel import Session, SQLModel, create_engine

from app.core.config import Settings

log = logging.getLogger("dolly.db")

SQLITE_BUSY_TIMEOUT_MS = 10_000
POSTGRES_CONNECT_TIMEOUT_S = 5
"""libpq's `connect_timeout`: a server that does not answer (its host down, a network
partition) fails a connection attempt after this rather than after the system's TCP
timeout (minutes), so a retry, or a stop, is never stuck in one attempt."""
RECONNECT_DEADLINE_S = 120.0
"""How long a database call keeps trying while the server is away, when neither the
decorator nor the object's settings (`database_reconnect_s`) say otherwise."""
Row = TypeVar("Row", bound=SQLModel)
Params = ParamSpec("Params")
Result = TypeVar("Result")


def is_disconnect(error: BaseException) -> bool:
    """Whether `error` means the database went away (restart, network), not a bad query."""
    if isinstance(error, DisconnectionError):
        return True
    if isinstance(error, DBAPIError):
        # psycopg raises OperationalError when the server closes the connection or
        # refuses new ones while it starts; SQLAlchemy flags the pooled ones it dropped.
        # SQLite's OperationalError is a bad query or schema (its locks wait in the
        # busy timeout), so it is not retried.
        from_psycopg = type(error.orig).__module__.startswith("psycopg")
        return error.connection_invalidated or (isinstance(error, SQLOperationalError) and from_psycopg)
    return False


def _database_of(args: tuple[object, ...]) -> Database | None:
    """The `Database` of a method call on an object holding one (`self.db`)."""
    database = getattr(args[0], "db", None) if args else None
    return database if isinstance(database, Database) else None


def retry_on_disconnect(
    deadline_s: float | None = None, first_wait_s: float = 0.2, max_wait_s: float = 2.0
) -> Callable[[Callable[Params, Result]], Callable[Params, Result]]:
    """Decorate a database call to be tried again, with backoff, while the database is away.

    `deadline_s` unset: the settings of the method's object (`self.db.settings`), else
    `RECONNECT_DEADLINE_S`. A method's call also gives up, raising the disconnect, as soon
    as its database is shutting down (`Database.shutting_down`): it is tried once more
    at most, and never waited for.
    """

    def decorate(call: Callable[Params, Result]) -> Callable[Params, Result]:
        @functools.wraps(call)
        def retrying(*args: Params.args, **kwargs: Params.kwargs) -> Result:
            database = _database_of(args)
            if deadline_s is not None:
                give_up_at = time.monotonic() + deadline_s
            else:
                reconnect_s = database.settings.database_reconnect_s if database else RECONNECT_DEADLINE_S
                give_up_at = time.monotonic() + reconnect_s
            # A plain function (no `self.db`) has nobody to tell it to stop: it just sleeps.
            stopping = database.shutting_down if database is not None else threading.Event()
            wait = first_wait_s
            while True:
                try:
                    return call(*args, **kwargs)
                except Exception as error:
                    if not is_disconnect(error) or stopping.is_set() or time.monotonic() + wait > give_up_at:
                        raise
                    if wait == first_wait_s:
                        reason = getattr(error, "orig", error)
                        log.warning("%s: database unreachable, retrying: %s", call.__qualname__, reason)
                    lost = error
                if stopping.wait(wait):
                    log.warning("%s: database unreachable, not retrying: shutting down", call.__qualname__)
                    raise lost
                wait = min(max_wait_s, wait * 2)

        return retrying

    return decorate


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
    connect_args = {"connect_timeout": POSTGRES_CONNECT_TIMEOUT_S} if database_url.startswith("postgresql") else {}
    return create_engine(database_url, pool_pre_ping=True, connect_args=connect_args)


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
        self.shutting_down = threading.Event()
        """Set when the process is stopping (a worker's SIGTERM): calls that lost the
        database (`retry_on_disconnect`) give up at once instead of waiting for it."""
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

    @property
    def dialect(self) -> str:
        """ "sqlite" or "postgresql"."""
        return self.engine.dialect.name

    def dispose(self) -> None:
        self.engine.dispose()
