"""The operator taking over a running policy from the studio: the latest command, and when it counts.

The studio forwards the operator's controller as `takeover` messages
(`robot.agent.protocol.Takeover`), from the network thread; the control loop asks
`OperatorTakeover.state` once a step. The operator drives while the dead-man is held and
the latest takeover message is fresh (under `TakeoverLimits.stale_s` old); a release, or
silence for `stale_s` (the browser, the studio or the network went quiet), hands back to
the policy at the next step. Either way the command goes through the same safety layer.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from robot.agent.protocol import Takeover


@dataclass(frozen=True)
class TakeoverLimits:
    stale_s: float = 0.25
    """A takeover with no message for this long hands back to the policy: the teleop
    session's stale input (`app/teleop/mapping.py`, `StickMapping.stale_input_s`). The
    browser resends a held command every 50 ms, so five in a row must go missing."""
    max_change_per_step: float = 0.08
    """Largest change of an operator's action value per control step, as capture's
    (`StickMapping.max_change_per_step`): 0 to full in 12 steps (0.4 s at 30 Hz), so taking
    over from a policy going the other way ramps instead of jerking the motors."""

    def __post_init__(self) -> None:
        if not (self.stale_s > 0 and math.isfinite(self.stale_s)):
            raise ValueError(f"stale_s must be a positive number of seconds, not {self.stale_s}")
        if not (0 < self.max_change_per_step <= 2):
            raise ValueError(f"max_change_per_step must be in (0, 2], not {self.max_change_per_step}")


def rate_limited(previous: list[float], target: list[float], max_change: float) -> list[float]:
    """Move each value of `previous` towards `target` by at most `max_change`: the ramp of
    a takeover here, and of every stick in capture (`app.teleop.mapping` uses this one)."""
    return [p + max(-max_change, min(max_change, t - p)) for p, t in zip(previous, target, strict=True)]


@dataclass(frozen=True)
class TakeoverState:
    """What the operator asks for at one step."""

    action: list[float] | None
    """The operator's target action (before rate limiting), or None: the policy drives."""
    why_not: str
    """When `action` is None: `released` (held false, or never held) or `stale`."""


class OperatorTakeover:
    """The latest takeover of the run in progress. Thread-safe: `offer` comes from the
    network thread, `state` from the control loop."""

    def __init__(self, limits: TakeoverLimits | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.limits = limits or TakeoverLimits()
        self.clock = clock
        self._lock = threading.Lock()
        self._run_id: int | None = None
        self._action_size = 0
        self._held = False
        self._action: list[float] = []
        self._at = -math.inf

    def begin(self, run_id: int, action_size: int) -> None:
        """A run starts: takeovers for it are taken from now on (the policy drives first)."""
        with self._lock:
            self._run_id, self._action_size = run_id, action_size
            self._held, self._action, self._at = False, [], -math.inf

    def end(self) -> None:
        """The run ended: later takeovers are refused."""
        with self._lock:
            self._run_id, self._held, self._action = None, False, []

    def offer(self, message: Takeover) -> str | None:
        """Take the operator's latest command; the reason it is refused (and ignored), or None."""
        with self._lock:
            if self._run_id is None:
                return f"takeover for run {message.run_id} refused: no run is in progress"
            if message.run_id != self._run_id:
                return f"takeover for run {message.run_id} refused: run {self._run_id} is in progress"
            if message.held and len(message.action) != self._action_size:
                return (
                    f"takeover for run {message.run_id} refused: {len(message.action)} action values, "
                    f"the policy has {self._action_size}"
                )
            # Finite and within [-1, 1] is the message's own check (protocol.ActionValue);
            # checked again here since a caller may build a Takeover without validation.
            if message.held and not all(math.isfinite(v) and -1.0 <= v <= 1.0 for v in message.action):
                return f"takeover for run {message.run_id} refused: action values must be finite, in [-1, 1]"
            self._held = message.held
            self._action = [float(v) for v in message.action] if message.held else []
            self._at = self.clock()
            return None

    def state(self) -> TakeoverState:
        with self._lock:
            if not self._held:
                return TakeoverState(None, "released")
            if self.clock() - self._at > self.limits.stale_s:
                return TakeoverState(None, "stale")
            return TakeoverState(list(self._action), "")
