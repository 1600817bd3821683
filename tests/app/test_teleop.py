"""Teleop: the session's driving rules, and the WebSocket protocol on a real app."""

from __future__ import annotations

import itertools
import json
import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from app.api.main import create_app
from app.core.config import Settings
from app.library import demo_files
from app.library.demos import NotFoundError
from app.teleop import protocol as p
from app.teleop.mapping import StickMapping, apply_deadzone, rate_limited, target_action
from app.teleop.session import SessionError, TeleopSession
from app.teleop.view import FRAME_HEIGHT, FRAME_WIDTH
from tests.loopback import LoopbackClient

FORWARD = [0.0, -1.0, 0.0, 0.0]  # left stick pushed up
DEADMAN = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]  # LB held
SLOW = [0.0, -0.3, 0.0, 0.0]  # long takes that stay far from the subject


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


def drive_until(session, condition: Callable[[p.Telemetry], bool], limit: int, axes=SLOW) -> p.Telemetry:
    """Drive step by step until `condition(telemetry)` holds; fail after `limit` steps."""
    for _ in range(limit):
        telemetry = drive(session, 1, axes=axes)
        if condition(telemetry):
            return telemetry
    raise AssertionError(f"not within {limit} steps; last telemetry: {telemetry.recording}")


@contextmanager
def unwritable_demos(settings: Settings) -> Iterator[None]:
    """The data folder's `demos` folder made unwritable for real, then given back.

    Tests run as root, so chmod would not stop a write: a regular file takes the folder's
    place (a write then fails with "File exists" or "Not a directory") until the block ends.
    """
    demos = settings.demos_dir
    aside = demos.with_name("demos-aside")
    moved = demos.is_dir()
    if moved:
        demos.rename(aside)
    demos.write_text("a file where the demos folder should be")
    try:
        yield
    finally:
        demos.unlink()
        if moved:
            aside.rename(demos)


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
    assert paused.recording.paused_reason == "gamepad" and paused.recording.storage_error is None
    resumed = drive(session, 10)
    assert resumed.recording.state == "recording" and resumed.recording.steps == 30
    assert resumed.recording.duration_s == pytest.approx(30 / 30, abs=0.01)  # paused time not counted
    (saved,) = session.handle(p.SaveMessage())
    assert studio.library.get(saved.demo_id).length == 30


def test_a_failed_flush_pauses_the_take_until_storage_is_back_and_loses_nothing(session, studio, caplog):
    session.handle(p.RecordMessage(operator="ana"))
    drive(session, 30, axes=SLOW)  # the first flush: the demos folder exists
    demo_id = session.recorder.demo_id
    with unwritable_demos(studio.settings), caplog.at_level(logging.WARNING, logger="app.teleop.storage_outage"):
        paused = drive(session, 30, axes=SLOW)  # step 60's flush fails
        (error,) = session.pop_messages()
        assert error.type == "error" and error.about == "flush" and "demos" in error.message
        assert "Nothing recorded is lost" in error.message
        assert any("demos" in record.getMessage() for record in caplog.records)  # logged with the reason
        recording = paused.recording
        assert (recording.state, recording.paused_reason, recording.steps, paused.step) == ("paused", "storage", 60, 60)
        assert "demos" in recording.storage_error
        still = drive(session, 90, axes=SLOW)  # 3 s of retries on the session's clock: all fail
        assert (still.recording.state, still.recording.paused_reason, still.recording.steps, still.step) == (
            "paused",
            "storage",
            60,
            60,
        )
        assert session.pop_messages() == []  # told once, not at every retry
    resumed = drive_until(session, lambda t: t.recording.state == "recording", limit=32)  # the next retry
    assert resumed.recording.paused_reason is None and resumed.recording.storage_error is None
    flushed = demo_files.decode(studio.library.storage.read_bytes(studio.library.partial_key(demo_id)))
    assert len(flushed) == 60  # the retry wrote every step kept in memory
    after = drive(session, 30, axes=SLOW)
    assert after.recording.steps == resumed.recording.steps + 30 and after.step == after.recording.steps
    assert after.recording.duration_s == pytest.approx(after.recording.steps / 30, abs=0.01)  # pause not counted
    (saved,) = session.handle(p.SaveMessage())
    assert saved.steps == after.recording.steps
    assert len(studio.library.load(studio.library.get(saved.demo_id))) == after.recording.steps


