"""`dolly worker`: claim jobs, run them, heartbeat, honour cancellation.

A worker is its own process (never the studio server): it opens the database, queues
again any job whose worker died, claims the oldest queued job, runs it while a
heartbeat thread keeps its row fresh and watches for cancellation, and records the
outcome.

Ctrl-C (or SIGTERM) stops the job at its next check and puts it back in the queue, where
a worker resumes it from its last checkpoint. The stop never waits for the database:
calls retrying through an outage give up at once (`Database.shutting_down`), and a job
whose requeue cannot be written stays running with a stale heartbeat, to be queued again
by the next worker that looks (`JobQueue.requeue_stale`). Whatever is left after
`STOP_DEADLINE_S` (a job that checks rarely, a call stuck on a dead network) is cut
short: the process exits, and the job is left for the queue the same way.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import socket
import sys
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

from app.core.config import Settings
from app.core.db import is_disconnect
from app.jobs.queue import JobConflictError, JobQueue
from app.library.policies import PolicyRegistry
from app.models import Job
from app.studio import Studio
from worker.context import JobCancelledError, JobContext

POLL_S = 1.0
"""How often an idle worker looks for a job."""
STOP_DEADLINE_S = 6.0
"""After SIGTERM the worker exits within this, whatever its job or its database is doing:
before `docker stop` kills it (after 10 s; `dolly up` after 8), and saying why. A training
job notices a stop within about a second; the deadline is for the rest."""
LAST_RESORT_S = 1.5
"""After the deadline, if it could not run (its timer needs the GIL, and a main thread
stuck in C may hold it): faulthandler's own thread, which needs no GIL, prints every
thread's stack (where it was stuck) and exits."""
STOP_DEADLINE_EXIT_STATUS = 1
"""The exit status of a worker that had to be cut short by `STOP_DEADLINE_S`."""


JobHandler = Callable[[Job, JobContext, Studio, PolicyRegistry], dict[str, Any]]
"""Runs one claimed job; returns what the queue records on success."""


def default_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


