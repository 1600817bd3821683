"""A take whose storage fails: the teleop session's side of a flush that cannot be written.

A flush that fails does not end the session: the take pauses with every step kept in
memory, the client is told once (an `error` with `about: "flush"`), the flush is tried again
every `STORAGE_RETRY_S` on the session's clock, and the take resumes when one succeeds
(docs/protocol.md, "Recording states").
"""

from __future__ import annotations

import logging

from app.library.recorder import Recorder
from app.teleop import protocol as p

STORAGE_RETRY_S = 1.0
"""While a take cannot be written, its flush is tried again this often (server clock,
seconds): it resumes within a second of the folder coming back, and a failing disk or
bucket is asked once a second, not 30 times."""

log = logging.getLogger(__name__)


class StorageOutage:
    """Whether the take in progress can be written, and when to try again."""

    def __init__(self) -> None:
        self.error: str | None = None
        """Why the take in progress cannot be written, until a flush succeeds again."""
        self.retry_at = 0.0

    def due(self, now: float) -> bool:
        """Is a retry due now (there is an outage, and its wait is over)?"""
        return self.error is not None and now >= self.retry_at

    def failed(self, now: float, error: Exception, demo_id: int | None) -> p.Error | None:
        """A flush failed: the client's notice the first time, None while it goes on failing."""
        first = self.error is None
        self.error = str(error)
        self.retry_at = now + STORAGE_RETRY_S
        if not first:
            log.debug("teleop: flushing demo %s failed again: %s", demo_id, error)
            return None
        log.warning(
            "teleop: flushing demo %s failed (%s); the take is paused, nothing recorded is lost, retrying every %.0f s",
            demo_id,
            error,
            STORAGE_RETRY_S,
        )
        return p.Error(
            message=(
                f"The take is paused: saving it failed ({error}). Nothing recorded is lost; "
                "it resumes when the data folder can be written again."
            ),
            about="flush",
        )

    def retry(self, now: float, recorder: Recorder | None) -> None:
        """Flush the take again: the outage ends if it succeeds (or there is no take left)."""
        if recorder is None:
            self.clear()
            return
        try:
            recorder.flush()
        except Exception as error:
            self.failed(now, error, recorder.demo_id)  # told once already
            return
        log.info("teleop: demo %s flushed again; the take goes on (%d steps kept)", recorder.demo_id, recorder.length)
        self.clear()

    def clear(self) -> None:
        self.error = None
        self.retry_at = 0.0
