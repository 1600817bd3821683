"""SIGTERM stops a `dolly worker` within 10 s whatever its database is doing. With the
database up, the job it held goes back to the queue; with the database away, the job
stays running with a stale heartbeat, and once the database is back a fresh worker
queues it again and resumes it from its checkpoint. Real `dolly worker` processes, real
signals, a real PostgreSQL server stopped under them (tests/postgres.py).

The jobs are tiny PPO runs with a checkpoint every rollout (RESUMABLE). Each test acts
on a condition, never after a fixed time: a checkpoint in the worker's folder, a line of
its output; the one timing asserted is the 10 s bound, on workers at the default
priority (`TIMED`)."""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from app.core.config import Settings
from app.core.db import is_disconnect
from app.jobs.queue import JobQueue
from app.models import JobKind
from app.studio import Studio
from tests.postgres import PostgresServer
from tests.test_graceful_stop import STOP_WITHIN_S, Output, sigterm_and_time
from tests.worker.conftest import RESUMABLE, finished, frozen, wait_for_checkpoint, wait_for_job
from tests.worker.test_jobs import request
from worker.runner import STOP_DEADLINE_EXIT_STATUS

CHECKPOINTED = 512
"""The checkpoint (the first: RESUMABLE writes one every 512 steps) a test waits for
before it stops the worker; the job has three rollouts more to go."""


TIMED = ("--nice", "0")
"""A worker whose stop is timed runs at the default priority, not the worker's 10: at 10,
beside a busy process per core (the suite's other tests, a neighbour's build) it gets a
tenth of a core, and the 10 s would time the neighbours rather than the stop."""


def _long_ppo(api, versions: dict) -> dict:
    return api.post("/api/jobs", json=request("ppo", versions, steps=2048, **RESUMABLE)).json()


def _messages(api, job_id: int) -> list[str]:
    return [line["message"] for line in api.get(f"/api/jobs/{job_id}/logs").json()]


def _finishes_on_a_fresh_worker(api, start_worker, job_id: int) -> None:
    start_worker("--name", "fresh", "--exit-when-idle", DOLLY_WORKER_STALE_AFTER_S="2")
    done = wait_for_job(api, job_id, finished)
    assert done["status"] == "succeeded" and done["attempts"] == 2 and done["worker_id"] == "fresh", done
    resumed = [line for line in _messages(api, job_id) if "resumed from the checkpoint" in line]
    assert resumed and int(resumed[0].split(" at ")[1].split()[0]) >= CHECKPOINTED, resumed


@pytest.mark.slow
@pytest.mark.both_databases
def test_sigterm_puts_the_running_job_back_in_the_queue(api, library, start_worker):
    job = _long_ppo(api, library.versions)
    worker = start_worker("--name", "leaving", *TIMED)
    output = Output(worker)
    wait_for_checkpoint(library, job["id"], CHECKPOINTED)

    sigterm_and_time(worker, output)
    assert worker.returncode == 0, output.text
    back = api.get(f"/api/jobs/{job['id']}").json()
    assert back["status"] == "queued" and back["worker_id"] is None, back
    assert any("shut down: queued again" in line for line in _messages(api, job["id"]))
    _finishes_on_a_fresh_worker(api, start_worker, job["id"])


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)
def test_sigterm_stops_a_worker_mid_job_while_postgresql_is_down(api, library, start_worker, postgres_server):
    job = _long_ppo(api, library.versions)
    worker = start_worker("--name", "stranded", *TIMED)
    output = Output(worker)
    wait_for_checkpoint(library, job["id"], CHECKPOINTED)

    with frozen(worker):
        postgres_server.stop()
    try:
        # The job's own call waits for the database to come back (the heartbeat's may say
        # so first): the stop then meets the job mid-run, not whatever it computes.
        output.wait_for("JobQueue.report: database unreachable, retrying")
        sigterm_and_time(worker, output)
    finally:
        postgres_server.start()
    assert worker.returncode == 0, output.text
    assert f"job {job['id']}: database unreachable, left for the queue" in output.text
    assert api.get(f"/api/jobs/{job['id']}").json()["status"] == "running"  # nobody could be told
    _finishes_on_a_fresh_worker(api, start_worker, job["id"])
    assert any("stopped heartbeating: queued again" in line for line in _messages(api, job["id"]))


