"""Robots on a real app: registration and tokens, the agent WebSocket (a fake agent that
speaks the protocol, running the twin itself), deploys, runs with their sim twin,
estop, the live feed, and a sim-to-real campaign."""

from __future__ import annotations

import base64
import hashlib
import json
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from sqlalchemy import text
from starlette.websockets import WebSocketDisconnect

from app.api.main import create_app
from app.core.config import Settings
from app.library.policies import PolicyRegistry
from app.robots.registry import RobotRegistry
from app.robots.run_control import SERIES_FLUSH_S
from app.robots.shadow import steps_for
from robot.agent import protocol as p
from robot.agent.policy import OnnxPolicy, RobotProfile
from robot.envs.dolly_in import DollyInEnv
from tests.loopback import LoopbackClient

pytestmark = pytest.mark.both_databases  # SQLite and PostgreSQL

ALL_STARTS = ["P1", "P2", "P3", "P4", "P5", "left", "centre", "right", "random"]


@pytest.fixture(scope="session")
def onnx_file(tmp_path_factory) -> Path:
    """A freshly initialised (untrained) base-task policy, exported as the worker exports."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    from worker.export import export_onnx

    env = DollyInEnv(task="base")
    policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 1e-3)
    return export_onnx(policy, tmp_path_factory.mktemp("export") / "policy.onnx")


@pytest.fixture
def client(settings) -> Iterator[LoopbackClient]:
    with LoopbackClient(create_app(settings)) as test_client:
        yield test_client


READY_METRICS = {"overall": {"framed_rate": 0.95, "success_rate": 1.0, "mean_return": 40.0}}
"""An evaluation that makes a policy ready to deploy (framed at least 90%: app.library.policies)."""


@pytest.fixture
def add_policy(client, onnx_file) -> Callable[..., int]:
    """Register a policy with its ONNX file and contract, as a training job would; ready to
    deploy unless `metrics` say otherwise."""
    from app.core.storage import sha256_of_file
    from worker.export import make_contract, write_contract

    def add(task: str = "base", metrics: dict[str, Any] = READY_METRICS) -> int:
        registry = PolicyRegistry(client.app.state.studio.db)
        policy = registry.create(algo="ppo", task=task, metrics=metrics)
        assert policy.id is not None
        folder = registry.folder(policy.id)
        folder.mkdir(parents=True)
        onnx = Path(shutil.copy(onnx_file, folder / "policy.onnx"))
        contract = write_contract(make_contract(task, "ppo", policy.id, onnx), folder / "contract.json")
        artifacts = {
            name: {"file": f.name, "sha256": sha256_of_file(f)} for name, f in (("onnx", onnx), ("contract", contract))
        }
        registry.update(policy.id, artifacts=artifacts)
        return policy.id

    return add


def register(client: LoopbackClient, name: str = "rosie", backend: str = "twin") -> tuple[int, str]:
    answer = client.post("/api/robots", json={"name": name, "backend": backend})
    assert answer.status_code == 201, answer.text
    return answer.json()["id"], answer.json()["token"]


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def hello(ws, tasks=("base",), starts=ALL_STARTS, deployed: dict | None = None, backend: str = "twin") -> dict:
    ws.send_json(
        {
            "type": "hello",
            "name": "rosie",
            "backend": backend,
            "capabilities": {"tasks": list(tasks), "control_hz": 30, "starts": list(starts)},
            "deployed": deployed,
        }
    )
    welcome = ws.receive_json()
    assert welcome["type"] == "welcome", welcome
    return welcome


def wait_until(check: Callable[[], Any], timeout_s: float = 60.0) -> Any:
    """The first true value of `check()`, polled; the deadline only matters when the test fails."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := check():
            return value
        time.sleep(0.02)
    raise AssertionError("timed out waiting")


def robot(client: LoopbackClient, robot_id: int) -> dict:
    return client.get(f"/api/robots/{robot_id}").json()


