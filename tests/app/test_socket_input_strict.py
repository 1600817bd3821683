"""The robot's sockets take only well typed input: a string or a bool where a number is
expected, a string for a flag, or null for a field is refused with an error and drives
nothing (`/ws/teleop`, `/ws/robots/{id}/takeover`); a robot id no row can have closes the
robot sockets with 4422 and a reason, as the REST routes answer 422."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest
from starlette.websockets import WebSocketDisconnect

from app.api.main import create_app
from app.core.config import Settings
from tests.loopback import LoopbackClient

DRIVE = {
    "type": "input",
    "axes": [0, -1, 0, 0],  # the left stick full up: full throttle
    "buttons": [0, 0, 0, 0, 1, 0],  # LB held: the dead-man
    "t": 1,
    "source": "gamepad",
    "connected": True,
}
"""A well typed input that drives the robot forward (JSON integers fill the float fields)."""

WRONGLY_TYPED = [
    # (the fields that replace DRIVE's, the field the error names: `input.<field>` on /ws/teleop)
    ({"axes": ["0", "-1", "0", "0"]}, "axes.0"),
    ({"axes": [False, -1, 0, 0]}, "axes.0"),
    ({"buttons": [False, False, False, False, True, False]}, "buttons.0"),
    ({"buttons": ["0", "0", "0", "0", "1", "0"]}, "buttons.0"),
    ({"connected": "yes"}, "connected"),
    ({"connected": 1}, "connected"),
    ({"connected": None}, "connected"),
    ({"t": "1"}, "t"),
    ({"t": True}, "t"),
    ({"t": None}, "t"),
    ({"axes": None}, "axes"),
]


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory, sqlite_template: Path) -> Iterator[LoopbackClient]:
    """One studio for the module: every test reads it, none keeps what it changes."""
    data_dir = tmp_path_factory.mktemp("strict-sockets") / "data"
    data_dir.mkdir()
    shutil.copyfile(sqlite_template, data_dir / "studio.db")
    with LoopbackClient(create_app(Settings(data_dir=data_dir))) as client:
        yield client


# -- /ws/teleop ------------------------------------------------------------------------------


def answers_until_pong(ws, t: float) -> list[dict]:
    """The text messages other than telemetry that come before the pong of a ping sent now:
    the server handles one client message after the other, so they answer what came before."""
    ws.send_text(json.dumps({"type": "ping", "t": t}))
    answers = []
    while True:
        message = ws.receive()
        if message.get("text") is None:
            continue  # a frame
        body = json.loads(message["text"])
        if body["type"] == "pong" and body["t"] == t:
            return answers
        if body["type"] != "telemetry":
            answers.append(body)


def next_telemetry(ws, count: int) -> list[dict]:
    telemetry = []
    while len(telemetry) < count:
        message = ws.receive()
        if message.get("text") is not None and (body := json.loads(message["text"]))["type"] == "telemetry":
            telemetry.append(body)
    return telemetry


def test_wrongly_typed_teleop_input_is_refused_and_the_robot_stays_still(client):
    cases = [({**DRIVE, **fields}, path) for fields, path in WRONGLY_TYPED]
    cases += [
        ({"type": "rollout", "policy_id": "1"}, "policy_id"),  # a rollout drives the robot
        ({"type": "rollout", "policy_id": True}, "policy_id"),
    ]
    with client.websocket_connect("/ws/teleop") as ws:
        assert ws.receive_json()["type"] == "hello"
        for number, (message, path) in enumerate(cases, start=1):
            ws.send_text(json.dumps(message))
            answers = answers_until_pong(ws, float(number))
            assert [(a["type"], a["about"]) for a in answers] == [("error", message["type"])], message
            assert f"{message['type']}.{path}" in answers[0]["message"], (message, answers[0]["message"])
            for telemetry in next_telemetry(ws, 3):  # the steps after it: nobody drives
                assert telemetry["input"]["t"] is None, message  # no input was ever taken
                assert telemetry["action"] == [0.0, 0.0] and telemetry["speed_m_s"] == 0.0, message
                assert telemetry["recording"]["state"] == "idle" and telemetry["driver"] == "you", message
        # The same input, well typed, drives: what the steps above would have shown.
        ws.send_text(json.dumps(DRIVE))
        assert answers_until_pong(ws, 0.5) == []
        assert next_telemetry(ws, 1)[0]["action"][0] > 0


# -- /ws/robots/{id}/takeover ------------------------------------------------------------------


class AgentConnection:
    """The robot agent's end of a run in progress: what the studio sends it."""

    def __init__(self) -> None:
        self.sent: list = []

    async def send(self, message) -> None:
        self.sent.append(message)