def test_a_take_that_cannot_be_written_can_still_be_stopped_saved_or_discarded(session, studio):
    session.handle(p.RecordMessage())
    drive(session, 30, axes=SLOW)
    with unwritable_demos(studio.settings):
        assert drive(session, 30, axes=SLOW).recording.paused_reason == "storage"
        session.handle(p.StopMessage())
        with pytest.raises(Exception, match="demos"):  # the route answers `error`; the take stays
            session.handle(p.SaveMessage(tags=["kept"]))
        stopped = drive(session, 5, axes=SLOW)
        assert (stopped.recording.state, stopped.recording.steps, stopped.recording.paused_reason) == (
            "stopped",
            60,
            None,
        )
    (saved,) = session.handle(p.SaveMessage(tags=["kept"]))  # writable again: the same take saves whole
    assert studio.library.get(saved.demo_id).length == 60

    session.handle(p.RecordMessage())
    with unwritable_demos(studio.settings):
        drive(session, 30, axes=SLOW)  # its first flush fails
        demo_id = session.recorder.demo_id
        replies = session.handle(p.DiscardMessage())
        assert replies[0].type == "discarded"  # gone, whatever the storage says (an `error` may follow)
        idle = drive(session, 1, axes=SLOW)
        assert (idle.recording.state, idle.recording.storage_error) == ("idle", None)
    with pytest.raises(NotFoundError):
        studio.library.get(demo_id)
    session.handle(p.RecordMessage())  # the next take records as usual
    assert drive(session, 31, axes=SLOW).recording.steps == 31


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


def test_closing_while_the_take_cannot_be_written_keeps_what_was_flushed(studio):
    clock = FakeClock()
    session = TeleopSession(studio.library, clock=clock)
    session.clock_ = clock
    session.handle(p.RecordMessage())
    drive(session, 40, axes=SLOW)  # flushed at 30
    demo_id = session.recorder.demo_id
    with unwritable_demos(studio.settings):
        session.close()  # the tab went away: the last flush fails, the robot is freed all the same
    assert session._env is None
    demo = studio.library.get(demo_id)
    assert demo.status == "incomplete" and demo.length == 30
    assert studio.library.keep_incomplete(demo_id).length == 30


# -- the WebSocket ------------------------------------------------------------------------


@pytest.fixture
def app_client(settings):
    with LoopbackClient(create_app(settings)) as client:
        yield client


def next_of(ws, kind: str, limit: int = 5000) -> dict:
    """The next text message of type `kind`; a budget of messages (at 30 Hz, telemetry and
    frames come about 60 a second), not of seconds, so a busy machine does not fail it."""
    for _ in range(limit):
        message = ws.receive()
        if message.get("text") is not None:
            body = json.loads(message["text"])
            if body["type"] == kind:
                return body
    raise AssertionError(f"no {kind} message")


_pings = itertools.count(1)


def read_until(ws, condition: Callable[[dict], bool], rounds: int = 20_000) -> tuple[list[dict], int]:
    """The server's text messages up to the first that satisfies `condition`, and how many
    binary frames came meanwhile.

    A ping is always in flight and its pong ends a round, so a ticker that died makes the
    test fail after `rounds` pongs instead of hanging on a socket that has gone quiet.
    """
    seen: list[dict] = []
    frames = 0
    for _ in range(rounds):
        t = float(next(_pings))
        ws.send_text(json.dumps({"type": "ping", "t": t}))
        while True:
            message = ws.receive()
            if message.get("bytes") is not None:
                frames += 1
                continue
            body = json.loads(message["text"])
            if body["type"] == "pong":
                if body["t"] == t:
                    break
                continue  # the pong of an earlier call's last round
            seen.append(body)
            if condition(body):
                return seen, frames
    raise AssertionError(f"no such message; the last ones: {[m['type'] for m in seen[-5:]]}")


def is_telemetry(condition: Callable[[dict], bool]) -> Callable[[dict], bool]:
    return lambda body: body["type"] == "telemetry" and condition(body["recording"])