def heard_online(client: LoopbackClient, ws, robot_id: int) -> dict:
    """The robot once it shows online, heartbeating before each look: one look soon enough
    after a heartbeat suffices, however slow the machine (a fixed wait could miss it)."""

    def look() -> dict | None:
        ws.send_json({"type": "heartbeat", "t": time.monotonic()})
        shown = robot(client, robot_id)
        return shown if shown["online"] else None

    return wait_until(look)


def expect_refused(ws) -> None:
    """Closed as unauthorised, before anything else is sent."""
    message = ws.receive()
    assert (message["type"], message["code"]) == ("websocket.close", p.CLOSE_UNAUTHORISED), message


def expect_close(ws, code: int) -> None:
    with pytest.raises(WebSocketDisconnect) as closed:
        for _ in range(100):  # skip what was sent before the close
            ws.receive_json()
    assert closed.value.code == code


def deploy_ready(client: LoopbackClient, ws, robot_id: int, token: str, policy_id: int) -> dict:
    """Deploy and answer as an agent does: fetch both files with the token, check, report ready."""
    answer = client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": policy_id})
    assert answer.status_code == 202, answer.text
    assert answer.json()["deploy_status"] == "pending"
    deploy = ws.receive_json()
    assert deploy["type"] == "deploy" and deploy["policy_id"] == policy_id
    onnx = client.get(deploy["onnx_url"], headers=bearer(token))
    contract = client.get(deploy["contract_url"], headers=bearer(token)).json()
    assert hashlib.sha256(onnx.content).hexdigest() == deploy["sha256"] == contract["onnx"]["sha256"]
    ws.send_json({"type": "deploy_status", "policy_id": policy_id, "status": "ready", "sha256": deploy["sha256"]})
    wait_until(lambda: robot(client, robot_id)["deploy_status"] == "ready")
    return {"onnx": onnx.content, "contract": contract}


def play_run(ws, run: dict, files: dict, frame_every: int = 0) -> dict:
    """The agent's side of a run on the twin: the same policy in the same env, each step
    sent as telemetry (so the studio's sim twin must match it step for step)."""
    policy = OnnxPolicy(files["onnx"], files["contract"], RobotProfile.from_task_config())
    env = DollyInEnv(task=policy.task, start=run["start"], max_steps=steps_for(run["max_seconds"]))
    obs, info = env.reset(seed=run["seed"], options={"start": run["start"]})
    ws.send_json({"type": "run_started", "run_id": run["run_id"], "start": run["start"], "seed": run["seed"]})
    total, step, done = 0.0, 0, False
    while not done:
        action = policy.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        framing, pose, turret = info["framing"], info["robot"], info["turret"]
        ws.send_json(
            {
                "type": "telemetry",
                "run_id": run["run_id"],
                "step": step,
                "t": (step + 1) / 30,
                "framing": framing,
                "pose": {"x": pose["x"], "y": pose["y"], "yaw": pose["yaw"], **turret},
                "action": [float(a) for a in action],
                "reward": reward,
            }
        )
        if frame_every and step % frame_every == 0:
            ws.send_json({"type": "frame", "run_id": run["run_id"], "step": step, "jpeg_b64": tiny_jpeg()})
        step += 1
        done = terminated or truncated
    env.close()
    ws.send_json(
        {
            "type": "run_finished",
            "run_id": run["run_id"],
            "outcome": info["outcome"],
            "steps": step,
            "total_reward": total,
        }
    )
    return {"steps": step, "total_reward": total, "outcome": info["outcome"]}


def tiny_jpeg() -> str:
    ok, encoded = cv2.imencode(".jpg", np.full((8, 12, 3), 128, dtype=np.uint8))
    assert ok
    return base64.b64encode(encoded.tobytes()).decode()


# -- registration and tokens -------------------------------------------------------------------