@pytest.fixture(scope="module")
def running_robot(client) -> Iterator[tuple[int, AgentConnection]]:
    """A registered robot with a run in progress, its agent a recorder of what it is sent."""
    response = client.post("/api/robots", json={"name": "strict-rosie", "backend": "twin"})
    assert response.status_code == 201, response.text
    robot_id = response.json()["id"]
    hub = client.app.state.robots
    connection = AgentConnection()
    run = SimpleNamespace(status="running", policy_id=4)
    hub.state.active[robot_id] = SimpleNamespace(run=run, run_id=7, finishing=False, connection=connection)
    policies, hub.state.policies = hub.state.policies, SimpleNamespace(get=lambda _: SimpleNamespace(task="base"))
    yield robot_id, connection
    hub.state.policies = policies
    del hub.state.active[robot_id]


SENTINEL = "{not json"
"""Always answered ("invalid takeover input: ... Invalid JSON"): sent after the message under
test, its answer says the studio has handled that message."""


def answers_until_sentinel(ws) -> list[dict]:
    """What the studio answered to the messages sent before the sentinel (sent now)."""
    ws.send_text(SENTINEL)
    answers = []
    while "Invalid JSON" not in (answer := ws.receive_json())["message"]:
        answers.append(answer)
    return answers


@pytest.mark.parametrize(("fields", "path"), WRONGLY_TYPED, ids=[json.dumps(fields) for fields, _ in WRONGLY_TYPED])
def test_wrongly_typed_takeover_input_is_refused_and_nothing_reaches_the_robot(client, running_robot, fields, path):
    robot_id, agent = running_robot
    agent.sent.clear()
    with client.websocket_connect(f"/ws/robots/{robot_id}/takeover") as ws:
        ws.send_text(json.dumps({**DRIVE, **fields}))
        answers = answers_until_sentinel(ws)
    assert [(a["type"], a["about"]) for a in answers] == [("error", "input")]
    assert path in answers[0]["message"], answers[0]["message"]
    assert agent.sent == []  # no takeover: the robot drives on with its policy


def test_well_typed_takeover_input_reaches_the_robot(client, running_robot):
    """The control of the test above: the same input, well typed, takes over."""
    robot_id, agent = running_robot
    agent.sent.clear()
    with client.websocket_connect(f"/ws/robots/{robot_id}/takeover") as ws:
        ws.send_text(json.dumps(DRIVE))
        assert answers_until_sentinel(ws) == []
    assert [(m.run_id, m.held, m.action) for m in agent.sent[:1]] == [(7, True, [1.0, 0.0])]


# -- robot ids out of range --------------------------------------------------------------------

OUT_OF_RANGE = [0, 2**31, 2**63, 10**30]
"""Ids no robot row can have: below 1, or beyond the SQL integer (2**63 and more overflow
the database driver itself)."""


@pytest.mark.parametrize("robot_id", OUT_OF_RANGE)
@pytest.mark.parametrize("socket", ["live", "takeover"])
def test_a_robot_id_out_of_range_closes_the_robot_sockets_with_a_reason(client, socket, robot_id):
    url = f"/ws/robots/{robot_id}/{socket}"
    with client.websocket_connect(url) as ws, pytest.raises(WebSocketDisconnect) as closed:
        ws.receive_json()
    assert (closed.value.code, closed.value.reason) == (4422, "robot id out of range")


@pytest.mark.parametrize("robot_id", OUT_OF_RANGE)
@pytest.mark.parametrize(
    ("method", "path"),
    [("GET", ""), ("GET", "/policy/onnx"), ("POST", "/run"), ("POST", "/estop"), ("DELETE", "/token")],
)
def test_a_robot_id_out_of_range_is_answered_422_by_the_rest_routes(client, method, path, robot_id):
    response = client.request(method, f"/api/robots/{robot_id}{path}")
    assert response.status_code == 422, response.text
