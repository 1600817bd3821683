"""Shared fixtures: envs that are always closed, and a studio on a real database in a
temporary data folder.

Tests marked `both_databases` run twice: on SQLite (the embedded default) and on a real
PostgreSQL server (tests/postgres.py), each with a fresh, migrated database.
`DOLLY_TEST_DATABASE=postgresql` runs every other test on PostgreSQL too.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from app.core.config import Settings
from app.studio import Studio
from robot.envs.dolly_in import DollyInEnv
from tests.postgres import PostgresServer

# One thread for torch and numpy in every test process (and the `dolly` processes tests
# start): pytest runs a process per core, and torch's threads spin-wait, so two processes
# of two threads each on two cores run several times slower than two of one.
os.environ.setdefault("OMP_NUM_THREADS", "1")

BACKENDS = ("sqlite", "postgresql")
TEMPLATE_DATABASE = "dolly_template"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Files with slow tests first, each file's own order kept. pytest-xdist hands whole
    files to its workers as they come free: a long file handed out last keeps one core
    busy while the other waits (longest first is the classic fix)."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "backend" in metafunc.fixturenames and metafunc.definition.get_closest_marker("both_databases"):
        metafunc.parametrize("backend", BACKENDS, indirect=True)


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[PostgresServer]:
    """One PostgreSQL cluster for the whole session, started on first use."""
    server = PostgresServer.from_environment()
    yield server
    server.close()


@pytest.fixture(scope="session")
def postgres_template(postgres_server: PostgresServer) -> str:
    """A database at the newest migration, copied for each test (faster than migrating)."""
    from app.core.db import upgrade_database

    upgrade_database(postgres_server.create_database(f"{TEMPLATE_DATABASE}_{os.getpid()}"))
    return f"{TEMPLATE_DATABASE}_{os.getpid()}"


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A SQLite database at the newest migration, copied into each test's data folder:
    migrating an empty database takes about half a second, copying it a few milliseconds."""
    from app.core.db import upgrade_database

    path = tmp_path_factory.mktemp("sqlite-template") / "studio.db"
    upgrade_database(f"sqlite:///{path.as_posix()}")
    return path


@pytest.fixture
def backend(request: pytest.FixtureRequest) -> str:
    """ "sqlite" or "postgresql": both for tests marked `both_databases`."""
    name = str(getattr(request, "param", os.environ.get("DOLLY_TEST_DATABASE", "sqlite")))
    assert name in BACKENDS, f"unknown test database {name!r}"
    return name


@pytest.fixture
def database_url(request: pytest.FixtureRequest, backend: str) -> str | None:
    """None (SQLite in the data folder), or a fresh PostgreSQL database's URL."""
    if backend == "sqlite":
        return None
    server: PostgresServer = request.getfixturevalue("postgres_server")
    return server.create_database(template=request.getfixturevalue("postgres_template"))


@pytest.fixture
def make_env() -> Iterator[Callable[..., DollyInEnv]]:
    """Build DollyInEnv instances (any options) and close them after the test."""
    envs: list[DollyInEnv] = []

    def factory(**kwargs: Any) -> DollyInEnv:
        env = DollyInEnv(**kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()


@pytest.fixture
def settings(tmp_path: Path, database_url: str | None, request: pytest.FixtureRequest) -> Settings:
    """The test's studio settings: a data folder of its own, on a migrated database."""
    data_dir = tmp_path / "data"
    if database_url is None:
        data_dir.mkdir(parents=True)
        shutil.copyfile(request.getfixturevalue("sqlite_template"), data_dir / "studio.db")
    return Settings(data_dir=data_dir, database_url=database_url)


@pytest.fixture
def unmigrated_settings(tmp_path: Path, request: pytest.FixtureRequest, database_url: str | None) -> Settings:
    """Settings on an empty database (no tables yet), of the same kind as `database_url`'s."""
    if database_url is not None:
        server: PostgresServer = request.getfixturevalue("postgres_server")
        database_url = server.create_database()
    return Settings(data_dir=tmp_path / "data", database_url=database_url)


@pytest.fixture
def studio(settings: Settings) -> Iterator[Studio]:
    studio = Studio(settings)
    yield studio
    studio.close()