def test_a_robot_is_registered_with_a_token_shown_once_and_stored_as_its_hash(client):
    robot_id, token = register(client)
    assert len(token) >= 40
    listed = client.get("/api/robots").json()
    assert listed["total"] == 1 and "token" not in listed["items"][0]
    assert listed["items"][0] | {"online": False, "deploy_status": "none", "backend": "twin"} == listed["items"][0]
    with client.app.state.studio.db.engine.connect() as connection:
        stored = connection.execute(text("SELECT token_hash FROM robots WHERE id = :id"), {"id": robot_id}).scalar()
    assert stored == hashlib.sha256(token.encode()).hexdigest()

    assert client.post("/api/robots", json={"name": "rosie", "backend": "twin"}).status_code == 409
    assert client.post("/api/robots", json={"name": "other", "backend": "roomba"}).status_code == 422
    assert client.get("/api/robots").json()["total"] == 1


def test_wrong_and_revoked_tokens_are_refused_on_the_socket_and_the_downloads(client):
    robot_id, token = register(client)
    for headers in ({}, bearer("not-the-token"), {"Authorization": token}):
        with client.websocket_connect("/ws/agent", headers=headers) as ws:
            expect_refused(ws)
        assert client.get(f"/api/robots/{robot_id}/policy/onnx", headers=headers).status_code == 401
    assert client.get(f"/api/robots/{robot_id}/policy/onnx", headers=bearer(token)).status_code == 404  # none deployed

    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        assert client.delete(f"/api/robots/{robot_id}/token").json()["token_revoked"] is True
        expect_close(ws, p.CLOSE_UNAUTHORISED)  # the open connection goes at once
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        expect_refused(ws)
    assert client.get(f"/api/robots/{robot_id}/policy/contract", headers=bearer(token)).status_code == 401

    rotated = client.post(f"/api/robots/{robot_id}/token").json()["token"]
    assert rotated != token
    with client.websocket_connect("/ws/agent", headers=bearer(rotated)) as ws:
        hello(ws)
        newer = client.post(f"/api/robots/{robot_id}/token").json()["token"]
        expect_close(ws, p.CLOSE_UNAUTHORISED)  # rotating closes the connection of the old token
    with client.websocket_connect("/ws/agent", headers=bearer(rotated)) as ws:
        expect_refused(ws)
    with client.websocket_connect("/ws/agent", headers=bearer(newer)) as ws:
        assert hello(ws)["robot_id"] == robot_id


def test_registering_by_name_creates_once_then_rekeys(client):
    """What `dolly up` and `dolly agent --register` do: one robot per name, a fresh token each start."""
    registry = RobotRegistry(client.app.state.studio.db)
    first, token = registry.register("twin", "twin")
    again, fresh = registry.register("twin", "twin")
    assert again.id == first.id and fresh != token
    assert client.get("/api/robots").json()["total"] == 1
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        expect_refused(ws)  # the old start's token is gone
    with client.websocket_connect("/ws/agent", headers=bearer(fresh)) as ws:
        assert hello(ws)["robot_id"] == first.id


# -- the connection ------------------------------------------------------------------------------


def test_hello_is_welcomed_and_the_robot_shows_online_with_its_capabilities(client):
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        welcome = hello(ws, tasks=("base", "full"))
        assert welcome["robot_id"] == robot_id and welcome["heartbeat_s"] == 1.0
        shown = heard_online(client, ws, robot_id)
        assert shown["capabilities"]["tasks"] == ["base", "full"] and shown["last_heartbeat_at"] is not None
    wait_until(lambda: not robot(client, robot_id)["online"])


def test_the_first_message_must_be_hello(client):
    _, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        ws.send_json({"type": "heartbeat", "t": 1.0})
        assert "hello" in ws.receive_json()["detail"]
        expect_close(ws, 1008)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        ws.send_json(
            {"type": "hello", "name": "rosie", "backend": "ros2", "capabilities": {"tasks": ["base"], "control_hz": 30}}
        )
        assert "registered as 'twin'" in ws.receive_json()["detail"]
        expect_close(ws, 1008)


