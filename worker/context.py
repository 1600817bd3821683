"""What a running job sees of the world: its config, folder, the queue to report to, and
the names of the phases it reports (`JobPhaseName`)."""

from __future__ import annotations

import json
import shutil
import tempfile
import threading
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core.storage import Storage
from app.jobs.queue import JobQueue
from app.models import JobPhase, JobPhaseName, utc_now

__all__ = ["CHECKPOINT_STATE", "PHASE_WRITE_S", "JobCancelledError", "JobContext", "JobPhaseName"]
"""`JobPhaseName` is the vocabulary of `JobContext.phase` (the queue's, which the Jobs page
shows), re-exported so that a job's code takes what it reports from its context alone."""

CHECKPOINT_STATE = "state.json"
"""Written last into the checkpoint folder: its presence means the checkpoint is whole."""
PHASE_WRITE_S = 0.5
"""A counted phase writes its count at most this often (the batched evaluation ends
episodes by the dozen in one step), and always its last."""


class JobCancelledError(Exception):
    """Raised inside a job when its cancellation was requested (the worker marks it)."""


@dataclass
class JobContext:
    job_id: int
    workdir: Path
    """The job's own folder on this machine: checkpoints live here, so a resumed job finds them."""
    queue: JobQueue | None
    """None outside a worker (benchmarks, experiments in-process): reports go nowhere."""
    stop: threading.Event = field(default_factory=threading.Event)
    """Set by the heartbeat when the user asked to cancel (or the job was taken away), and
    by the worker when it is told to stop. The learners check it at every env step (BC:
    every epoch; GAIL: every generator step), evaluations after every episode, so a job
    notices within a fraction of a second, plus a PPO update at most. The worker's stop
    deadline (`worker.runner.STOP_DEADLINE_S`) bounds whatever takes longer."""
    storage: Storage | None = None
    """The studio's storage. When it is remote (S3), every checkpoint is also uploaded there
    (`checkpoint_key`) and fetched again at resume, so a worker on another machine takes the
    job up where it stopped; a local storage (or None) keeps checkpoints in `workdir` alone."""
    _phase: JobPhase | None = field(default=None, init=False, repr=False)
    _phase_written_at: float = field(default=0.0, init=False, repr=False)

    @property
    def checkpoint_dir(self) -> Path:
        return self.workdir / "checkpoint"

    @property
    def checkpoint_key(self) -> str:
        """Where a remote storage keeps the job's newest checkpoint: the folder as one zip."""
        return f"jobs/job-{self.job_id:06d}/checkpoint.zip"

    def _remote_storage(self) -> Storage | None:
        if self.storage is None or self.storage.local_path(self.checkpoint_key) is not None:
            return None
        return self.storage

    def commit_checkpoint(self, state: dict[str, Any]) -> None:
        """Mark the checkpoint the learner wrote into `checkpoint_dir` as whole (`state.json`,
        replaced atomically, last); then, with a remote storage, upload the folder as one
        object, so that the store holds the previous checkpoint or this one, never a mix."""
        folder = self.checkpoint_dir
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f"{CHECKPOINT_STATE}.tmp"
        tmp.write_text(json.dumps(state))
        tmp.replace(folder / CHECKPOINT_STATE)
        storage = self._remote_storage()
        if storage is None:
            return
        with tempfile.TemporaryDirectory(dir=self.workdir, prefix=".upload-") as work:
            archive = Path(work) / "checkpoint.zip"
            # Stored, not deflated: the SB3 zips inside are compressed already.
            with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_STORED) as out:
                for path in sorted(folder.rglob("*")):
                    if path.is_file() and not path.name.endswith(".tmp"):
                        out.write(path, path.relative_to(folder).as_posix())
            storage.put_file(self.checkpoint_key, archive)

    def restore_checkpoint(self) -> bool:
        """Fetch the job's newest checkpoint from a remote storage into `checkpoint_dir`
        (replacing what this machine had); True when there was one. With a local storage
        the checkpoint is already in `workdir`: nothing to do."""
        storage = self._remote_storage()
        if storage is None or not storage.exists(self.checkpoint_key):
            return False
        self.workdir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=self.workdir, prefix=".restore-") as work:
            archive, fresh = Path(work) / "checkpoint.zip", Path(work) / "checkpoint"
            storage.get_file(self.checkpoint_key, archive)
            with zipfile.ZipFile(archive) as zipped:
                zipped.extractall(fresh)  # our own upload; extractall keeps names inside `fresh` anyway
            if not (fresh / CHECKPOINT_STATE).is_file():
                return False
            if self.checkpoint_dir.exists():
                shutil.rmtree(self.checkpoint_dir)
            fresh.replace(self.checkpoint_dir)
        return True

    def report(self, timesteps: int, progress: float, **values: float) -> None:
        if self.queue is not None:
            self.queue.report(self.job_id, timesteps, progress, values)

    def phase(self, name: JobPhaseName, total: int | None = None, unit: str = "") -> None:
        """Begin a phase of the job (the Jobs page shows it); a counted one (`total`) says
        how far along it is through `advance`."""
        self._phase = JobPhase(name=name, done=0, total=total, unit=unit, started_at=utc_now())
        self._write_phase()

    def advance(self, done: int) -> None:
        """The current phase has done `done` of its `total`."""
        phase = self._phase
        if phase is None or done == phase.done:
            return
        phase.done = done
        if done == phase.total or time.monotonic() - self._phase_written_at >= PHASE_WRITE_S:
            self._write_phase()

    def _write_phase(self) -> None:
        self._phase_written_at = time.monotonic()
        if self.queue is not None and self._phase is not None:
            self.queue.set_phase(self.job_id, self._phase)

    def log(self, message: str, level: str = "info") -> None:
        if self.queue is not None:
            self.queue.log(self.job_id, message, level)

    def should_stop(self) -> bool:
        return self.stop.is_set()

    def raise_if_cancelled(self) -> None:
        if self.stop.is_set():
            raise JobCancelledError(f"job {self.job_id} was cancelled")
