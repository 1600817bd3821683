"""The safety layer, independent of the policy: clamps, stops, the watchdog."""

from __future__ import annotations

import threading
import time

import pytest

from robot.agent.safety import SafetyLayer, SafetyLimits, Watchdog
from robot.dynamics import DriveCommand

DT = 1 / 30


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
    threading.Timer(0.05, safety.request_stop, ("estop", "from the studio")).start()
    started = time.monotonic()
    assert safety.wait_for_stop(5.0)
    assert time.monotonic() - started < 1.0
    assert safety.check(True).event == "estop"


def test_the_first_stop_reason_is_kept():
    safety = SafetyLayer(SafetyLimits(), DT)
    safety.request_stop("watchdog", "late")
    safety.request_stop("estop", "pressed")
    assert safety.stop_requested.event == "watchdog"
    safety.begin(60)
    assert safety.stop_requested is None


def test_the_watchdog_fires_when_the_loop_is_not_fed_and_not_when_it_is():
    fired: list[float] = []
    dog = Watchdog(0.1, fired.append)
    try:
        dog.arm()
        for _ in range(10):
            time.sleep(0.03)
            dog.feed()
        assert fired == []
        time.sleep(0.4)
        assert len(fired) == 1 and fired[0] > 0.1
        dog.disarm()
    finally:
        dog.close()