def test_malformed_messages_are_answered_with_errors_and_the_connection_stays_up(client):
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        bad = [
            "not json",
            json.dumps({"type": "teleport"}),
            json.dumps({"type": "heartbeat", "t": "soon"}),
            json.dumps(
                {
                    "type": "telemetry",
                    "run_id": 99,
                    "step": 0,
                    "t": 0,
                    "framing": {"x": 1, "y": 1, "area": 1, "visible": True},
                    "pose": {"x": 0, "y": 0, "yaw": 0},
                    "action": [0, 0],
                    "reward": 0,
                }
            ),
            "x" * (p.MAX_MESSAGE_BYTES + 1),
        ]
        details = []
        for message in bad:
            ws.send_text(message)
            answer = ws.receive_json()
            assert answer["type"] == "error"
            details.append(answer["detail"])
        assert "run 99 is not in progress" in details[3] and "over the limit" in details[4]
        assert client.post(f"/api/robots/{robot_id}/estop").status_code == 202
        assert ws.receive_json()["type"] == "estop"  # still connected, still listening
        for _ in range(20):
            ws.send_text("{")
        expect_close(ws, 1008)  # twenty in a row: given up on


def test_a_second_connection_of_the_same_robot_replaces_the_first(client):
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as first:
        hello(first)
        with client.websocket_connect("/ws/agent", headers=bearer(token)) as second:
            hello(second)
            expect_close(first, p.CLOSE_REPLACED)
            assert robot(client, robot_id)["online"]
            client.post(f"/api/robots/{robot_id}/estop", json={"reason": "test"})
            assert second.receive_json() == {"type": "estop", "reason": "test"}


# -- deploying ---------------------------------------------------------------------------------


def test_a_policy_is_deployed_and_fetched_with_the_robots_token(client, add_policy):
    policy_id = add_policy("base")
    robot_id, token = register(client)
    assert client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": policy_id}).status_code == 409  # offline
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        assert client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": 999}).status_code == 404
        full = add_policy("full")
        refused = client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": full})
        assert refused.status_code == 409 and "full policy" in refused.json()["detail"]
        assert robot(client, robot_id)["deploy_status"] == "none"  # a refused request changes nothing
        files = deploy_ready(client, ws, robot_id, token, policy_id)
    shown = robot(client, robot_id)
    assert (shown["deployed_policy_id"], shown["deploy_status"]) == (policy_id, "ready")
    other = register(client, "other")[1]
    assert client.get(f"/api/robots/{robot_id}/policy/onnx", headers=bearer(other)).status_code == 401

    deployed = {"policy_id": policy_id, "sha256": files["contract"]["onnx"]["sha256"]}
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws, deployed=deployed)  # it still holds the policy: ready, nothing sent again
        assert robot(client, robot_id)["deploy_status"] == "ready"
        client.post(f"/api/robots/{robot_id}/estop")
        assert ws.receive_json()["type"] == "estop"
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)  # it lost it: sent again
        assert ws.receive_json()["type"] == "deploy"
        ws.send_json({"type": "deploy_status", "policy_id": policy_id, "status": "refused", "reason": "limits"})
        wait_until(lambda: robot(client, robot_id)["deploy_status"] == "refused")
        assert robot(client, robot_id)["deploy_reason"] == "limits"


