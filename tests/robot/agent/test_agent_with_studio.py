"""The real agent (twin backend) and a real studio server on loopback: register, deploy,
run, e-stop, tokens, tampering, contract mismatches, malformed messages, reconnects."""

from __future__ import annotations

import json
import shutil
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn

from app.api.main import create_app
from app.core.config import Settings
from app.library.policies import PolicyRegistry
from robot.agent.agent import Agent, AgentOptions, TokenRefusedError
from robot.agent.safety import SafetyLimits
from robot.agent.twin import TwinRobot
from tests.app.test_serve import free_port
from tests.robot.agent.conftest import export_policy_folder


class StudioServer:
    """The studio's app under uvicorn in a thread, on a fixed loopback port (restartable)."""

    def __init__(self, data_dir: Path, port: int) -> None:
        self.data_dir, self.port = data_dir, port
        self.url = f"http://127.0.0.1:{port}"
        self._server: uvicorn.Server | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        app = create_app(Settings(data_dir=self.data_dir))
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning", ws_max_size=16 * 2**20)
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, daemon=True)
        self._thread.start()
        wait_until(lambda: self._server is not None and self._server.started)

    def stop(self) -> None:
        assert self._server is not None and self._thread is not None
        self._server.should_exit = True
        self._thread.join(timeout=60)

    def api(self, method: str, path: str, body: Any = None, token: str | None = None) -> tuple[int, Any]:
        data = json.dumps(body).encode() if body is not None else None
        headers = {"Content-Type": "application/json"}
        if token:
            headers["Authorization"] = f"Bearer {token}"
        request = urllib.request.Request(self.url + path, data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(request, timeout=60) as response:
                raw = response.read()
                return response.status, json.loads(
                    raw
                ) if raw and response.headers.get_content_type() == "application/json" else raw
        except urllib.error.HTTPError as error:
            return error.code, json.loads(error.read() or b"null")


def wait_until(check: Callable[[], Any], timeout_s: float = 60.0, every_s: float = 0.02) -> Any:
    """The first true value of `check()`; the deadline only matters when the test fails (a
    loaded two-core machine starts a studio, or an agent's twin, in seconds, not in ms)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := check():
            return value
        time.sleep(every_s)
    raise AssertionError("timed out waiting")


@pytest.fixture
def studio(tmp_path) -> Iterator[StudioServer]:
    server = StudioServer(tmp_path / "data", free_port())
    server.start()
    yield server
    server.stop()


def add_policy(studio: StudioServer, folder: Path, task: str = "base") -> int:
    """Register an exported policy in the studio's registry, as a training job does."""
    from app.core.storage import sha256_of_file
    from app.studio import Studio
    from worker.export import make_contract, write_contract

    local = Studio(Settings(data_dir=studio.data_dir))
    try:
        registry = PolicyRegistry(local.db)
        # Metrics that make it ready to deploy (framed at least 90%: app.library.policies.readiness).
        policy = registry.create(algo="ppo", task=task, metrics={"overall": {"framed_rate": 1.0}})
        assert policy.id is not None
        target = registry.folder(policy.id)
        target.mkdir(parents=True)
        onnx = Path(shutil.copy(folder / "policy.onnx", target / "policy.onnx"))
        contract = write_contract(make_contract(task, "ppo", policy.id, onnx), target / "contract.json")
        registry.update(
            policy.id,
            artifacts={
                n: {"file": f.name, "sha256": sha256_of_file(f)} for n, f in (("onnx", onnx), ("contract", contract))
            },
        )
        return policy.id
    finally:
        local.close()


class RunningAgent:
    def __init__(
        self,
        studio: StudioServer,
        token: str,
        state_dir: Path,
        name: str = "twin-1",
        limits: SafetyLimits | None = None,
    ) -> None:
        self.backend = TwinRobot(seed=0)
        options = AgentOptions(
            studio.url, token, name, state_dir, backoff_initial_s=0.2, backoff_max_s=0.5, limits=limits
        )
        self.agent = Agent(self.backend, options)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.agent.run_forever()
        except BaseException as error:
            self.error = error

    def stop(self) -> None:
        self.agent.shutdown()
        self.thread.join(timeout=60)


@pytest.fixture
def start_agent(tmp_path) -> Iterator[Callable[..., RunningAgent]]:
    agents: list[RunningAgent] = []

    def start(
        studio: StudioServer, token: str, name: str = "twin-1", limits: SafetyLimits | None = None
    ) -> RunningAgent:
        agent = RunningAgent(studio, token, tmp_path / f"agent-{name}", name, limits)
        agents.append(agent)
        return agent

    yield start
    for agent in agents:
        agent.stop()


def register(studio: StudioServer, name: str = "twin-1") -> tuple[int, str]:
    code, body = studio.api("POST", "/api/robots", {"name": name, "backend": "twin"})
    assert code == 201, body
    return body["id"], body["token"]


def robot(studio: StudioServer, robot_id: int) -> dict:
    return studio.api("GET", f"/api/robots/{robot_id}")[1]


def deploy(studio: StudioServer, robot_id: int, policy_id: int) -> dict:
    code, body = studio.api("POST", f"/api/robots/{robot_id}/deploy", {"policy_id": policy_id})
    assert code == 202, body
    return wait_until(lambda: (r := robot(studio, robot_id))["deploy_status"] != "pending" and r)


def finished_run(studio: StudioServer, run_id: int, timeout_s: float = 120) -> dict:
    def done() -> dict | None:
        code, body = studio.api("GET", f"/api/runs/{run_id}")
        return body if code == 200 and body["status"] not in ("queued", "running") else None

    return wait_until(done, timeout_s, every_s=0.1)


@pytest.fixture(scope="module")
def policy_folder(tmp_path_factory) -> Path:
    return export_policy_folder(tmp_path_factory.mktemp("agent-policy"))


def test_register_deploy_run_and_the_run_is_recorded_with_its_series(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    agent = start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    policy_id = add_policy(studio, policy_folder)
    assert deploy(studio, robot_id, policy_id)["deploy_status"] == "ready"
    assert agent.agent.policy is not None and agent.agent.policy.policy_id == policy_id

    code, run = studio.api(
        "POST", f"/api/robots/{robot_id}/run", {"start": "P3", "seed": 4, "max_seconds": 3, "realtime": False}
    )
    assert code == 201, run
    done = finished_run(studio, run["id"])
    assert done["status"] in ("finished", "stopped") and done["steps"] > 0
    real, sim = done["series"]["real"], done["series"]["sim"]
    assert len(real["area"]) == done["steps"] and len(sim["area"]) > 0
    assert real["pose_y"][0] == pytest.approx(-7.0, abs=0.4)  # P3: 7 m south of the subject
    code, listed = studio.api("GET", f"/api/runs?robot_id={robot_id}")
    assert listed["items"][-1]["id"] == run["id"]


def test_wrong_and_revoked_tokens_are_refused_by_the_agent_endpoint_and_the_api(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    wrong = start_agent(studio, token[:-2] + "xx", name="impostor")
    wait_until(lambda: not wrong.thread.is_alive())
    assert isinstance(wrong.error, TokenRefusedError)
    assert studio.api("GET", f"/api/robots/{robot_id}/policy/contract", token="nope")[0] == 401

    agent = start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    code, _ = studio.api("DELETE", f"/api/robots/{robot_id}/token")
    assert code == 200
    wait_until(lambda: not agent.thread.is_alive())  # the studio closed it; retrying cannot help
    assert isinstance(agent.error, TokenRefusedError)
    assert not robot(studio, robot_id)["online"]
    assert studio.api("GET", f"/api/robots/{robot_id}/policy/onnx", token=token)[0] == 401


def test_a_tampered_onnx_file_is_refused_and_reported(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    agent = start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    policy_id = add_policy(studio, policy_folder)
    onnx = studio.data_dir / "policies" / f"policy-{policy_id:06d}" / "policy.onnx"
    data = bytearray(onnx.read_bytes())
    data[len(data) // 2] ^= 0xFF
    onnx.write_bytes(bytes(data))  # tampered on the studio's disk after export
    state = deploy(studio, robot_id, policy_id)
    assert state["deploy_status"] == "refused" and "sha256" in state["deploy_reason"]
    assert agent.agent.policy is None


def test_a_contract_mismatch_is_refused_with_the_reason(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    policy_id = add_policy(studio, policy_folder)
    contract_path = studio.data_dir / "policies" / f"policy-{policy_id:06d}" / "contract.json"
    contract = json.loads(contract_path.read_text())
    contract["limits"]["max_speed_m_s"] = 3.0  # a policy for a faster robot
    contract_path.write_text(json.dumps(contract))
    state = deploy(studio, robot_id, policy_id)
    assert state["deploy_status"] == "refused" and "max_speed_m_s" in state["deploy_reason"]


def test_an_estop_from_the_studio_stops_the_twin_mid_run(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    # A realtime run that only the e-stop ends: a watchdog deadline and a subject-lost time a
    # loaded machine meets, and a minute to run (the loop's own e-stop test counts commands).
    agent = start_agent(studio, token, limits=SafetyLimits.for_robot(deadline_s=30.0, lost_subject_s=60.0))
    wait_until(lambda: robot(studio, robot_id)["online"])
    deploy(studio, robot_id, add_policy(studio, policy_folder))
    body = {"start": "P1", "seed": 1, "max_seconds": 60, "frame_hz": 0}
    code, run = studio.api("POST", f"/api/robots/{robot_id}/run", body)
    assert code == 201, run
    wait_until(lambda: studio.api("GET", f"/api/runs/{run['id']}")[1]["steps"] > 15, every_s=0.05)
    assert not agent.backend.stopped
    pressed = time.monotonic()
    code, answer = studio.api("POST", f"/api/robots/{robot_id}/estop", {"reason": "test"})
    assert code == 202 and answer["sent"]
    control = agent.agent.control
    assert control is not None
    wait_until(lambda: agent.backend.stopped, every_s=0.001)
    assert control.stopped_at is not None and control.stopped_at >= pressed  # stopped by this press
    done = finished_run(studio, run["id"])
    # The e-stop, not the run's end or a safety stop, is what stopped it.
    assert done["status"] == "stopped" and done["reason"] == "estop"


def test_the_agent_reconnects_after_the_studio_restarts_and_keeps_its_policy(studio, start_agent, policy_folder):
    robot_id, token = register(studio)
    agent = start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    policy_id = add_policy(studio, policy_folder)
    deploy(studio, robot_id, policy_id)
    studio.stop()
    wait_until(lambda: not agent.agent.connected.is_set())
    studio.start()
    back = wait_until(lambda: (r := robot(studio, robot_id))["online"] and r)
    assert back["deployed_policy_id"] == policy_id and back["deploy_status"] == "ready"
    code, run = studio.api(
        "POST", f"/api/robots/{robot_id}/run", {"start": "P5", "seed": 2, "max_seconds": 2, "realtime": False}
    )
    assert code == 201, run
    assert finished_run(studio, run["id"])["steps"] > 0


def test_malformed_messages_crash_neither_side(studio, start_agent, policy_folder):
    from websockets.sync.client import connect

    robot_id, token = register(studio)
    agent = start_agent(studio, token)
    wait_until(lambda: robot(studio, robot_id)["online"])
    # Garbage at the studio's agent endpoint from a second, authenticated client.
    with connect(
        studio.url.replace("http", "ws") + "/ws/agent", additional_headers={"Authorization": f"Bearer {token}"}
    ) as ws:
        ws.send(
            json.dumps(
                {"type": "hello", "name": "x", "backend": "twin", "capabilities": {"tasks": ["base"], "control_hz": 30}}
            )
        )
        json.loads(ws.recv())  # welcome: this connection replaced the agent's
        for garbage in ("not json", json.dumps({"type": "telemetry", "run_id": "x"}), json.dumps({"type": "nope"})):
            ws.send(garbage)
            assert json.loads(ws.recv())["type"] == "error"
    # The studio still answers, and the real agent comes back after being replaced.
    assert studio.api("GET", "/api/health")[0] == 200
    wait_until(lambda: robot(studio, robot_id)["online"] and agent.agent.connected.is_set())
    # Garbage at the agent: it answers an error and keeps serving.
    from robot.agent.protocol import ProtocolError, parse_studio_message

    with pytest.raises(ProtocolError):
        parse_studio_message('{"type": "run", "run_id": "soon"}')
    deploy_state = deploy(studio, robot_id, add_policy(studio, policy_folder))
    assert deploy_state["deploy_status"] == "ready" and agent.thread.is_alive()


def test_the_agent_answers_garbage_from_a_studio_with_an_error_and_keeps_serving(tmp_path):
    """A fake studio (a plain WebSocket server) sends the real agent malformed messages."""
    from websockets.sync.server import serve

    received: list[dict] = []
    done = threading.Event()

    def studio_side(ws) -> None:
        received.append(json.loads(ws.recv()))  # hello
        ws.send(json.dumps({"type": "welcome", "robot_id": 1, "heartbeat_s": 0.2}))
        for garbage in ("{not json", json.dumps({"type": "run", "run_id": "soon"}), json.dumps({"type": "dance"})):
            ws.send(garbage)
        errors = 0
        while errors < 3:  # heartbeats come in between
            message = json.loads(ws.recv(timeout=60))
            received.append(message)
            errors += message["type"] == "error"
        ws.send(json.dumps({"type": "run", "run_id": 5, "start": "P3"}))  # no policy deployed
        while not any(m.get("run_id") == 5 for m in received):
            received.append(json.loads(ws.recv(timeout=60)))
        done.set()
        ws.recv(timeout=60)

    port = free_port()
    with serve(studio_side, "127.0.0.1", port) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        backend = TwinRobot(seed=0)
        agent = Agent(backend, AgentOptions(f"http://127.0.0.1:{port}", "token", "twin-x", tmp_path / "agent"))
        thread = threading.Thread(target=agent.run_forever, daemon=True)
        thread.start()
        try:
            assert done.wait(120)
            assert agent.connected.is_set() and thread.is_alive()
        finally:
            agent.shutdown()
            thread.join(timeout=10)
            server.shutdown()
    assert received[0]["type"] == "hello" and received[0]["deployed"] is None
    errors = [m["detail"] for m in received if m["type"] == "error"]
    assert len(errors) == 4 and all("invalid message" in e for e in errors[:3])
    assert "no policy is deployed" in errors[3]
    assert any(m["type"] == "heartbeat" for m in received)
