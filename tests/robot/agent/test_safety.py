"""The safety layer, independent of the policy: clamps, stops, the watchdog."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable

import pytest

from robot.agent.safety import SafetyLayer, SafetyLimits, Watchdog
from robot.dynamics import DriveCommand

DT = 1 / 30


def wait_until(check: Callable[[], object], timeout_s: float = 60.0) -> None:
    """Until `check()` is true; the deadline only matters when the test fails."""
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, "timed out waiting"
        time.sleep(0.01)


def test_commands_are_clamped_to_speed_and_acceleration_limits():
    safety = SafetyLayer(SafetyLimits(), DT)
    first, event = safety.filter(DriveCommand(5.0, -9.0))
    # From standstill: one period of 2 m/s^2 and 12 rad/s^2, whatever the policy asked.
    assert first.speed_m_s == pytest.approx(2.0 * DT)
    assert first.yaw_rate_rad_s == pytest.approx(-12.0 * DT)
    assert event is not None and event.event == "clamped" and not event.stops
    for _ in range(60):
        command, _ = safety.filter(DriveCommand(5.0, -9.0))
    assert command.speed_m_s == pytest.approx(0.5) and command.yaw_rate_rad_s == pytest.approx(-1.5)
    gentle, event = safety.filter(DriveCommand(0.49, -1.45))
    assert event is None and gentle == DriveCommand(0.49, -1.45)


def test_a_non_finite_command_stops_the_robot():
    safety = SafetyLayer(SafetyLimits(), DT)
    command, event = safety.filter(DriveCommand(float("nan"), 0.0))
    assert command == DriveCommand(0.0, 0.0)
    assert event is not None and event.stops and "non-finite" in event.detail


def test_losing_the_subject_for_over_a_second_stops_the_run():
    safety = SafetyLayer(SafetyLimits(), DT)
    safety.begin(max_seconds=60)
    now = time.monotonic()
    assert safety.check(False, now) is None
    assert safety.check(True, now + 0.9) is None  # seen again: the clock restarts
    assert safety.check(False, now + 1.0) is None
    assert safety.check(False, now + 1.9) is None
    stop = safety.check(False, now + 2.05)
    assert stop is not None and stop.event == "subject_lost"


def test_the_run_stops_at_its_maximum_time():
    safety = SafetyLayer(SafetyLimits(), DT)
    safety.begin(max_seconds=2.0)
    stop = safety.check(True, time.monotonic() + 2.01)
    assert stop is not None and stop.event == "max_time"


def test_an_estop_from_another_thread_wakes_the_loop_at_once():
    safety = SafetyLayer(SafetyLimits(), DT)
    safety.begin(60)
    assert not safety.wait_for_stop(0.0)  # no stop requested: the loop sleeps on
    patience_s = 60.0
    threading.Timer(0.05, safety.request_stop, ("estop", "from the studio")).start()
    started = time.monotonic()
    assert safety.wait_for_stop(patience_s)
    # Woken by the request, not at the end of its sleep: the bound is half the sleep, which
    # no machine is slow enough to reach (only a broken wake-up waits the whole minute).
    assert time.monotonic() - started < patience_s / 2
    assert safety.check(True).event == "estop"


def test_the_first_stop_reason_is_kept():
    safety = SafetyLayer(SafetyLimits(), DT)
    safety.request_stop("watchdog", "late")
    safety.request_stop("estop", "pressed")
    assert safety.stop_requested.event == "watchdog"
    safety.begin(60)
    assert safety.stop_requested is None


def test_the_watchdog_fires_when_the_loop_is_not_fed_and_not_when_it_is():
    # Fed every 10 ms against a 0.5 s deadline: a busy machine delays a feed by far less.
    deadline_s = 0.5
    fired: list[float] = []
    dog = Watchdog(deadline_s, fired.append)
    try:
        dog.arm()
        fed_at = [time.monotonic()]
        while fed_at[-1] - fed_at[0] < 3 * deadline_s:
            time.sleep(0.01)
            dog.feed()
            fed_at.append(time.monotonic())
        longest_gap_s = max(b - a for a, b in itertools.pairwise(fed_at))
        # It never fires while it is fed in time (should this machine ever stall the feeding
        # for longer than the deadline, firing is then the right answer, not a failure).
        assert fired == [] or longest_gap_s > deadline_s
        fired.clear()
        dog.arm()  # the loop stalls from here
        wait_until(lambda: fired)
        assert fired[0] > deadline_s  # late by more than the deadline, as measured by the dog
        time.sleep(2 * deadline_s)  # still not fed: it must not fire again (it disarmed itself)
        assert len(fired) == 1
    finally:
        dog.close()