def test_a_policy_that_is_not_ready_is_refused_unless_forced_and_the_refusal_changes_nothing(client, add_policy):
    ready = add_policy()
    not_ready = {
        add_policy(metrics={"overall": {"framed_rate": 0.4, "success_rate": 0.9}}): "frames 40% of evaluation shots, "
        "below 90%",
        add_policy(metrics={}): "not evaluated",
        add_policy(metrics={"overall": {"success_rate": 1.0}}): "no framed rate measured",  # an older evaluation
    }
    shown = {p["id"]: p for p in client.get("/api/policies").json()["items"]}
    assert (shown[ready]["ready"], shown[ready]["readiness"]) == (True, "")
    for policy_id, reason in not_ready.items():
        assert shown[policy_id]["ready"] is False and shown[policy_id]["readiness"].startswith(reason)
    assert client.get(f"/api/policies/{policy_id}").json()["readiness"] == shown[policy_id]["readiness"]

    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, ready)  # a ready policy needs no force
        state = ("deployed_policy_id", "deploy_status", "deploy_reason")
        for policy_id, reason in not_ready.items():
            ws.send_json({"type": "heartbeat", "t": time.monotonic()})  # online however slow the machine
            refused = client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": policy_id})
            assert refused.status_code == 409, refused.text
            assert reason in refused.json()["detail"] and '"force": true' in refused.json()["detail"]
            shown_robot = robot(client, robot_id)
            assert [shown_robot[k] for k in state] == [ready, "ready", ""]  # untouched: still the ready one
        weak = next(iter(not_ready))
        forced = client.post(f"/api/robots/{robot_id}/deploy", json={"policy_id": weak, "force": True})
        assert forced.status_code == 202, forced.text
        assert (forced.json()["deployed_policy_id"], forced.json()["deploy_status"]) == (weak, "pending")
        sent = ws.receive_json()  # the first message since the ready deploy: the refusals sent nothing
        assert (sent["type"], sent["policy_id"]) == ("deploy", weak)


# -- runs --------------------------------------------------------------------------------------


