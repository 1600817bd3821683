"""Fixtures of the studio's tests: a real database in a temporary data folder, real demos.

Demonstrations are recorded once per test session by running the scripted expert, and
saved afresh into each test's library (saving takes milliseconds, recording does not).

Most of a studio test's cost is building its state, not asking the API: saving a demo
takes about a tenth of a second (encoding, quality, the outlier verdicts) and a fresh app
builds its route tables and its OpenAPI spec on first use. So a module builds what its
tests share once, in `module_studio` (on the same database kind as `backend`: both for a
module marked `both_databases`), and
- tests that only read ask `module_client` (one app for the module);
- tests that write get a copy of the module's studio as it stands (`module_studio_copy`:
  the data folder and the database copied in milliseconds), so nothing one writes
  reaches another.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from pathlib import Path

import numpy as np
import pytest
from sqlalchemy.engine import make_url

from app.api.main import create_app
from app.core.config import Settings
from app.library.demo_files import Demonstration
from app.models import Demo, DemoSource
from app.studio import Studio
from robot.envs.dolly_in import DollyInEnv
from robot.evaluation import run_episode
from robot.expert import ScriptedExpert
from robot.spaces import ACTION_FIELDS
from tests.conftest import BACKENDS
from tests.loopback import LoopbackClient
from tests.postgres import PostgresServer

SQLITE_FILES = ("studio.db", "studio.db-wal", "studio.db-shm")


def record_expert(
    task: str,
    seed: int,
    start: str = "P3",
    operator: str = "steady",
    max_steps: int | None = None,
    shot: str | None = None,
) -> Demonstration:
    """One scripted-expert take as a Demonstration (what the recorder would produce); of
    `shot` when given (its name goes in the meta), else the dolly-in."""
    env = DollyInEnv(task=task, max_steps=max_steps, **({"shot": shot} if shot else {}))
    expert = ScriptedExpert(task, operator, seed=seed, **({"shot": shot} if shot else {}))
    try:
        result, trace = run_episode(env, expert, seed=seed, start=start)
    finally:
        env.close()
    steps = len(trace.actions)
    return Demonstration(
        obs=np.array(trace.observations),
        acts=np.array(trace.actions),
        rews=np.array(trace.rewards),
        infos=trace.infos[1:],
        terminal=result.outcome != "timeout",
        timestamps=np.arange(steps + 1) / 30.0,
        operator_input=np.array(trace.actions),
        meta={
            "task": task,
            "start": start,
            "operator": operator,
            "operator_input_fields": list(ACTION_FIELDS[task]),
            **({"shot": shot} if shot else {}),
        },
    )


@pytest.fixture(scope="session")
def expert_takes() -> dict[str, list[Demonstration]]:
    """Six takes per task from P1, P3 and P5, recorded once."""
    return {
        task: [record_expert(task, seed, start=("P1", "P3", "P5")[seed % 3]) for seed in range(6)]
        for task in ("base", "full")
    }


def save_take(
    studio: Studio, expert_takes: dict[str, list[Demonstration]], task: str = "base", index: int = 0, **metadata
) -> Demo:
    """Save a recorded take into `studio`'s library (`add_demo` for a module's studio)."""
    take = expert_takes[task][index % len(expert_takes[task])]
    metadata.setdefault("start", take.meta["start"])
    metadata.setdefault("operator", "steady")
    metadata.setdefault("source", DemoSource.synthetic)
    return studio.library.add(take, task, **metadata)


@pytest.fixture(scope="module")
def cheap_hashing() -> Iterator[None]:
    """argon2 at its cheapest, for a module that signs in and makes users by the dozen: the
    real cost (64 MiB and three passes a hash) is app.accounts.passwords', and what such a
    module tests is who may do what, not how slow a guess is."""
    from argon2 import PasswordHasher

    from app.accounts import passwords

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(passwords, "_hasher", PasswordHasher(time_cost=1, memory_cost=8, parallelism=1))
        passwords.dummy_hash.cache_clear()
        yield
    passwords.dummy_hash.cache_clear()


@pytest.fixture
def add_demo(studio: Studio, expert_takes) -> Callable[..., Demo]:
    """Save a recorded take into the test's library: add_demo(task, index, **metadata)."""

    def add(task: str = "base", index: int = 0, **metadata) -> Demo:
        return save_take(studio, expert_takes, task, index, **metadata)

    return add


