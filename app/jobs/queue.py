"""The job queue, in the database: submit, claim, heartbeat, report, finish, cancel.

Claiming is one conditional UPDATE (`... WHERE id = (oldest queued) AND status =
'queued'`), so two workers can never take the same job: the database serialises the
writes and only one sees the row still queued. On PostgreSQL the oldest queued row is
picked with `FOR UPDATE SKIP LOCKED`, so workers claiming at the same moment take
different jobs instead of queueing behind one row lock (and, under READ COMMITTED,
finding it gone). A running job whose worker stopped heartbeating for `stale_after_s`
is queued again, and the next worker resumes it from its last checkpoint (`attempts`
counts the starts).

The calls a worker makes (claim, heartbeat, report, log, finish) ride out a database
restart: they are tried again until the server is back (`retry_on_disconnect`), unless
the worker is shutting down, when they give up at once (`Database.shutting_down`).
"""

from __future__ import annotations

import traceback
from collections.abc import Sequence
from datetime import timedelta
from typing import Any

from pydantic import ValidationError
from sqlalchemy import bindparam, text
from sqlmodel import col, select
from sqlmodel.sql.sqltypes import UTCDateTime

from app.core.db import Database, retry_on_disconnect
from app.models import FINISHED_STATUSES, Job, JobKind, JobLog, JobMetric, JobPhase, JobStatus, utc_now

STALE_AFTER_S = 30.0
"""A running job whose heartbeat is older than this has lost its worker."""
MAX_ERROR_CHARS = 8_000
"""A log line (a traceback) is cut to this."""
MAX_SENTENCE_CHARS = 400
"""A failed job's `error` is cut to this: one sentence, which the Jobs page shows in a cell."""


def failure_sentence(error: BaseException) -> str:
    """What a failed job's `error` says: one line a person can read, "the job failed:
    <the exception's message>", never a traceback (that goes to the job's log). A
    validation error says each of its messages; an exception with no message, its type."""
    if isinstance(error, ValidationError):
        message = "; ".join(item["msg"].removeprefix("Value error, ") for item in error.errors())
    else:
        lines = str(error).strip().splitlines()
        message = lines[0].strip() if lines else type(error).__name__
    sentence = f"the job failed: {message}"
    return sentence if len(sentence) <= MAX_SENTENCE_CHARS else sentence[: MAX_SENTENCE_CHARS - 1] + "…"


class JobNotFoundError(LookupError):
    pass


class JobConflictError(RuntimeError):
    """The job's state does not allow this (cancel a finished job, say)."""