@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)
def test_sigterm_stops_an_idle_worker_while_postgresql_is_down(library, start_worker, postgres_server):
    worker = start_worker("--name", "idle", *TIMED)
    output = Output(worker)
    output.wait_for("waiting for jobs")

    postgres_server.stop()
    try:
        output.wait_for("database unreachable, retrying")
        sigterm_and_time(worker, output)
    finally:
        postgres_server.start()
    assert worker.returncode == 0, output.text


@pytest.mark.slow
def test_sigterm_ends_an_evaluation_after_its_episode_and_queues_it_again(api, start_worker):
    """An evaluation of thousands of episodes checks for a stop after every episode."""
    body = {"kind": "eval", "task": "base", "config": {"eval": {"episodes": 5000, "per_canonical_start": 1}}}
    job = api.post("/api/jobs", json=body).json()
    worker = start_worker("--name", "evaluating", *TIMED)
    output = Output(worker)
    output.wait_for(f"job {job['id']}: eval")

    sigterm_and_time(worker, output)
    assert worker.returncode == 0, output.text
    back = api.get(f"/api/jobs/{job['id']}").json()
    assert back["status"] == "queued" and back["worker_id"] is None, back


def _main_thread_sleeps_in_c(pid: int) -> bool:
    """Whether the process's main thread is asleep in the kernel's nanosleep: SQLite's busy
    handler waiting out a lock (a Python-level wait would be a futex or a poll)."""
    return "nanosleep" in Path(f"/proc/{pid}/wchan").read_text()


@pytest.mark.slow
def test_a_worker_blocked_on_a_locked_sqlite_database_still_stops_in_time(api, library, start_worker):
    """Another process holds SQLite's write lock (a long import, a backup): the worker's
    next write waits in SQLite's busy handler, in C, where Python cannot run its signal
    handler. The stop deadline is armed from a thread of its own all the same: the worker
    exits in time, leaving its job running, and a fresh worker resumes it afterwards."""
    job = _long_ppo(api, library.versions)
    worker = start_worker("--name", "blocked", *TIMED)
    output = Output(worker)
    wait_for_checkpoint(library, job["id"], CHECKPOINTED)

    lock = sqlite3.connect(library.data / "studio.db", isolation_level=None)
    try:
        lock.execute("BEGIN EXCLUSIVE")  # readers go on (WAL); writers wait
        deadline = time.monotonic() + 120
        while not _main_thread_sleeps_in_c(worker.pid):
            assert worker.poll() is None and time.monotonic() < deadline, output.text
            time.sleep(0.05)
        sigterm_and_time(worker, output)
    finally:
        lock.execute("ROLLBACK")
        lock.close()
    assert worker.returncode == STOP_DEADLINE_EXIT_STATUS, output.text
    assert f"job {job['id']} did not stop in time: left for the queue" in output.text
    assert api.get(f"/api/jobs/{job['id']}").json()["status"] == "running"  # queued again once stale
    _finishes_on_a_fresh_worker(api, start_worker, job["id"])


@pytest.fixture
def queue_without_postgresql(
    tmp_path: Path, postgres_server: PostgresServer, postgres_template: str
) -> Iterator[tuple[JobQueue, int]]:
    """A queue holding a running job, its PostgreSQL server stopped (started again after)."""
    studio = Studio(
        Settings(data_dir=tmp_path / "data", database_url=postgres_server.create_database(template=postgres_template))
    )
    queue = JobQueue(studio.db)
    job_id = queue.submit(JobKind.train, {"algo": "ppo"}).id
    assert queue.claim("w1") is not None
    postgres_server.stop()
    try:
        yield queue, job_id
    finally:
        postgres_server.start()
        studio.close()


def test_a_call_retrying_through_an_outage_gives_up_once_the_database_is_shutting_down(
    queue_without_postgresql: tuple[JobQueue, int], caplog: pytest.LogCaptureFixture
) -> None:
    queue, job_id = queue_without_postgresql
    raised: list[BaseException] = []

    def report() -> None:
        try:
            queue.report(job_id, 2048, 0.5, {})  # would retry for the settings' 120 s
        except Exception as error:
            raised.append(error)

    call = threading.Thread(target=report)
    with caplog.at_level(logging.WARNING, logger="dolly.db"):
        call.start()
        while "report: database unreachable, retrying" not in caplog.text:
            assert call.is_alive(), raised
            time.sleep(0.05)
        queue.db.shutting_down.set()  # what the worker's SIGTERM does
        call.join(timeout=STOP_WITHIN_S)
    assert not call.is_alive()
    assert len(raised) == 1 and is_disconnect(raised[0])  # what the worker's loop leaves for the queue
    assert "report: database unreachable, not retrying: shutting down" in caplog.text