def test_a_run_is_recorded_with_its_real_and_sim_series(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        assert client.post(f"/api/robots/{robot_id}/run", json={}).status_code == 409  # no policy ready
        files = deploy_ready(client, ws, robot_id, token, policy_id)
        created = client.post(f"/api/robots/{robot_id}/run", json={"start": "P1", "max_seconds": 2, "frame_hz": 0})
        assert created.status_code == 201, created.text
        run_id = created.json()["id"]
        assert created.json()["status"] == "queued" and created.json()["seed"] is not None  # the studio drew it
        assert client.post(f"/api/robots/{robot_id}/run", json={}).status_code == 409  # one at a time
        run = ws.receive_json()
        assert run | {"type": "run", "run_id": run_id, "start": "P1", "max_seconds": 2.0} == run
        played = play_run(ws, run, files)
        finished = wait_until(lambda: (r := client.get(f"/api/runs/{run_id}").json())["status"] == "finished" and r)

    assert (finished["steps"], finished["outcome"]) == (played["steps"], played["outcome"])
    assert finished["total_reward"] == pytest.approx(played["total_reward"])
    assert finished["sim_total_reward"] == pytest.approx(played["total_reward"])  # the twin ran the same episode
    real, sim = finished["series"]["real"], finished["series"]["sim"]
    assert len(real["t"]) == len(sim["t"]) == played["steps"]
    for name in ("x", "y", "area", "pose_x", "pose_y", "yaw", "reward"):
        assert real[name] == pytest.approx(sim[name], abs=1e-5), name
    assert len(real["action"]) == played["steps"] and "action" not in sim
    on_disk = json.loads((client.app.state.studio.settings.data_dir / "runs" / f"run-{run_id:06d}.json").read_text())
    assert on_disk["real"]["area"] == real["area"]

    listed = client.get("/api/runs", params={"robot_id": robot_id, "include_series": False}).json()
    assert listed["total"] == 1 and listed["items"][0]["series"] is None
    report = client.get(f"/api/policies/{policy_id}/sim2real").json()
    left = report["starts"][0]
    assert left["runs"] == 1 and left["area"]["srcc"] == pytest.approx(1.0)


def test_a_run_fails_when_its_agent_goes_away(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, policy_id)
        run_id = client.post(f"/api/robots/{robot_id}/run", json={"start": "P3"}).json()["id"]
        ws.send_json({"type": "run_started", "run_id": run_id, "start": "P3"})
        ws.send_json({"type": "safety", "run_id": run_id, "event": "clamped", "detail": "speed", "step": 0})
        # Gone only once the studio took the event in: TestClient's exit cancels a handler
        # still saving it (a real server reads what arrived before the disconnect).
        wait_until(
            lambda: (run := client.get(f"/api/runs/{run_id}").json())["status"] == "running" and run["safety_events"]
        )
    failed = wait_until(lambda: (r := client.get(f"/api/runs/{run_id}").json())["status"] == "failed" and r)
    assert "disconnected" in failed["reason"]
    assert [e["event"] for e in failed["safety_events"]] == ["clamped"]


def test_estop_reaches_the_agent_at_once_with_or_without_a_run(client):
    robot_id, token = register(client)
    assert client.post(f"/api/robots/{robot_id}/estop").status_code == 409  # not connected: nothing to stop
    assert client.post("/api/robots/999/estop").status_code == 404
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        answer = client.post(f"/api/robots/{robot_id}/estop", json={"reason": "person in the way"})
        assert answer.status_code == 202 and answer.json() == {"robot_id": robot_id, "sent": True, "run_id": None}
        assert ws.receive_json() == {"type": "estop", "reason": "person in the way"}


def test_the_live_feed_streams_real_and_sim_steps_and_frames(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        files = deploy_ready(client, ws, robot_id, token, policy_id)
        with client.websocket_connect(f"/ws/robots/{robot_id}/live") as browser:
            assert browser.receive_json()["type"] == "status"
            client.post(f"/api/robots/{robot_id}/run", json={"start": "P3", "max_seconds": 0.2, "frame_hz": 10})
            play_run(ws, ws.receive_json(), files, frame_every=3)
            seen: dict[str, Any] = {"types": set(), "frames": set()}
            while "run_finished" not in seen["types"]:
                message = browser.receive()
                if message.get("bytes") is not None:
                    seen["frames"].add(message["bytes"][0])
                    assert message["bytes"][1:3] == b"\xff\xd8"  # a JPEG after the tag
                else:
                    item = json.loads(message["text"])
                    seen["types"].add(item["type"])
                    if item["type"] == "step":
                        assert item["sim"]["area"] == pytest.approx(item["real"]["area"], abs=1e-5)
            assert {"step", "run_finished"} <= seen["types"] and seen["frames"] == {0x01, 0x02}
    with client.websocket_connect("/ws/robots/999/live") as browser:
        expect_close(browser, 4404)


def test_a_sim_to_real_campaign_runs_every_start_and_fills_the_tables(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        assert client.post(f"/api/robots/{robot_id}/sim2real", json={}).status_code == 409  # nothing ready
        # No campaign yet: the robot says so, and a page need not ask for one (404).
        assert client.get(f"/api/robots/{robot_id}").json()["campaign_id"] is None
        files = deploy_ready(client, ws, robot_id, token, policy_id)
        plan = {"runs_per_start": 1, "random_runs": 2, "max_seconds": 0.5, "seed": 100}
        started = client.post(f"/api/robots/{robot_id}/sim2real", json=plan)
        assert started.status_code == 202, started.text
        assert client.get(f"/api/robots/{robot_id}").json()["campaign_id"] == started.json()["id"]
        assert started.json()["starts"] == ["P1", "P3", "P5", "random", "random"]
        assert client.post(f"/api/robots/{robot_id}/run", json={}).status_code == 409  # the campaign holds it
        runs = []
        for _ in range(5):
            run = ws.receive_json()
            assert run["type"] == "run" and run["realtime"] is False
            runs.append(run)
            play_run(ws, run, files)
        progress = wait_until(
            lambda: (c := client.get(f"/api/robots/{robot_id}/sim2real").json())["status"] != "running" and c
        )
    assert progress["status"] == "finished" and progress["runs_done"] == 5
    assert [r["seed"] for r in runs] == [100, 101, 102, 103, 104]
    campaign_runs = client.get("/api/runs", params={"campaign_id": progress["id"]}).json()
    assert [r["start"] for r in campaign_runs["items"]] == ["P1", "P3", "P5", "random", "random"]
    report = client.get(f"/api/policies/{policy_id}/sim2real", params={"robot_id": robot_id}).json()
    assert [row["runs"] for row in report["starts"]] == [1, 1, 1] and report["random"]["runs"] == 2
    markdown = client.get(f"/api/policies/{policy_id}/sim2real", params={"format": "markdown"})
    assert markdown.headers["content-type"].startswith("text/markdown") and "Table II" in markdown.text


def test_cancelling_a_campaign_stops_its_run_and_starts_no_other(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, policy_id)
        client.post(f"/api/robots/{robot_id}/sim2real", json={"runs_per_start": 2, "random_runs": 0})
        run = ws.receive_json()
        ws.send_json({"type": "run_started", "run_id": run["run_id"], "start": run["start"], "seed": run["seed"]})
        cancelled = client.delete(f"/api/robots/{robot_id}/sim2real")
        assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
        assert ws.receive_json()["type"] == "estop"
        ws.send_json({"type": "safety", "run_id": run["run_id"], "event": "estop", "detail": "campaign cancelled"})
        ws.send_json(
            {
                "type": "run_finished",
                "run_id": run["run_id"],
                "outcome": "stopped",
                "reason": "estop",
                "steps": 0,
                "total_reward": 0,
            }
        )
        stopped = wait_until(
            lambda: (r := client.get(f"/api/runs/{run['run_id']}").json())["status"] == "stopped" and r
        )
        assert stopped["safety_events"][0]["event"] == "estop"
        assert client.delete(f"/api/robots/{robot_id}/sim2real").status_code == 409  # over already
        assert client.get("/api/runs", params={"robot_id": robot_id}).json()["total"] == 1


def test_an_agent_that_answers_a_run_with_an_error_fails_it(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, policy_id)
        run_id = client.post(f"/api/robots/{robot_id}/run", json={"start": "P2"}).json()["id"]
        ws.receive_json()
        ws.send_json({"type": "error", "detail": "the base is not calibrated"})
        failed = wait_until(lambda: (r := client.get(f"/api/runs/{run_id}").json())["status"] == "failed" and r)
        assert failed["reason"] == "the agent: the base is not calibrated"
        assert client.post(f"/api/robots/{robot_id}/run", json={"start": "P2"}).status_code == 201  # free again


def migrated_data_dir(tmp_path: Path, sqlite_template: Path) -> Path:
    """A data folder holding a copy of the migrated SQLite database (migrating takes longer)."""
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    shutil.copyfile(sqlite_template, data_dir / "studio.db")
    return data_dir


def test_runs_that_a_stopped_server_left_running_are_failed_on_restart(tmp_path, sqlite_template):
    settings = Settings(data_dir=migrated_data_dir(tmp_path, sqlite_template))
    with LoopbackClient(create_app(settings)) as client:
        from app.robots.runs import RunStore

        robot_id, _ = register(client)
        studio = client.app.state.studio
        store = RunStore(studio.db, studio.storage)
        run = store.create(robot_id, policy_id=1, start="P3", seed=0)
        store.update(run.id, status="running")  # as a server killed mid-run leaves it
    with LoopbackClient(create_app(settings)) as client:
        restarted = client.get(f"/api/runs/{run.id}").json()
        assert restarted["status"] == "failed" and "studio stopped" in restarted["reason"]
        assert restarted["series"]["real"]["t"] == []


def test_the_series_of_a_run_in_progress_are_flushed_at_least_once_a_second(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, policy_id)
        run_id = client.post(f"/api/robots/{robot_id}/run", json={"start": "P3"}).json()["id"]
        path = client.app.state.studio.settings.data_dir / "runs" / f"run-{run_id:06d}.json"
        step = {"framing": {"x": 60, "y": 40, "area": 2, "visible": True}, "pose": {"x": 0, "y": -7, "yaw": 1.57}}
        # Stream steps at an agent's pace until the file holds two or more of them: written
        # while the run is running, so only the periodic flush can have written it.
        sent, deadline = 0, time.monotonic() + 60
        while len((saved := json.loads(path.read_text()))["real"]["t"]) < 2:
            assert time.monotonic() < deadline, f"{sent} steps sent over a minute, none flushed"
            message = {"type": "telemetry", "run_id": run_id, "step": sent, "t": sent / 30, "action": [0, 0]}
            ws.send_json({**message, "reward": 0.1, **step})
            sent += 1
            time.sleep(SERIES_FLUSH_S / 20)
        assert len(saved["sim"]["t"]) == len(saved["real"]["t"])  # the twin stepped once per telemetry message
        live = client.get(f"/api/runs/{run_id}").json()
        assert live["status"] == "running" and live["series"]["real"]["area"][:2] == [2, 2]


def test_deleting_a_robot_deletes_its_runs_and_disconnects_it(client, add_policy):
    policy_id = add_policy()
    robot_id, token = register(client)
    with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
        hello(ws)
        deploy_ready(client, ws, robot_id, token, policy_id)
        run_id = client.post(f"/api/robots/{robot_id}/run", json={"start": "P3"}).json()["id"]
        assert client.delete(f"/api/robots/{robot_id}").status_code == 204
        expect_close(ws, p.CLOSE_UNAUTHORISED)
    assert client.get(f"/api/robots/{robot_id}").status_code == 404
    assert client.get(f"/api/runs/{run_id}").status_code == 404
    assert not (client.app.state.studio.settings.data_dir / "runs" / f"run-{run_id:06d}.json").exists()
    assert client.delete(f"/api/robots/{robot_id}").status_code == 404


def test_the_robot_routes_are_in_the_openapi_spec_with_their_models(client):
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    created = paths["/api/robots"]["post"]["responses"]["201"]["content"]["application/json"]["schema"]
    assert created["$ref"].endswith("/RobotCreated")
    for path in (
        "/api/robots/{robot_id}",
        "/api/robots/{robot_id}/token",
        "/api/robots/{robot_id}/deploy",
        "/api/robots/{robot_id}/run",
        "/api/robots/{robot_id}/estop",
        "/api/robots/{robot_id}/sim2real",
        "/api/robots/{robot_id}/policy/onnx",
        "/api/runs",
        "/api/runs/{run_id}",
        "/api/policies/{policy_id}/sim2real",
    ):
        assert path in paths, path
    schemas = spec["components"]["schemas"]
    assert {"RobotPublic", "RunPublic", "CampaignPublic", "Sim2RealReport"} <= set(schemas)
    assert schemas["DeployRequest"]["properties"]["force"]["default"] is False
    assert {"ready", "readiness"} <= set(schemas["PolicyPublic"]["required"])
    assert "not ready" in paths["/api/robots/{robot_id}/deploy"]["post"]["responses"]["409"]["description"]


def test_a_robot_that_stops_heartbeating_shows_offline_while_still_connected(tmp_path, sqlite_template):
    settings = Settings(data_dir=migrated_data_dir(tmp_path, sqlite_template), agent_heartbeat_s=0.2)
    with LoopbackClient(create_app(settings), base_url="http://127.0.0.1") as client:
        robot_id, token = register(client)
        with client.websocket_connect("/ws/agent", headers=bearer(token)) as ws:
            assert hello(ws)["heartbeat_s"] == 0.2
            heard_online(client, ws, robot_id)
            # Silent from here: offline after three missed heartbeats, with the socket open.
            wait_until(lambda: not robot(client, robot_id)["online"])
            refused = client.post(f"/api/robots/{robot_id}/run", json={})
            assert refused.status_code == 409 and "offline" in refused.json()["detail"]
            heard_online(client, ws, robot_id)  # heard again: online again


def test_the_sim_twin_holds_its_last_step_once_its_episode_ends(onnx_file):
    from app.robots.shadow import ShadowRun
    from worker.export import make_contract

    contract = make_contract("base", "ppo", 1, onnx_file)
    shadow = ShadowRun(onnx_file.read_bytes(), contract, "P3", seed=0, max_steps=5)
    try:
        steps = [shadow.step() for _ in range(7)]
        assert all(step is not None for step in steps[:5]) and steps[5:] == [None, None]
        assert shadow.outcome == "timeout" and shadow.latest == steps[4] and shadow.steps == 5
        assert shadow.finish() == []
        assert shadow.jpeg()[:2] == b"\xff\xd8"
    finally:
        shadow.close()
