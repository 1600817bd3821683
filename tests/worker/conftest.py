"""Fixtures of the training tests: a library with expert demos and a dataset version, the
API on it, and real `dolly worker` processes on the same data folder."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator

import pytest
from fastapi.testclient import TestClient

from app.api.main import create_app
from app.datasets import DatasetCreate
from app.filters import DemoFilter
from app.seeding import seed_demos
from tests.test_cli import DOLLY

TINY = {
    "n_envs": 4,
    "report_every": 512,
    "checkpoint_every": 4096,
    "ppo": {"n_steps": 128},
    "bc": {"n_epochs": 3},
    "gail": {"demo_batch_size": 128, "gen_replay_buffer_capacity": 512},
    "eval": {"episodes": 6, "per_canonical_start": 1},
}
"""Tiny configs (as SB3's own tests use): the pipeline runs end to end in seconds."""


@pytest.fixture(scope="session")
def demo_library(tmp_path_factory):
    """A data folder with 6 base and 4 full expert demos and a dataset version of each."""
    from app.core.config import Settings
    from app.studio import Studio

    data = tmp_path_factory.mktemp("training") / "data"
    studio = Studio(Settings(data_dir=data))
    versions = {}
    for task, count in (("base", 6), ("full", 4)):
        seed_demos(studio.library, task, count, diversity="high", seed=7)
        _, version = studio.datasets.create(DatasetCreate(name=f"{task}-demos", filter=DemoFilter(task=task)))
        versions[task] = version.id
    studio.close()
    return data, versions


@pytest.fixture
def library_copy(demo_library, tmp_path):
    """A private copy of the demo library (jobs write to it)."""
    import shutil

    data, versions = demo_library
    copy = tmp_path / "data"
    shutil.copytree(data, copy)
    return copy, versions


@pytest.fixture
def api(library_copy) -> Iterator[TestClient]:
    from app.core.config import Settings

    data, _ = library_copy
    with TestClient(create_app(Settings(data_dir=data))) as client:
        yield client


@pytest.fixture
def start_worker(library_copy) -> Iterator[Callable[..., subprocess.Popen[str]]]:
    """Start `dolly worker` processes on the test's data folder; all are stopped after the test."""
    data, _ = library_copy
    started: list[subprocess.Popen[str]] = []

    def start(*args: str, **env: str) -> subprocess.Popen[str]:
        environment = {**os.environ, "DOLLY_DATA_DIR": str(data), "DOLLY_WORKER_HEARTBEAT_S": "0.5", **env}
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


def wait_for_job(api: TestClient, job_id: int, done: Callable[[dict], bool], timeout_s: float = 240.0) -> dict:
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