class JobQueue:
    def __init__(self, db: Database) -> None:
        self.db = db

    # -- submitting and reading ----------------------------------------------------------
    def submit(self, kind: JobKind, config: dict[str, Any]) -> Job:
        with self.db.session() as session:
            job = Job(kind=kind.value, config=config)
            session.add(job)
            session.commit()
            session.refresh(job)
            self._log(session, job, f"queued: {kind.value} {config.get('algo', '')} {config.get('task', '')}".strip())
            session.commit()
            return job

    def get(self, job_id: int) -> Job:
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFoundError(f"no job {job_id}")
            return job

    def page(self, status: str | None = None, limit: int = 100, offset: int = 0) -> tuple[list[Job], int]:
        from sqlalchemy import func

        with self.db.session() as session:
            query = select(Job)
            count = select(func.count()).select_from(Job)
            if status is not None:
                query, count = query.where(Job.status == status), count.where(Job.status == status)
            total = session.exec(count).one()
            jobs = session.exec(query.order_by(col(Job.id).desc()).offset(offset).limit(limit)).all()
            return list(jobs), int(total)

    @retry_on_disconnect()
    def unfinished(self) -> int:
        """Jobs queued or running."""
        from sqlalchemy import func

        with self.db.session() as session:
            count = session.exec(
                select(func.count()).select_from(Job).where(col(Job.status).in_(["queued", "running"]))
            ).one()
            return int(count)

    def metrics(self, job_id: int) -> list[JobMetric]:
        self.get(job_id)
        with self.db.session() as session:
            return list(
                session.exec(select(JobMetric).where(JobMetric.job_id == job_id).order_by(col(JobMetric.id))).all()
            )

    def logs(self, job_id: int, after_id: int = 0) -> list[JobLog]:
        self.get(job_id)
        with self.db.session() as session:
            query = select(JobLog).where(JobLog.job_id == job_id, col(JobLog.id) > after_id)
            return list(session.exec(query.order_by(col(JobLog.id))).all())

    # -- the worker's side -------------------------------------------------------------------
    def claim(self, worker_id: str, kinds: Sequence[str] | None = None) -> Job | None:
        """Take the oldest queued job, atomically; None when there is none."""
        job_id = self._claim_id(worker_id, kinds)
        if job_id is None:
            return None
        job = self._get_retrying(job_id)
        self.log(job.id, f"claimed by {worker_id} (attempt {job.attempts})")
        return job

    @retry_on_disconnect()
    def _get_retrying(self, job_id: int) -> Job:
        """`get` for the worker, riding out an outage (the API's `get` fails at once)."""
        return self.get(job_id)

    @retry_on_disconnect()
    def _claim_id(self, worker_id: str, kinds: Sequence[str] | None) -> int | None:
        kinds = list(kinds or [k.value for k in JobKind])
        now = utc_now()
        kind_list = ", ".join(f":k{i}" for i in range(len(kinds)))
        # SQLite has one writer at a time and no row locks: its UPDATE is atomic as it is.
        skip_locked = " FOR UPDATE SKIP LOCKED" if self.db.dialect == "postgresql" else ""
        statement = text(
            "UPDATE jobs SET status = 'running', worker_id = :worker, attempts = attempts + 1, "
            "heartbeat_at = :now, started_at = COALESCE(started_at, :now), phase = NULL "
            "WHERE id = (SELECT id FROM jobs WHERE status = 'queued' AND cancel_requested = :no "
            f"AND kind IN ({kind_list}) ORDER BY id LIMIT 1{skip_locked}) AND status = 'queued' RETURNING id"
        ).bindparams(bindparam("now", type_=UTCDateTime()))  # stored as the ORM stores times
        params: dict[str, Any] = {"worker": worker_id, "now": now, "no": False}
        params.update({f"k{i}": kind for i, kind in enumerate(kinds)})
        with self.db.engine.begin() as connection:
            row = connection.execute(statement, params).first()
        return None if row is None else int(row[0])

    @retry_on_disconnect()
    def heartbeat(self, job_id: int, worker_id: str) -> bool:
        """Refresh the job's heartbeat; returns True when cancellation was requested.

        Raises JobConflictError when the job is no longer this worker's (it was re-queued
        after a stall and another worker holds it): the worker must stop.
        """
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None or job.worker_id != worker_id or job.status != JobStatus.running.value:
                raise JobConflictError(f"job {job_id} is no longer held by {worker_id}")
            job.heartbeat_at = utc_now()
            session.add(job)
            session.commit()
            return job.cancel_requested

    @retry_on_disconnect()
    def report(self, job_id: int, timesteps: int, progress: float, values: dict[str, float]) -> None:
        clean = {k: float(v) for k, v in values.items() if v is not None and v == v}  # drop None and NaN
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFoundError(f"no job {job_id}")
            job.progress = max(0.0, min(1.0, progress))
            job.timesteps_done = timesteps
            session.add(job)
            session.add(JobMetric(job_id=job_id, timesteps=timesteps, values=clean))
            session.commit()

    @retry_on_disconnect()
    def set_phase(self, job_id: int, phase: JobPhase) -> None:
        """Record the phase the job is in now (`worker.context.JobContext.phase`)."""
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFoundError(f"no job {job_id}")
            job.phase = phase.model_dump(mode="json")
            session.add(job)
            session.commit()

    @retry_on_disconnect()
    def set_artifacts(self, job_id: int, **artifacts: Any) -> None:
        with self.db.session() as session:
            job = session.get(Job, job_id)
            assert job is not None
            job.artifacts = {**job.artifacts, **artifacts}
            session.add(job)
            session.commit()

    @retry_on_disconnect()
    def log(self, job_id: int | None, message: str, level: str = "info") -> None:
        if job_id is None:
            return
        with self.db.session() as session:
            session.add(JobLog(job_id=job_id, level=level, message=message[:MAX_ERROR_CHARS]))
            session.commit()

    def _log(self, session: Any, job: Job, message: str, level: str = "info") -> None:
        assert job.id is not None
        session.add(JobLog(job_id=job.id, level=level, message=message))

    @retry_on_disconnect()
    def _finish(self, job_id: int, status: JobStatus, **changes: Any) -> Job:
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFoundError(f"no job {job_id}")
            job.status = status.value
            job.finished_at = utc_now()
            for name, value in changes.items():
                setattr(job, name, value)
            session.add(job)
            session.commit()
            session.refresh(job)
            return job

    def succeed(self, job_id: int, policy_id: int | None = None, **artifacts: Any) -> Job:
        job = self.get(job_id)
        done = self._finish(
            job_id, JobStatus.succeeded, progress=1.0, policy_id=policy_id, artifacts={**job.artifacts, **artifacts}
        )
        self.log(job_id, "succeeded" + (f": policy {policy_id}" if policy_id else ""))
        return done

    def fail(self, job_id: int, error: BaseException | str) -> Job:
        """Mark the job failed. An exception's `error` is one sentence (`failure_sentence`);
        its traceback goes to the log at debug level, which the job's page keeps behind a
        "details" disclosure. A string is taken as the sentence."""
        if isinstance(error, BaseException):
            detail = said = failure_sentence(error)  # "the job failed: ..."
            trace = "".join(traceback.format_exception(type(error), error, error.__traceback__))
            self.log(job_id, trace, level="debug")
        else:
            detail, said = error, f"failed: {error}"
        done = self._finish(job_id, JobStatus.failed, error=detail[:MAX_ERROR_CHARS])
        self.log(job_id, said, level="error")
        return done

    @retry_on_disconnect()
    def requeue(self, job_id: int, message: str) -> None:
        """Put a running job back in the queue (its worker is shutting down)."""
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                return
            job.status, job.worker_id = JobStatus.queued.value, None
            session.add(job)
            self._log(session, job, message)
            session.commit()

    def mark_cancelled(self, job_id: int) -> Job:
        done = self._finish(job_id, JobStatus.cancelled)
        self.log(job_id, "cancelled")
        return done

    # -- the user's side -----------------------------------------------------------------
    def cancel(self, job_id: int) -> Job:
        """Cancel a queued job at once, or ask its worker to stop a running one."""
        with self.db.session() as session:
            job = session.get(Job, job_id)
            if job is None:
                raise JobNotFoundError(f"no job {job_id}")
            if job.status in FINISHED_STATUSES:
                raise JobConflictError(f"job {job_id} has {job.status} already")
            job.cancel_requested = True
            if job.status == JobStatus.queued.value:
                job.status = JobStatus.cancelled.value
                job.finished_at = utc_now()
            session.add(job)
            self._log(session, job, "cancel requested")
            session.commit()
            session.refresh(job)
            return job

    @retry_on_disconnect()
    def requeue_stale(self, stale_after_s: float = STALE_AFTER_S) -> list[int]:
        """Queue again the running jobs whose worker stopped heartbeating."""
        cutoff = utc_now() - timedelta(seconds=stale_after_s)
        with self.db.session() as session:
            stale = session.exec(
                select(Job).where(Job.status == JobStatus.running.value, col(Job.heartbeat_at) < cutoff)
            ).all()
            ids = []
            for job in stale:
                assert job.id is not None
                if job.cancel_requested:  # its worker died before it could stop: it is cancelled
                    self._log(session, job, f"worker {job.worker_id} stopped heartbeating: cancelled", "warning")
                    job.status, job.finished_at = JobStatus.cancelled.value, utc_now()
                else:
                    self._log(session, job, f"worker {job.worker_id} stopped heartbeating: queued again", "warning")
                    job.status = JobStatus.queued.value
                job.worker_id = None
                session.add(job)
                ids.append(job.id)
            session.commit()
            return ids
