"""The operator taking over a running policy on the agent: the messages, who drives each
step, the ramp and the safety layer, release and staleness."""

from __future__ import annotations

import itertools

import pytest

from robot.agent.control import ControlLoop
from robot.agent.policy import OnnxPolicy, RobotProfile
from robot.agent.protocol import (
    ProtocolError,
    Run,
    Takeover,
    TakeoverEvent,
    Telemetry,
    parse_agent_message,
    parse_studio_message,
)
from robot.agent.safety import SafetyLimits
from robot.agent.takeover import OperatorTakeover, TakeoverLimits, TakeoverState
from robot.agent.twin import TwinRobot


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_the_takeover_messages_serialise_and_parse_back_and_bad_ones_are_refused():
    order = Takeover(run_id=3, held=True, action=[0.5, -1.0])
    assert parse_studio_message(order.model_dump_json()) == order
    event = TakeoverEvent(run_id=3, event="end", step=40, t=1.3, steps=30, reason="stale")
    assert parse_agent_message(event.model_dump_json()) == event
    for bad in ('{"type":"takeover","run_id":3,"held":true,"action":[1.5,0]}', '{"type":"takeover","run_id":3}'):
        with pytest.raises(ProtocolError):
            parse_studio_message(bad)
    with pytest.raises(ProtocolError):  # not finite
        parse_studio_message('{"type":"takeover","run_id":3,"held":true,"action":[NaN,0]}')


def test_a_takeover_counts_only_for_its_run_with_the_policys_fields_while_fresh():
    clock = FakeClock()
    takeover = OperatorTakeover(TakeoverLimits(stale_s=0.25), clock)
    assert "no run is in progress" in takeover.offer(Takeover(run_id=1, held=True, action=[0, 0]))
    takeover.begin(run_id=1, action_size=2)
    assert "run 1 is in progress" in takeover.offer(Takeover(run_id=2, held=True, action=[0, 0]))
    assert "the policy has 2" in takeover.offer(Takeover(run_id=1, held=True, action=[0, 0, 0, 0]))
    assert takeover.state().action is None  # refused ones changed nothing
    assert takeover.offer(Takeover(run_id=1, held=True, action=[0.3, -0.2])) is None
    assert takeover.state().action == [0.3, -0.2]
    clock.now += 0.3
    assert takeover.state() == TakeoverState(None, "stale")
    assert takeover.offer(Takeover(run_id=1, held=False)) is None
    assert takeover.state().why_not == "released"
    takeover.end()
    assert takeover.offer(Takeover(run_id=1, held=True, action=[0, 0])) is not None


@pytest.fixture
def loop_on_twin(base_policy_folder):
    twin = TwinRobot(seed=3)
    twin.connect()
    policy = OnnxPolicy.from_folder(base_policy_folder, RobotProfile.from_task_config())
    messages: list = []
    hooks: dict[int, object] = {}

    def emit(message) -> None:
        messages.append(message)
        if isinstance(message, Telemetry) and message.step in hooks:
            hooks[message.step]()  # type: ignore[operator]

    # A slower top speed than the robot's: the operator's full throttle must come out clamped.
    limits = SafetyLimits.for_robot(max_speed_m_s=0.25, lost_subject_s=60.0)
    loop = ControlLoop(twin, policy, emit, limits)
    yield loop, messages, hooks
    loop.close()
    twin.disconnect()


def run_for(loop: ControlLoop, steps: int) -> None:
    loop.run(Run(run_id=9, start="P3", seed=1, max_seconds=steps / 30, realtime=False, frame_hz=0))


def test_the_operator_drives_from_the_next_step_ramped_and_clamped_and_release_hands_back(loop_on_twin):
    loop, messages, hooks = loop_on_twin
    # The takeover's clock stands still: one held message keeps the operator driving however
    # slowly a busy machine runs the 30 steps (staleness has its own test below).
    loop.takeover.clock = FakeClock()
    hooks[10] = lambda: loop.takeover.offer(Takeover(run_id=9, held=True, action=[1.0, 0.0]))
    hooks[40] = lambda: loop.takeover.offer(Takeover(run_id=9, held=False))
    run_for(loop, 60)
    telemetry = {m.step: m for m in messages if isinstance(m, Telemetry)}
    assert len(telemetry) == 60
    drivers = [telemetry[s].driver for s in range(1, 61)]
    assert drivers == ["policy"] * 10 + ["operator"] * 30 + ["policy"] * 20
    throttle = [telemetry[s].action[0] for s in range(10, 41)]
    assert all(abs(b - a) <= 0.08 + 1e-6 for a, b in itertools.pairwise(throttle))  # the ramp
    # Full throttle asked, half sent: the safety layer's 0.25 m/s of the robot's 0.5.
    assert throttle[-1] == pytest.approx(0.5, abs=1e-6) and max(throttle) <= 0.5 + 1e-6
    assert telemetry[40].action[1] == pytest.approx(0.0, abs=1e-6)
    events = [m for m in messages if isinstance(m, TakeoverEvent)]
    assert [(e.event, e.step, e.steps, e.reason) for e in events] == [
        ("start", 11, 0, ""),
        ("end", 40, 30, "released"),
    ]


def test_a_stale_takeover_hands_back_and_one_held_at_the_end_ends_with_the_run(loop_on_twin):
    loop, messages, hooks = loop_on_twin
    clock = FakeClock()
    loop.takeover.clock = clock
    hooks[5] = lambda: loop.takeover.offer(Takeover(run_id=9, held=True, action=[0.0, 0.5]))

    def go_quiet() -> None:
        clock.now += 0.26  # no takeover message for over 250 ms

    hooks[15] = go_quiet
    hooks[25] = lambda: loop.takeover.offer(Takeover(run_id=9, held=True, action=[0.0, 0.0]))
    run_for(loop, 30)
    events = [(m.event, m.step, m.steps, m.reason) for m in messages if isinstance(m, TakeoverEvent)]
    assert events == [("start", 6, 0, ""), ("end", 15, 10, "stale"), ("start", 26, 0, ""), ("end", 30, 5, "run_ended")]
    assert loop.takeover.offer(Takeover(run_id=9, held=True, action=[0, 0])) is not None  # the run is over