class Worker:
    def __init__(
        self,
        settings: Settings,
        worker_id: str | None = None,
        heartbeat_s: float | None = None,
        poll_s: float = POLL_S,
        stale_after_s: float | None = None,
        run_job: JobHandler | None = None,
    ) -> None:
        self._run_job = run_job
        """How a claimed job runs (`worker.jobs.run_job` unless given: train and eval jobs)."""
        self.studio = Studio(settings)
        self.queue = JobQueue(self.studio.db)
        self.registry = self.studio.policies
        self.worker_id = worker_id or default_worker_id()
        self.heartbeat_s = heartbeat_s or settings.worker_heartbeat_s
        self.stale_after_s = stale_after_s or settings.worker_stale_after_s
        self.poll_s = poll_s
        self.shutdown = threading.Event()
        self._current: JobContext | None = None
        self._deadline: threading.Timer | None = None
        self._signal_lock = threading.Lock()

    # -- the loop ----------------------------------------------------------------------
    def run(self, max_jobs: int | None = None, exit_when_idle: bool = False) -> int:
        """Run jobs until shut down (or `max_jobs` done, or the queue is empty if asked)."""
        done = 0
        while not self.shutdown.is_set() and (max_jobs is None or done < max_jobs):
            try:
                requeued = self.queue.requeue_stale(self.stale_after_s)
                if requeued:
                    print(f"[{self.worker_id}] queued again after their worker died: jobs {requeued}", flush=True)
                job = self.queue.claim(self.worker_id)
                # Idle means nothing queued and nothing running: a running job whose worker
                # dies comes back to the queue once its heartbeat is stale.
                if job is None and exit_when_idle and self.queue.unfinished() == 0:
                    break
            except Exception as error:
                if not is_disconnect(error):
                    raise
                # The queue's calls already waited out a short outage; a long one is
                # waited out here, so a worker outlives its database being down.
                print(f"[{self.worker_id}] database unreachable, waiting: {error}", flush=True)
                self.shutdown.wait(self.poll_s)
                continue
            if job is None:
                self.shutdown.wait(self.poll_s)
                continue
            try:
                self.run_job(job)
            except Exception as error:
                if not is_disconnect(error):
                    raise
                # Even the job's outcome could not be written. The row still says running,
                # its heartbeat goes stale, and a worker queues it again: it resumes from its
                # checkpoint rather than being lost with this worker.
                self._current = None
                print(f"[{self.worker_id}] job {job.id}: database unreachable, left for the queue: {error}", flush=True)
            done += 1
        return done

    def run_job(self, job: Job) -> None:
        if self._run_job is None:
            from worker.jobs import run_job as train_or_evaluate  # torch and the learners: once a job runs

            self._run_job = train_or_evaluate
        handler = self._run_job

        assert job.id is not None
        workdir = self.studio.settings.data_dir / "jobs" / f"job-{job.id:06d}"
        ctx = JobContext(job_id=job.id, workdir=workdir, queue=self.queue, storage=self.studio.storage)
        self._current = ctx
        if self.shutdown.is_set():  # asked to stop while claiming: stop at the job's first check
            ctx.stop.set()
        lost = threading.Event()
        beating = threading.Event()
        beater = threading.Thread(target=self._heartbeat, args=(ctx, lost, beating), daemon=True)
        beater.start()
        print(
            f"[{self.worker_id}] job {job.id}: {job.kind} {job.config.get('algo', '')} (attempt {job.attempts})",
            flush=True,
        )
        try:
            outcome = handler(job, ctx, self.studio, self.registry)
        except JobCancelledError:
            outcome = None
        except Exception as error:
            beating.set()
            beater.join()
            if self.shutdown.is_set() and is_disconnect(error):
                # A call of the job's gave up on the database because the worker is stopping:
                # not the job's failure. `run` leaves it running for the queue.
                self._current = None
                raise
            if not lost.is_set():
                self.queue.fail(job.id, error)
            print(f"[{self.worker_id}] job {job.id} failed: {error}", flush=True)
            self._current = None
            return
        beating.set()
        beater.join()
        self._current = None
        if lost.is_set():
            print(f"[{self.worker_id}] job {job.id} was taken away (re-queued after a stall)", flush=True)
        elif outcome is None and self.shutdown.is_set():
            self._requeue(job.id)
        elif outcome is None:
            self.queue.mark_cancelled(job.id)
            print(f"[{self.worker_id}] job {job.id} cancelled", flush=True)
        else:
            self.queue.succeed(job.id, **outcome)
            print(f"[{self.worker_id}] job {job.id} succeeded {outcome.get('policy_id') or ''}", flush=True)

    def _heartbeat(self, ctx: JobContext, lost: threading.Event, done: threading.Event) -> None:
        while not done.wait(self.heartbeat_s):
            try:
                if self.queue.heartbeat(ctx.job_id, self.worker_id):
                    ctx.stop.set()  # the user cancelled
            except JobConflictError:
                lost.set()
                ctx.stop.set()
                return
            except Exception as error:  # the database is away for longer: try again next beat
                print(f"[{self.worker_id}] heartbeat failed: {error}", flush=True)

    def _requeue(self, job_id: int) -> None:
        self.queue.requeue(job_id, f"worker {self.worker_id} shut down: queued again (resumes from its checkpoint)")
        print(f"[{self.worker_id}] job {job_id} put back in the queue", flush=True)

    # -- signals -------------------------------------------------------------------------
    def stop(self, signum: int | None = None, frame: FrameType | None = None) -> None:
        """Stop the job at its next check, and the loop after it; database calls waiting
        for the database to come back give up at once."""
        self.shutdown.set()
        self.studio.db.shutting_down.set()
        if self._current is not None:
            self._current.stop.set()

    def _on_signal(self, signum: int | None = None, frame: FrameType | None = None) -> None:
        with self._signal_lock:  # from the main thread's handler and from `_watch_signals`
            if self._deadline is None:  # armed first: nothing the stop does can keep it from firing
                self._deadline = threading.Timer(STOP_DEADLINE_S, self._stop_now)
                self._deadline.daemon = True
                self._deadline.start()
                faulthandler.dump_traceback_later(STOP_DEADLINE_S + LAST_RESORT_S, exit=True)
        self.stop(signum, frame)

    def _watch_signals(self, wakeup: int) -> None:
        """Begin the stop from a thread of its own. Python runs signal handlers in the main
        thread between bytecodes, so a main thread blocked in C (SQLite waiting out another
        process's lock for its 10 s busy timeout, a socket) would run `_on_signal` only
        afterwards; the signal's byte on the wakeup fd arrives at once."""
        while received := os.read(wakeup, 16):
            if any(number in (signal.SIGINT, signal.SIGTERM) for number in received):
                self._on_signal()

    def _stop_now(self) -> None:
        """The stop took too long: exit at once. A job still held stays running in the
        queue; its heartbeat goes stale and the next worker queues it again."""
        current = self._current
        held = f"job {current.job_id} did not stop in time: left for the queue" if current else "did not stop in time"
        # os.write, not print: the main thread, stuck, may hold sys.stdout's lock.
        os.write(sys.stdout.fileno(), f"[{self.worker_id}] {held}; exiting\n".encode())
        os._exit(STOP_DEADLINE_EXIT_STATUS)

    def install_signal_handlers(self) -> None:
        """Ctrl-C and SIGTERM stop the worker, within `STOP_DEADLINE_S` whatever happens
        (main thread only: it owns the signal handlers)."""
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)
        wakeup, write_end = os.pipe()
        os.set_blocking(write_end, False)
        signal.set_wakeup_fd(write_end, warn_on_full_buffer=False)
        threading.Thread(target=self._watch_signals, args=(wakeup,), daemon=True, name="signals").start()

    def disarm_stop_deadline(self) -> None:
        """The stop finished: nothing is left for the deadline to cut short."""
        if self._deadline is not None:
            self._deadline.cancel()
            faulthandler.cancel_dump_traceback_later()

    def close(self) -> None:
        self.studio.close()


def run_worker(
    settings: Settings,
    worker_id: str | None = None,
    max_jobs: int | None = None,
    exit_when_idle: bool = False,
    run_job: JobHandler | None = None,
) -> int:
    worker = Worker(settings, worker_id, run_job=run_job)
    worker.install_signal_handlers()
    print(f"worker {worker.worker_id} waiting for jobs (data in {settings.data_dir})", flush=True)
    try:
        return worker.run(max_jobs=max_jobs, exit_when_idle=exit_when_idle)
    finally:
        worker.close()
        worker.disarm_stop_deadline()
