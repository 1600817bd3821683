"""Fixtures of the training tests: a library with expert demos and a dataset version, the
API on it, and real `dolly worker` processes on the same data folder and database
(SQLite, or PostgreSQL for tests marked `both_databases`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import pytest

from app.api.main import create_app
from app.core.config import Settings
from app.library.datasets import DatasetCreate
from app.library.filters import DemoFilter
from app.library.seeding import seed_demos
from tests.loopback import LoopbackClient
from tests.test_cli import DOLLY

TINY = {
    # One thread per learner: pytest runs a test per core, and torch's threads spin-wait,
    # so two learners of two threads each on two cores run several times slower.
    "torch_threads": 1,
    "n_envs": 4,
    "report_every": 512,
    "checkpoint_every": 4096,
    "ppo": {"n_steps": 128},
    "bc": {"n_epochs": 3},
    "gail": {"demo_batch_size": 128, "gen_replay_buffer_capacity": 512},
    "eval": {"episodes": 6, "per_canonical_start": 1},
    "selection": {"every": 2048, "episodes": 5},
}
"""Tiny configs (as SB3's own tests use): the pipeline runs end to end in seconds."""


@dataclass(frozen=True)
class DemoLibrary:
    """A data folder with its database: SQLite inside the folder, or a PostgreSQL URL."""

    data: Path
    versions: dict[str, int]
    database_url: str | None = None

    @property
    def settings(self) -> Settings:
        return Settings(data_dir=self.data, database_url=self.database_url)

    @property
    def environment(self) -> dict[str, str]:
        """What a `dolly` process needs to open this library."""
        env = {"DOLLY_DATA_DIR": str(self.data)}
        if self.database_url is not None:
            env["DOLLY_DATABASE_URL"] = self.database_url
        return env


def _seed_library(data: Path, database_url: str | None) -> DemoLibrary:
    from app.studio import Studio

    studio = Studio(Settings(data_dir=data, database_url=database_url))
    versions = {}
    for task, count in (("base", 6), ("full", 4)):
        seed_demos(studio.library, task, count, diversity="high", seed=7)
        _, version = studio.datasets.create(DatasetCreate(name=f"{task}-demos", filter=DemoFilter(task=task)))
        versions[task] = version.id
    studio.close()
    return DemoLibrary(data, versions, database_url)


@pytest.fixture(scope="session")
def demo_library(tmp_path_factory) -> DemoLibrary:
    """A data folder with 6 base and 4 full expert demos and a dataset version of each."""
    return _seed_library(tmp_path_factory.mktemp("training") / "data", None)


@pytest.fixture(scope="session")
def postgres_demo_library(tmp_path_factory, postgres_server) -> DemoLibrary:
    """The same library on PostgreSQL; its database is the template of each test's copy."""
    url = postgres_server.create_database(f"dolly_training_{os.getpid()}")
    return _seed_library(tmp_path_factory.mktemp("training-pg") / "data", url)


@pytest.fixture
def library(request, backend, tmp_path) -> DemoLibrary:
    """A private copy of the demo library (jobs write to it), on the test's database."""
    import shutil

    from sqlalchemy.engine import make_url

    source: DemoLibrary = request.getfixturevalue("demo_library" if backend == "sqlite" else "postgres_demo_library")
    copy = tmp_path / "data"
    shutil.copytree(source.data, copy)
    if source.database_url is None:
        return DemoLibrary(copy, source.versions)
    server = request.getfixturevalue("postgres_server")
    template = make_url(source.database_url).database
    return DemoLibrary(copy, source.versions, server.create_database(template=template))


@pytest.fixture
def library_copy(library: DemoLibrary) -> tuple[Path, dict[str, int]]:
    return library.data, library.versions


@pytest.fixture
def api(library: DemoLibrary) -> Iterator[LoopbackClient]:
    with LoopbackClient(create_app(library.settings)) as client:
        yield client


@pytest.fixture
def start_worker(library: DemoLibrary) -> Iterator[Callable[..., subprocess.Popen[str]]]:
    """Start `dolly worker` processes on the test's library; all are stopped after the test."""
    started: list[subprocess.Popen[str]] = []

    def start(*args: str, **env: str) -> subprocess.Popen[str]:
        environment = {**os.environ, **library.environment, "DOLLY_WORKER_HEARTBEAT_S": "0.5", **env}
        process = subprocess.Popen(
            [DOLLY, "worker", *args], env=environment, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        started.append(process)
        return process

    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
        process.wait(timeout=30)


def wait_for_job(api: LoopbackClient, job_id: int, done: Callable[[dict], bool], timeout_s: float = 600.0) -> dict:
    """Poll the job until `done(job)`; the deadline only matters when the test fails (a slow,
    busy machine trains several times slower)."""
    deadline = time.monotonic() + timeout_s
    while True:
        job = api.get(f"/api/jobs/{job_id}").json()
        if done(job):
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} did not get there: {job}")
        time.sleep(0.3)


def finished(job: dict) -> bool:
    return job["status"] in ("succeeded", "failed", "cancelled")


RESUMABLE = {
    "checkpoint_every": 512,
    # One minibatch of the whole rollout (4 envs x 128 steps), one epoch: the update is a
    # few milliseconds, so a stop is noticed at the next env step, however busy the machine.
    "ppo": {"n_steps": 128, "n_epochs": 1, "batch_size": 512},
    # No scoring along the way (each is ~1,500 policy steps); tests/worker/test_selection.py
    # resumes the choice from a checkpoint.
    "selection": {"every": None},
}
"""A PPO job's config (over TINY) for the tests of stops and faults mid-run: a checkpoint
every rollout (of 512 steps); what they assert is resuming, not learning."""


@contextmanager
def frozen(process: subprocess.Popen[str]) -> Iterator[None]:
    """The process stopped where it is (SIGSTOP) inside the block, then let go on: a fault
    caused inside (the database stopped) meets its job mid-run, however fast it trains."""
    process.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        process.send_signal(signal.SIGCONT)


def wait_for_checkpoint(library: DemoLibrary, job_id: int, steps: int, timeout_s: float = 600.0) -> int:
    """Until the job's newest whole checkpoint holds at least `steps`; returns its step count.
    Read from the worker's folder (`state.json`, written last) every 20 ms rather than
    through the API's progress, so that a test kills or freezes the worker right after
    that checkpoint, with the rest of the run still ahead, whatever the machine's speed."""
    from worker.context import CHECKPOINT_STATE

    state = library.data / "jobs" / f"job-{job_id:06d}" / "checkpoint" / CHECKPOINT_STATE
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            done = int(json.loads(state.read_text())["timesteps"])
        except FileNotFoundError:
            done = 0
        if done >= steps:
            return done
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} wrote no checkpoint of {steps} steps (newest: {done})")
        time.sleep(0.02)


