"""`dolly serve`: a real server on loopback, and what it refuses."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from app.library.filters import DemoFilter
from tests.test_cli import DOLLY


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def http(method: str, url: str, body: dict | None = None) -> tuple[int, dict]:
    data = None if body is None else json.dumps(body).encode()
    request = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, json.loads(response.read() or b"null")
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read() or b"null")


@pytest.fixture
def server(tmp_path: Path):
    port = free_port()
    env = {**os.environ, "DOLLY_DATA_DIR": str(tmp_path / "data"), "DOLLY_PORT": str(port)}
    seeded = subprocess.run(
        [DOLLY, "demos", "seed", "--task", "base", "--count", "3"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert seeded.returncode == 0, seeded.stderr
    process = subprocess.Popen([DOLLY, "serve"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 240
    while True:
        try:
            if http("GET", f"{base}/api/health")[0] == 200:
                break
        except OSError:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                raise AssertionError(f"dolly serve did not come up: {process.stderr.read()}") from None
            time.sleep(0.2)
    yield base
    process.terminate()
    process.wait(timeout=30)


def test_a_real_server_on_loopback_serves_the_library(server):
    status, body = http("GET", f"{server}/api/demos?tag=synthetic")
    assert status == 200 and body["total"] == 3
    demo_id = body["items"][0]["id"]
    status, body = http("PATCH", f"{server}/api/demos/{demo_id}", {"rating": 5, "tags": ["best"]})
    assert status == 200 and body["rating"] == 5
    status, body = http("POST", f"{server}/api/datasets", {"name": "best", "filter": {"tag": ["best"]}})
    assert status == 201 and body["demo_count"] == 1
    assert http("GET", f"{server}/api/demos/123456")[0] == 404


def test_serve_refuses_to_bind_beyond_loopback_with_the_default_secret(tmp_path):
    env = {**os.environ, "DOLLY_DATA_DIR": str(tmp_path / "data")}
    env.pop("DOLLY_SECRET_KEY", None)
    result = subprocess.run(
        [DOLLY, "serve", "--host", "0.0.0.0", "--port", str(free_port())],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "DOLLY_SECRET_KEY" in result.stderr


def test_the_server_starts_without_importing_torch(tmp_path):
    probe = (
        "import sys; from app.api.main import create_app; from app.core.config import Settings;"
        f"create_app(Settings(data_dir={str(tmp_path)!r}));"
        "heavy = ('torch', 'imitation', 'stable_baselines3', 'pybullet');"
        "print(sorted(m for m in heavy if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_an_empty_library_gets_sample_demos_once(studio):
    from app.launcher import SAMPLE_DEMOS, seed_samples

    assert seed_samples(studio) == sum(count for _, count in SAMPLE_DEMOS)
    demos, total = studio.library.search(DemoFilter(tag=["sample"]), limit=100)
    assert total == 10 and {d.task for d in demos} == {"base", "full"}
    assert {d.start for d in demos} == {"P1", "P2", "P3", "P4", "P5"}
    assert seed_samples(studio) == 0  # not again once the library has demos


def test_dolly_up_brings_a_twin_robot_online_and_takes_it_down_on_ctrl_c(tmp_path):
    import signal

    port = free_port()
    env = {**os.environ, "DOLLY_DATA_DIR": str(tmp_path / "data")}
    command = [DOLLY, "up", "--port", str(port), "--no-viewer", "--no-worker", "--no-samples"]
    base = f"http://127.0.0.1:{port}"

    def twin_robots() -> list[dict]:
        try:
            return [r for r in http("GET", f"{base}/api/robots")[1]["items"] if r["name"] == "twin"]
        except OSError:
            return []

    for _ in range(2):  # the second start re-keys the same robot
        process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 240  # generous: a busy machine starts the agent slowly
            while not (robots := twin_robots()) or not robots[0]["online"]:
                assert process.poll() is None and time.monotonic() < deadline, "the twin never came online"
                time.sleep(0.5)
            assert len(robots) == 1 and robots[0]["backend"] == "twin"
            assert "P3" in robots[0]["capabilities"]["starts"]
        finally:
            process.send_signal(signal.SIGINT)
            assert process.wait(timeout=60) == 0
    agents = subprocess.run(["pgrep", "-f", f"agent --studio {base}"], capture_output=True, text=True)
    assert agents.stdout.strip() == ""  # the agent went down with the studio
