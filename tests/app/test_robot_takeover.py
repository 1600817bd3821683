"""The Robot page's takeover socket (`/ws/robots/{id}/takeover`) and the studio's side of a
takeover: who may send, bad input, one operator at a time, the run's log. The real agent
taking over a real run is in tests/robot/agent/test_takeover_with_studio.py."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from types import SimpleNamespace

import pytest
from starlette.websockets import WebSocketDisconnect

from app.api.routes.runs import public_run
from app.models import Run
from app.robots.takeover import Takeovers, takeover_entry
from app.studio import Studio
from app.teleop.mapping import StickMapping
from app.teleop.protocol import InputMessage
from tests.app.conftest import api_on
from tests.loopback import LoopbackClient

HELD = {"type": "input", "axes": [0.0, -1.0, 0.0, 0.0], "buttons": [0, 0, 0, 0, 1], "t": 1.0}


@pytest.fixture
def locked(settings) -> Iterator[tuple[LoopbackClient, Studio]]:
    """The studio as beyond loopback: everyone signs in, roles count."""
    studio = Studio(settings.model_copy(update={"auth": "accounts"}))
    with api_on(studio) as client:
        yield client, studio
    studio.close()


def bearer(studio: Studio, role: str) -> dict[str, str]:
    return {"authorization": f"Bearer {studio.accounts.create_token(role, role, 30, created_by='test').secret}"}


def refused(client: LoopbackClient, headers: dict[str, str]) -> int | None:
    """The close code of a refused handshake, or None when it was accepted."""
    try:
        with client.websocket_connect("/ws/robots/1/takeover", headers=headers):
            return None
    except WebSocketDisconnect as closed:
        return closed.code


def test_only_an_operator_on_the_studios_own_origin_may_take_over(locked):
    client, studio = locked
    client.post("/api/robots", json={"name": "rosie", "backend": "twin"}, headers=bearer(studio, "admin"))
    assert refused(client, {}) == 1008  # not signed in
    assert refused(client, bearer(studio, "viewer")) == 1008  # watching is not driving
    assert refused(client, {**bearer(studio, "admin"), "origin": "http://evil.example"}) == 1008
    assert refused(client, {**bearer(studio, "operator"), "origin": "http://127.0.0.1"}) is None


def test_bad_input_is_answered_and_too_much_closes_the_socket(client):
    with client.websocket_connect("/ws/robots/99/takeover") as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
        assert closed.value.code == 4404
    client.post("/api/robots", json={"name": "rosie", "backend": "twin"})
    with client.websocket_connect("/ws/robots/1/takeover") as ws:
        ws.send_json(HELD)
        assert ws.receive_json() == {
            "type": "error",
            "message": "robot 1 has no run in progress to take over",
            "about": "takeover",
        }
        ws.send_json({**HELD, "axes": [2.0, 0.0]})
        answer = ws.receive_json()
        assert answer["about"] == "input" and "axes.0" in answer["message"]
        ws.send_text("x" * 20_000)
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
        assert closed.value.code == 1009


class FakeConnection:
    def __init__(self) -> None:
        self.sent: list = []

    async def send(self, message) -> None:
        self.sent.append(message)


def test_one_operator_drives_at_a_time_and_a_tab_that_goes_hands_back():
    connection = FakeConnection()
    run = SimpleNamespace(status="running", policy_id=4)
    active = SimpleNamespace(run=run, run_id=7, finishing=False, connection=connection)
    state = SimpleNamespace(active={1: active}, policies=SimpleNamespace(get=lambda _: SimpleNamespace(task="base")))
    takeovers = Takeovers(state, StickMapping())  # type: ignore[arg-type]
    first, second = object(), object()
    held, released = InputMessage.model_validate(HELD), InputMessage.model_validate({**HELD, "buttons": []})

    async def scenario() -> None:
        await takeovers.offer(1, second, released)  # nobody drives: nothing to hand back
        await takeovers.offer(1, first, held)
        with pytest.raises(Exception, match="another operator is driving robot 1"):
            await takeovers.offer(1, second, held)
        await takeovers.offer(1, second, released)  # not the driver's: changes nothing
        await takeovers.offer(1, first, held)
        await takeovers.leave(1, first)  # its tab closed while holding

    asyncio.run(scenario())
    assert [(m.run_id, m.held, m.action) for m in connection.sent] == [
        (7, True, [1.0, 0.0]),  # full throttle (left stick up), through capture's mapping
        (7, True, [1.0, 0.0]),
        (7, False, []),
    ]


def test_a_runs_takeovers_are_listed_apart_from_its_safety_events_with_the_operators_share():
    events = [
        {"event": "clamped", "detail": "", "step": 3, "at": "t"},
        takeover_entry(11, 40, "released", "t"),
        takeover_entry(61, 75, "stale", "t"),
    ]
    run = Run(id=1, robot_id=1, policy_id=1, start="P3", status="finished", steps=150, safety_events=events)
    public = public_run(run, None)
    assert [e["event"] for e in public.safety_events] == ["clamped"]
    assert [(t.started_step, t.ended_step, t.steps, t.reason) for t in public.takeovers] == [
        (11, 40, 30, "released"),
        (61, 75, 15, "stale"),
    ]
    assert public.operator_steps == 45 and public.operator_share == pytest.approx(0.3)