def test_websocket_a_failed_flush_is_told_paused_and_resumed_with_nothing_lost(settings):
    settings = settings.model_copy(update={"recorder_flush_steps": 10})  # flushes every third of a second
    with (
        LoopbackClient(create_app(settings)) as client,
        client.websocket_connect("/ws/teleop") as ws,
    ):
        assert ws.receive_json()["type"] == "hello"
        ws.send_text(json.dumps({"type": "record", "operator": "ana"}))
        read_until(ws, is_telemetry(lambda r: r["steps"] >= 10))  # the first flush made the demos folder
        with unwritable_demos(settings):
            seen, _ = read_until(ws, lambda body: body["type"] == "error")
            error = seen[-1]
            assert error["about"] == "flush" and "demos" in error["message"]
            paused_at = read_until(ws, is_telemetry(lambda r: r["paused_reason"] == "storage"))[0][-1]["recording"]
            assert paused_at["state"] == "paused" and "demos" in paused_at["storage_error"]
            later, frames = [], 0
            for _ in range(15):
                seen, new_frames = read_until(ws, lambda body: body["type"] == "telemetry")
                later.append(seen[-1]["recording"])
                frames += new_frames
            assert all(r["state"] == "paused" for r in later) and frames >= 14  # telemetry and frames go on
            assert {r["steps"] for r in later} == {paused_at["steps"]}  # and nothing more is recorded
        resumed, _ = read_until(ws, is_telemetry(lambda r: r["state"] == "recording"))
        assert resumed[-1]["recording"]["paused_reason"] is None and resumed[-1]["recording"]["storage_error"] is None
        read_until(ws, is_telemetry(lambda r: r["steps"] >= paused_at["steps"] + 15))  # recording again
        ws.send_text(json.dumps({"type": "stop"}))
        stopped = read_until(ws, is_telemetry(lambda r: r["state"] == "stopped"))[0][-1]["recording"]
        ws.send_text(json.dumps({"type": "save", "tags": [], "notes": "", "rating": None}))
        saved = read_until(ws, lambda body: body["type"] == "saved")[0][-1]
        assert saved["steps"] == stopped["steps"] >= paused_at["steps"] + 15  # before and after the outage
        library = client.app.state.studio.library
        assert len(library.load(library.get(saved["demo_id"]))) == stopped["steps"]


@pytest.mark.parametrize("part", ["step", "frame"])
def test_websocket_a_failing_step_is_reported_and_the_ticker_goes_on(app_client, monkeypatch, part):
    real = getattr(TeleopSession, part)
    calls = itertools.count()

    def fails_once(self):
        if next(calls) == 5:
            raise RuntimeError("the renderer fell over")
        return real(self)

    monkeypatch.setattr(TeleopSession, part, fails_once)
    with app_client.websocket_connect("/ws/teleop") as ws:
        assert ws.receive_json()["type"] == "hello"
        seen, _ = read_until(ws, lambda body: body["type"] == "error")
        assert seen[-1]["about"] == "tick" and "the renderer fell over" in seen[-1]["message"]
        read_until(ws, lambda body: body["type"] == "telemetry")
        seen, frames = read_until(ws, lambda body: body["type"] == "telemetry")
        assert frames == 1 and [body["type"] for body in seen] == ["telemetry"]  # the ticker goes on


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
    deadline = time.monotonic() + 60  # a busy machine closes the session later
    while True:
        with app_client.websocket_connect("/ws/teleop") as again:
            if again.receive_json()["type"] == "hello":
                break
        assert time.monotonic() < deadline, "the studio stayed busy after the first tab left"
        time.sleep(0.1)


def test_every_message_type_serialises_and_parses_back():
    messages = [
        p.InputMessage(axes=[0.1, -0.2], buttons=[0, 1], t=12.5, source="keyboard", connected=False, pad="x"),
        p.ResetMessage(start="P4"),
        p.TaskMessage(task="full"),
        p.TaskMessage(task="full", shot="arc"),
        p.ShotMessage(shot="truck_right"),
        p.RecordMessage(operator="ana"),
        p.StopMessage(),
        p.SaveMessage(tags=["a"], notes="n", rating=3),
        p.DiscardMessage(),
        p.PingMessage(t=1.0),
    ]
    for message in messages:
        assert p.parse_client_message(message.model_dump_json()) == message
