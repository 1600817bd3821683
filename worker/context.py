"""What a running job sees of the world: its config, folder, and the queue to report to."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

from app.job_queue import JobQueue


class JobCancelledError(Exception):
    """Raised inside a job when its cancellation was requested (the worker marks it)."""


@dataclass
class JobContext:
    job_id: int
    workdir: Path
    """The job's own folder: checkpoints live here, so a resumed job finds them."""
    queue: JobQueue | None
    """None outside a worker (benchmarks, experiments in-process): reports go nowhere."""
    stop: threading.Event = field(default_factory=threading.Event)
    """Set by the heartbeat when the user asked to cancel (or the job was taken away)."""

    @property
    def checkpoint_dir(self) -> Path:
        return self.workdir / "checkpoint"

    def report(self, timesteps: int, progress: float, **values: float) -> None:
        if self.queue is not None:
            self.queue.report(self.job_id, timesteps, progress, values)

    def log(self, message: str, level: str = "info") -> None:
        if self.queue is not None:
            self.queue.log(self.job_id, message, level)

    def should_stop(self) -> bool:
        return self.stop.is_set()

    def raise_if_cancelled(self) -> None:
        if self.stop.is_set():
            raise JobCancelledError(f"job {self.job_id} was cancelled")