class PaperDemos(Mapping[str, list]):
    """The 25 high-diversity demos per task that `dolly experiment paper` records, seeded
    on first use of each task: a module that trains on one task pays for its demos only."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.demos: dict[str, list] = {}

    def __getitem__(self, task: str) -> list:
        if task not in ("base", "full"):
            raise KeyError(task)
        if task not in self.demos:
            self.demos[task] = self._seed(task)
        return self.demos[task]

    def __iter__(self) -> Iterator[str]:
        return iter(("base", "full"))

    def __len__(self) -> int:
        return 2

    def _seed(self, task: str) -> list:
        from app.jobs.experiment import DIVERSITY_LEVELS
        from app.studio import Studio
        from worker.experiments import level_seed

        # No flush of the partial take every second: the demos are the same, in half the time.
        settings = Settings(data_dir=self.folder / task, recorder_flush_steps=10**6)
        studio = Studio(settings)
        try:
            seed = level_seed(DIVERSITY_LEVELS.index("high"))
            demos = seed_demos(studio.library, task, 25, "high", seed=seed)
            return [studio.library.load(d).to_imitation() for d in demos]
        finally:
            studio.close()


@pytest.fixture(scope="session")
def paper_demos(tmp_path_factory) -> PaperDemos:
    """The paper's demos of each task (`PaperDemos`), shared by the session."""
    return PaperDemos(tmp_path_factory.mktemp("paper-demos"))
