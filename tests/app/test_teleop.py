"""Teleop: the session's driving rules, and the WebSocket protocol on a real app."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.api.main import create_app
from app.teleop import protocol as p
from app.teleop.mapping import StickMapping, apply_deadzone, rate_limited, target_action
from app.teleop.session import FRAME_HEIGHT, FRAME_WIDTH, SessionError, TeleopSession

FORWARD = [0.0, -1.0, 0.0, 0.0]  # left stick pushed up
DEADMAN = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]  # LB held


class FakeClock:
    """The session's clock, advanced by hand: 30 Hz steps without waiting."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def session(studio):
    clock = FakeClock()
    session = TeleopSession(studio.library, clock=clock, seed=0)
    session.clock_ = clock
    yield session
    session.close()


def drive(session, steps: int, axes=FORWARD, buttons=DEADMAN, connected=True, source="gamepad"):
    telemetry = None
    for _ in range(steps):
        session.handle(
            p.InputMessage(axes=axes, buttons=buttons, t=session.clock_.now * 1000, connected=connected, source=source)
        )
        session.clock_.now += 1 / 30
        telemetry, _ = session.tick()
    return telemetry


def test_mapping_deadzone_and_smoothing():
    mapping = StickMapping()
    assert apply_deadzone(0.1, 0.12) == 0.0
    assert apply_deadzone(-1.0, 0.12) == -1.0
    assert apply_deadzone(0.56, 0.12) == pytest.approx(0.5)
    assert target_action("full", [-0.5, -1.0, 1.0, 0.05], mapping) == pytest.approx(
        [1.0, apply_deadzone(0.5, 0.12), -1.0, 0.0]
    )
    assert rate_limited([0.0, 0.9], [1.0, -1.0], 0.08) == pytest.approx([0.08, 0.82])


def test_pushing_the_stick_with_the_deadman_drives_forward_smoothly(session):
    telemetry = drive(session, 3)
    assert telemetry.action[0] == pytest.approx(3 * 0.08)  # acceleration limited
    telemetry = drive(session, 30)
    assert telemetry.action[0] == pytest.approx(1.0)
    assert telemetry.speed_m_s > 0.4 and telemetry.input.deadman and telemetry.input.fresh
    assert telemetry.step == 33 and telemetry.framing.visible


def test_no_deadman_or_stale_input_stops_the_robot(session):
    drive(session, 30)
    telemetry = drive(session, 1, buttons=[0.0] * 6)  # LB released
    assert telemetry.action == [0.0, 0.0] and not telemetry.input.deadman
    drive(session, 30)
    session.clock_.now += 0.3  # no input for 300 ms
    telemetry, _ = session.tick()
    assert telemetry.action == [0.0, 0.0] and not telemetry.input.fresh


def test_keyboard_input_needs_no_deadman_button(session):
    telemetry = drive(session, 10, buttons=[], source="keyboard")
    assert telemetry.action[0] > 0.5
    telemetry = drive(session, 1, axes=[0.0, 0.0, 0.0, 0.0], buttons=[], source="keyboard")
    assert telemetry.action == [0.0, 0.0]  # keys released: stop


