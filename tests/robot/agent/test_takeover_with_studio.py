"""Taking over a running robot from the studio: the real agent (twin backend) and a real
studio on loopback, the operator's input through `/ws/robots/{id}/takeover` as the Robot
page sends it."""

from __future__ import annotations

import itertools
import json
import time

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from robot.agent.safety import SafetyLimits
from tests.robot.agent import test_agent_with_studio as with_studio
from tests.robot.agent.test_agent_with_studio import add_policy, deploy, finished_run, register, robot, wait_until

# The real studio and agent of the agent's tests, as fixtures here too.
studio = with_studio.studio
start_agent = with_studio.start_agent

HELD_FORWARD = {"type": "input", "axes": [0, -1, 0, 0], "buttons": [0, 0, 0, 0, 1], "t": 0, "source": "gamepad"}
"""The left stick full up with LB held: full throttle, as the page sends it."""


def takeover_url(studio, robot_id: int) -> str:
    return studio.url.replace("http", "ws", 1) + f"/ws/robots/{robot_id}/takeover"


def test_an_operator_takes_over_a_running_robot_through_its_safety_layer_and_the_run_logs_it(
    studio, start_agent, base_policy_folder
):
    robot_id, token = register(studio)
    # The robot's safety layer allows half its top speed: full throttle must come out clamped. A
    # patient watchdog and subject-lost time: the test is about who drives, on a busy machine.
    limits = SafetyLimits.for_robot(max_speed_m_s=0.25, deadline_s=30.0, lost_subject_s=60.0)
    agent = start_agent(studio, token, limits=limits)
    wait_until(lambda: robot(studio, robot_id)["online"])
    deploy(studio, robot_id, add_policy(studio, base_policy_folder))
    sent: list = []
    send_action = agent.backend.send_action
    agent.backend.send_action = lambda command: (sent.append(command), send_action(command))[-1]

    with connect(takeover_url(studio, robot_id)) as ws:  # no run yet: refused, with the reason
        ws.send(json.dumps(HELD_FORWARD))
        assert "no run in progress" in json.loads(ws.recv(timeout=30))["message"]
    body = {"start": "P3", "seed": 1, "max_seconds": 30, "frame_hz": 0}
    code, run = studio.api("POST", f"/api/robots/{robot_id}/run", body)
    assert code == 201, run
    wait_until(lambda: studio.api("GET", f"/api/runs/{run['id']}")[1]["steps"] > 5)  # with its series: live

    with connect(takeover_url(studio, robot_id)) as ws:
        # Hold until the robot has driven 20 steps for the operator, however long a busy machine
        # takes; meanwhile resend the held pad every 50 ms, as the page does (pacing, not waiting).
        deadline = time.monotonic() + 120
        sends = 0
        while sends % 10 or operator_steps(studio, run["id"]) < HELD_STEPS:
            assert time.monotonic() < deadline, "the takeover never drove the robot"
            ws.send(json.dumps(HELD_FORWARD))
            sends += 1
            time.sleep(0.05)
        # Then silence, the socket still open (a frozen tab): stale after 250 ms, the policy drives.
        wait_until(lambda: takeovers_of(studio, run["id"]))
        handed_back_at = len(sent)
        wait_until(lambda: len(sent) > handed_back_at + 10)
    studio.api("POST", f"/api/robots/{robot_id}/estop", {"reason": "test over"})
    done = finished_run(studio, run["id"])

    [takeover] = done["takeovers"]
    assert takeover["reason"] == "stale" and takeover["steps"] >= HELD_STEPS
    assert done["operator_steps"] == takeover["steps"] and 0 < done["operator_share"] < 1
    assert all(e.get("kind") != "takeover" for e in done["safety_events"])  # listed apart from safety's
    real = done["series"]["real"]
    first, last = takeover["started_step"], takeover["ended_step"]
    drivers = real["driver"]
    assert set(drivers[first - 1 : last]) == {"operator"}
    assert drivers[first - 2] == "policy" and set(drivers[last:]) == {"policy"}
    # The operator's full throttle, ramped 0.08 a step, then clamped to the safety layer's 0.25 m/s.
    throttle = [action[0] for action in real["action"][first - 1 : last]]
    assert all(b - a <= 0.08 + 1e-6 for a, b in itertools.pairwise(throttle))
    assert throttle[-1] == pytest.approx(0.5, abs=1e-6)
    assert max(command.speed_m_s for command in sent) <= 0.25 + 1e-9
    assert sum(abs(command.speed_m_s - 0.25) < 1e-9 for command in sent) >= 3


HELD_STEPS = 20


def operator_steps(studio, run_id: int) -> int:
    """The steps of the run so far that the operator drove (its live series)."""
    return studio.api("GET", f"/api/runs/{run_id}")[1]["series"]["real"]["driver"].count("operator")


def takeovers_of(studio, run_id: int) -> list[dict]:
    return studio.api("GET", f"/api/runs/{run_id}?include_series=false")[1]["takeovers"]


def test_a_takeover_from_another_origin_is_refused_at_the_handshake(studio):
    robot_id, _ = register(studio)
    with pytest.raises(InvalidStatus) as refused:
        connect(takeover_url(studio, robot_id), origin="http://evil.example")  # type: ignore[arg-type]
    assert refused.value.response.status_code == 403
