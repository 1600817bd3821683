"""The job queue in the database: atomic claims, heartbeats, stale workers, cancellation."""

from __future__ import annotations

import threading

import pytest

from app.jobs.queue import JobConflictError, JobQueue
from app.models import JobKind

pytestmark = pytest.mark.both_databases  # SQLite and PostgreSQL


@pytest.fixture
def queue(studio) -> JobQueue:
    return JobQueue(studio.db)


def test_jobs_are_claimed_oldest_first_and_each_exactly_once(queue, studio):
    ids = [queue.submit(JobKind.train, {"algo": "ppo", "n": i}).id for i in range(20)]
    claimed: list[int] = []
    lock = threading.Lock()

    def work(name: str) -> None:
        own = JobQueue(studio.db)
        while (job := own.claim(name)) is not None:
            with lock:
                claimed.append(job.id)

    threads = [threading.Thread(target=work, args=(f"w{i}",)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(claimed) == ids  # every job once, none twice
    assert all(queue.get(i).status == "running" and queue.get(i).attempts == 1 for i in ids)
    assert queue.claim("late") is None


def test_a_stale_running_job_is_queued_again_and_its_old_worker_is_told(queue):
    job = queue.submit(JobKind.train, {"algo": "ppo"})
    assert queue.claim("first").id == job.id
    assert queue.heartbeat(job.id, "first") is False
    assert queue.requeue_stale(stale_after_s=3600) == []  # fresh heartbeat: still first's
    assert queue.requeue_stale(stale_after_s=0) == [job.id]
    again = queue.claim("second")
    assert again.id == job.id and again.attempts == 2
    with pytest.raises(JobConflictError):
        queue.heartbeat(job.id, "first")  # first wakes up: the job is not its any more


def test_cancelling_running_and_finished_jobs(queue):
    job = queue.submit(JobKind.train, {"algo": "ppo"})
    queue.claim("w")
    assert queue.cancel(job.id).status == "running"  # the worker stops it
    assert queue.heartbeat(job.id, "w") is True  # ... and learns so from its heartbeat
    queue.mark_cancelled(job.id)
    with pytest.raises(JobConflictError):
        queue.cancel(job.id)
    other = queue.submit(JobKind.train, {"algo": "ppo"})
    queue.claim("w")
    queue.cancel(other.id)
    assert queue.requeue_stale(stale_after_s=0) == [other.id]  # its worker died before stopping
    assert queue.get(other.id).status == "cancelled"


def test_failures_keep_a_readable_error(queue):
    """The job's error is one sentence; the traceback is in its log, at debug level only."""
    job = queue.submit(JobKind.train, {"algo": "ppo"})
    queue.claim("w")
    try:
        raise ValueError("the dataset holds full demos; the job is base\n(a second line)")
    except ValueError as error:
        queue.fail(job.id, error)
    failed = queue.get(job.id)
    assert failed.status == "failed"
    assert failed.error == "the job failed: the dataset holds full demos; the job is base"
    traces = [line for line in queue.logs(job.id) if "Traceback" in line.message]
    assert traces and all(line.level == "debug" for line in traces)
    assert queue.logs(job.id)[-1].message == failed.error  # the log ends with the sentence


def test_a_job_reports_its_phase_and_a_new_attempt_starts_without_it(queue):
    from app.models import JobPhase, JobPhaseName, utc_now

    job = queue.submit(JobKind.train, {"algo": "ppo"})
    queue.claim("w")
    started = utc_now()
    queue.set_phase(
        job.id, JobPhase(name=JobPhaseName.evaluating, done=40, total=100, unit="episodes", started_at=started)
    )
    phase = JobPhase.model_validate(queue.get(job.id).phase)
    assert (phase.name, phase.done, phase.total, phase.unit) == ("evaluating", 40, 100, "episodes")
    queue.requeue(job.id, "worker stopped")
    queue.claim("w2")
    assert queue.get(job.id).phase is None  # the new attempt says its own phases