@contextmanager
def api_on(studio: Studio) -> Iterator[LoopbackClient]:
    """The API served on `studio` itself (the same database and storage the test writes to)."""
    app = create_app(studio.settings)
    app.state.studio.close()
    app.state.studio = studio
    with LoopbackClient(app) as test_client:
        yield test_client


@pytest.fixture
def client(studio: Studio) -> Iterator[LoopbackClient]:
    """The API on the test's studio (the same database the fixtures write to)."""
    with api_on(studio) as test_client:
        yield test_client


# -- one studio per module ---------------------------------------------------------------


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    # A module's studio is on the test's database kind: tests marked `both_databases` run
    # once per kind, each kind's tests on one studio (scope="module" groups them so).
    if "module_backend" in metafunc.fixturenames and metafunc.definition.get_closest_marker("both_databases"):
        metafunc.parametrize("module_backend", BACKENDS, indirect=True, scope="module")


@pytest.fixture(scope="module")
def module_backend(request: pytest.FixtureRequest) -> str:
    """The module's database kind, as `backend` is the test's."""
    name = str(getattr(request, "param", os.environ.get("DOLLY_TEST_DATABASE", "sqlite")))
    assert name in BACKENDS, f"unknown test database {name!r}"
    return name


@pytest.fixture(scope="module")
def module_settings(
    module_backend: str, tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest
) -> Settings:
    """Settings of the module's studio: a data folder of its own, on a migrated database."""
    data_dir = tmp_path_factory.mktemp("module-studio") / "data"
    data_dir.mkdir()
    if module_backend == "sqlite":
        shutil.copyfile(request.getfixturevalue("sqlite_template"), data_dir / "studio.db")
        return Settings(data_dir=data_dir)
    server: PostgresServer = request.getfixturevalue("postgres_server")
    return Settings(
        data_dir=data_dir,
        database_url=server.create_database(template=request.getfixturevalue("postgres_template")),
    )


@pytest.fixture(scope="module")
def module_studio(module_settings: Settings) -> Iterator[Studio]:
    """The module's one studio: what its tests share, built once by the module's fixtures."""
    studio = Studio(module_settings)
    yield studio
    studio.close()


@pytest.fixture(scope="module")
def module_client(module_studio: Studio) -> Iterator[LoopbackClient]:
    """The API on the module's studio, for tests that only read (or are refused and change
    nothing: a test that checks so fails if a change slipped through)."""
    with api_on(module_studio) as test_client:
        yield test_client


@pytest.fixture
def module_studio_copy(module_studio: Studio, tmp_path: Path, request: pytest.FixtureRequest) -> Settings:
    """Settings on a copy of the module's studio as it stands (its data folder and its
    database): a test that writes starts from the module's state and changes only its own.
    A module makes it the `settings` of its tests, so `studio`, `client` and `add_demo` are
    on the copy."""
    source = module_studio.settings
    data_dir = tmp_path / "data"
    shutil.copytree(source.data_dir, data_dir, ignore=shutil.ignore_patterns(*SQLITE_FILES))
    url = make_url(source.database_url)
    if url.get_backend_name() == "sqlite":
        # SQLite's backup, not a file copy: in WAL mode the newest commits may be in the -wal file.
        copied_url = f"sqlite:///{(data_dir / 'studio.db').as_posix()}"
        with closing(sqlite3.connect(url.database)) as origin, closing(sqlite3.connect(data_dir / "studio.db")) as copy:
            origin.backup(copy)
    else:
        # A PostgreSQL template may have no open connection: the module's studio opens new
        # ones when it is asked next.
        module_studio.db.dispose()
        server: PostgresServer = request.getfixturevalue("postgres_server")
        copied_url = server.create_database(template=url.database)
    return source.model_copy(update={"data_dir": data_dir, "database_url": copied_url})