def test_frames_are_jpegs_of_the_camera_view(session):
    import cv2

    drive(session, 1)
    _, frame = session.tick()
    image = cv2.imdecode(np.frombuffer(frame, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (FRAME_HEIGHT, FRAME_WIDTH, 3)
    assert image[:200].std() > 10  # a scene, not a blank


def test_record_stop_save_makes_a_demo(session, studio):
    session.handle(p.RecordMessage(operator="ana"))
    telemetry = drive(session, 45)
    assert telemetry.recording.state == "recording" and telemetry.recording.steps == 45
    assert telemetry.recording.duration_s == pytest.approx(45 / 30, abs=0.01)
    session.handle(p.StopMessage())
    frozen = drive(session, 5)
    assert frozen.recording.steps == 45 and frozen.step == 45  # stopped: the world waits
    (saved,) = session.handle(p.SaveMessage(tags=["first", "keeper"], rating=4, notes="good pace"))
    demo = studio.library.get(saved.demo_id)
    assert (demo.length, demo.operator, demo.rating, demo.notes) == (45, "ana", 4, "good pace")
    assert sorted(t.name for t in demo.tags) == ["first", "keeper"]
    take = studio.library.load(demo)
    assert take.operator_input.shape == (45, 6)
    assert take.meta["operator_input_fields"] == ["left_x", "left_y", "right_x", "right_y", "lb", "rb"]
    np.testing.assert_allclose(take.operator_input[-1], [0, -1, 0, 0, 1, 0])
    assert session.state == "idle"


def test_unplugging_the_gamepad_pauses_the_take_and_loses_nothing(session, studio):
    session.handle(p.RecordMessage())
    drive(session, 20)
    paused = drive(session, 10, connected=False)
    assert paused.recording.state == "paused" and paused.recording.steps == 20 and paused.step == 20
    resumed = drive(session, 10)
    assert resumed.recording.state == "recording" and resumed.recording.steps == 30
    assert resumed.recording.duration_s == pytest.approx(30 / 30, abs=0.01)  # paused time not counted
    (saved,) = session.handle(p.SaveMessage())
    assert studio.library.get(saved.demo_id).length == 30


def test_the_episode_ending_stops_the_take(session):
    session.handle(p.ResetMessage(start="P3"))
    session.handle(p.RecordMessage())
    telemetry = drive(session, 600)
    assert telemetry.outcome == "success" and telemetry.recording.state == "stopped"
    session.handle(p.DiscardMessage())
    assert session.state == "idle"


def test_commands_out_of_order_are_refused(session):
    with pytest.raises(SessionError, match="no take"):
        session.handle(p.SaveMessage())
    with pytest.raises(SessionError, match="nothing is being recorded"):
        session.handle(p.StopMessage())
    session.handle(p.RecordMessage())
    with pytest.raises(SessionError, match="save or discard"):
        session.handle(p.TaskMessage(task="full"))
    with pytest.raises(SessionError, match="no steps"):
        session.handle(p.SaveMessage())


def test_closing_mid_take_keeps_an_incomplete_demo(studio):
    clock = FakeClock()
    session = TeleopSession(studio.library, clock=clock)
    session.clock_ = clock
    session.handle(p.RecordMessage())
    drive(session, 40)
    demo_id = session.recorder.demo_id
    session.close()
    demo = studio.library.get(demo_id)
    assert demo.status == "incomplete" and demo.length == 40
    assert studio.library.keep_incomplete(demo_id).length == 40


# -- the WebSocket ------------------------------------------------------------------------


@pytest.fixture
def app_client(settings):
    with TestClient(create_app(settings)) as client:
        yield client


def next_of(ws, kind: str, limit: int = 200) -> dict:
    for _ in range(limit):
        message = ws.receive()
        if message.get("text") is not None:
            body = json.loads(message["text"])
            if body["type"] == kind:
                return body
    raise AssertionError(f"no {kind} message")


def test_websocket_hello_telemetry_and_frames(app_client):
    with app_client.websocket_connect("/ws/teleop") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and hello["frame_width"] == 320 and hello["control_hz"] == 30
        telemetry = next_of(ws, "telemetry")
        assert set(telemetry) >= {"step", "framing", "errors", "speed_m_s", "reward_terms", "recording", "input"}
        frame = ws.receive()
        assert frame["bytes"][:2] == b"\xff\xd8"  # a JPEG follows each telemetry message


@pytest.mark.parametrize(
    "bad, complaint",
    [
        ("{not json", "Invalid JSON"),
        ('{"type": "fly"}', "type"),
        ('{"type": "input", "axes": [0, 2.5], "t": 1}', "axes"),
        ('{"type": "input", "axes": [0, NaN], "t": 1}', "finite"),
        ('{"type": "save", "rating": 9}', "rating"),
        ('{"type": "reset", "start": "P9"}', "start"),
        ('{"type": "save"}', "no take"),
    ],
)
def test_a_malformed_message_gets_an_error_and_the_session_survives(app_client, bad, complaint):
    with app_client.websocket_connect("/ws/teleop") as ws:
        ws.receive_json()
        ws.send_text(bad)
        error = next_of(ws, "error")
        assert complaint in error["message"]
        ws.send_text(json.dumps({"type": "ping", "t": 5.0}))
        assert next_of(ws, "pong")["t"] == 5.0  # still alive


def closing(ws, limit: int = 500) -> dict:
    """Read until the server closes the socket; the close message (code, reason)."""
    for _ in range(limit):
        message = ws.receive()
        if message["type"] == "websocket.close":
            return message
    raise AssertionError("the socket stayed open")


def test_an_oversized_message_closes_the_socket_with_a_reason(app_client):
    with app_client.websocket_connect("/ws/teleop") as ws:
        ws.receive_json()
        ws.send_text(json.dumps({"type": "ping", "t": 1.0, "pad": "x" * (p.MAX_MESSAGE_BYTES + 10)}))
        closed = closing(ws)
        assert closed["code"] == 1009 and "16384 bytes" in closed["reason"]


def test_a_second_tab_is_told_the_studio_is_busy(app_client):
    with app_client.websocket_connect("/ws/teleop") as first:
        first.receive_json()
        with app_client.websocket_connect("/ws/teleop") as second:
            error = second.receive_json()
            assert error["type"] == "error" and "studio busy" in error["message"] and error["about"] == "connect"
            assert closing(second)["code"] == p.CLOSE_BUSY
    # Free once the first tab has gone (its session closes a moment after the socket).
    for _ in range(50):
        with app_client.websocket_connect("/ws/teleop") as again:
            if again.receive_json()["type"] == "hello":
                break
        time.sleep(0.1)
    else:
        raise AssertionError("the studio stayed busy after the first tab left")


def test_every_message_type_serialises_and_parses_back():
    messages = [
        p.InputMessage(axes=[0.1, -0.2], buttons=[0, 1], t=12.5, source="keyboard", connected=False, pad="x"),
        p.ResetMessage(start="P4"),
        p.TaskMessage(task="full"),
        p.RecordMessage(operator="ana"),
        p.StopMessage(),
        p.SaveMessage(tags=["a"], notes="n", rating=3),
        p.DiscardMessage(),
        p.PingMessage(t=1.0),
    ]
    for message in messages:
        assert p.parse_client_message(message.model_dump_json()) == message
