"""The safety layer: independent of the policy, between it and the motors.

It clamps every command to the robot's speed and acceleration limits, and stops the
robot on an e-stop, a missed control deadline (the watchdog), the subject out of frame
for over `lost_subject_s`, the studio lost (when so configured) and the maximum run
time. It never trusts the policy: a NaN action stops the robot too.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from robot.config import TaskConfig
from robot.dynamics import DriveCommand


@dataclass(frozen=True)
class SafetyLimits:
    max_speed_m_s: float = 0.5
    max_yaw_rate_rad_s: float = 1.5
    max_pan_rate_rad_s: float = 1.0
    max_tilt_rate_rad_s: float = 1.0
    max_accel_m_s2: float = 2.0
    """Forward acceleration (and braking) per command change; full speed in 0.25 s."""
    max_yaw_accel_rad_s2: float = 12.0
    max_turret_accel_rad_s2: float = 12.0
    deadline_periods: float = 3.0
    """The watchdog stops the robot when the loop sends no command for this many control
    periods (100 ms at 30 Hz): a stalled loop, a hung driver. A busy machine's delays are
    for the agent's priority to absorb (`robot.priority`), not for a longer deadline: a
    watchdog that relaxed as the machine got busier would fail exactly when it is needed."""
    deadline_s: float | None = None
    """A fixed deadline instead, whatever the control rate (`dolly agent --deadline-ms`)."""
    lost_subject_s: float = 1.0
    stop_on_studio_lost: bool = True

    def deadline_for(self, dt_s: float) -> float:
        """The watchdog's deadline for a loop with control period `dt_s`."""
        return self.deadline_s if self.deadline_s is not None else self.deadline_periods * dt_s

    @classmethod
    def for_robot(cls, config: TaskConfig | None = None, **changes: float | bool | None) -> SafetyLimits:
        robot = (config or TaskConfig()).robot
        values: dict[str, float | bool | None] = {
            "max_speed_m_s": robot.max_speed_m_s,
            "max_yaw_rate_rad_s": robot.max_yaw_rate_rad_s,
            "max_pan_rate_rad_s": robot.max_pan_rate_rad_s,
            "max_tilt_rate_rad_s": robot.max_tilt_rate_rad_s,
        }
        values.update(changes)
        return cls(**values)  # type: ignore[arg-type]


@dataclass(frozen=True)
class SafetyEventRecord:
    event: str
    """One of `robot.agent.protocol.SAFETY_EVENTS`."""
    detail: str
    stops: bool


def _limit(value: float, previous: float, limit: float, max_change: float) -> float:
    value = max(-limit, min(limit, value))
    return max(previous - max_change, min(previous + max_change, value))


class SafetyLayer:
    """Per run: `begin`, then every step `filter` the command and `check` the shot."""

    def __init__(self, limits: SafetyLimits, dt_s: float) -> None:
        self.limits, self.dt_s = limits, dt_s
        self._estop = threading.Event()
        self._stop_reason: SafetyEventRecord | None = None
        self._lock = threading.Lock()
        self.begin(60.0)

    def begin(self, max_seconds: float) -> None:
        self._previous = DriveCommand(0.0, 0.0)
        self._started = time.monotonic()
        self._max_seconds = max_seconds
        self._unseen_since: float | None = None
        self._estop.clear()
        with self._lock:
            self._stop_reason = None

    # -- stops from outside the loop (any thread) ----------------------------------------
    def request_stop(self, event: str, detail: str) -> None:
        with self._lock:
            if self._stop_reason is None:
                self._stop_reason = SafetyEventRecord(event, detail, True)
        self._estop.set()

    @property
    def stop_requested(self) -> SafetyEventRecord | None:
        with self._lock:
            return self._stop_reason

    def wait_for_stop(self, timeout_s: float) -> bool:
        """Sleep up to `timeout_s`, waking at once on a stop request (the loop's pacing)."""
        return self._estop.wait(timeout_s)

    # -- every step ------------------------------------------------------------------
    def filter(self, command: DriveCommand) -> tuple[DriveCommand, SafetyEventRecord | None]:
        """The command clamped to the speed and acceleration limits; a `clamped` event when
        the policy asked for more than the limits allow (the command is still sent)."""
        values = tuple(command)
        if not all(math.isfinite(v) for v in values):
            self.request_stop("watchdog", f"the policy produced a non-finite command {list(values)}")
            return DriveCommand(0.0, 0.0), self.stop_requested
        lim, prev, dt = self.limits, self._previous, self.dt_s
        safe = DriveCommand(
            _limit(command.speed_m_s, prev.speed_m_s, lim.max_speed_m_s, lim.max_accel_m_s2 * dt),
            _limit(command.yaw_rate_rad_s, prev.yaw_rate_rad_s, lim.max_yaw_rate_rad_s, lim.max_yaw_accel_rad_s2 * dt),
            _limit(
                command.pan_rate_rad_s, prev.pan_rate_rad_s, lim.max_pan_rate_rad_s, lim.max_turret_accel_rad_s2 * dt
            ),
            _limit(
                command.tilt_rate_rad_s, prev.tilt_rate_rad_s, lim.max_tilt_rate_rad_s, lim.max_turret_accel_rad_s2 * dt
            ),
        )
        self._previous = safe
        event = None
        if any(abs(a - b) > 1e-9 for a, b in zip(safe, command, strict=True)):
            asked = ", ".join(f"{v:.3f}" for v in command)
            sent = ", ".join(f"{v:.3f}" for v in safe)
            event = SafetyEventRecord("clamped", f"asked ({asked}), sent ({sent})", False)
        return safe, event

    def check(self, subject_visible: bool, now: float | None = None) -> SafetyEventRecord | None:
        """A reason to stop now, or None."""
        now = time.monotonic() if now is None else now
        requested = self.stop_requested
        if requested is not None:
            return requested
        if subject_visible:
            self._unseen_since = None
        elif self._unseen_since is None:
            self._unseen_since = now
        elif now - self._unseen_since > self.limits.lost_subject_s:
            self.request_stop("subject_lost", f"the subject was out of frame for over {self.limits.lost_subject_s:g} s")
        if now - self._started >= self._max_seconds:
            self.request_stop("max_time", f"the run reached its limit of {self._max_seconds:g} s")
        return self.stop_requested


class Watchdog:
    """A thread that calls `on_expire` when the loop does not `feed` it within the deadline.

    It acts on the robot directly (`RobotBackend.stop` is thread-safe), so a loop stuck
    in a slow policy or a hung driver still stops the robot.
    """

    def __init__(self, deadline_s: float, on_expire: Callable[[float], None]) -> None:
        self.deadline_s, self.on_expire = deadline_s, on_expire
        self._fed = time.monotonic()
        self._armed = False
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="watchdog", daemon=True)
        self._thread.start()

    def arm(self) -> None:
        self._fed = time.monotonic()
        self._armed = True

    def feed(self) -> None:
        self._fed = time.monotonic()

    def disarm(self) -> None:
        self._armed = False

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=1.0)

    def _watch(self) -> None:
        while not self._done.wait(self.deadline_s / 4):
            late = time.monotonic() - self._fed
            if self._armed and late > self.deadline_s:
                self._armed = False
                self.on_expire(late)
