"""SIGTERM stops `dolly serve`, `dolly up` and `dolly agent` within 10 s, with exit status
0, also while what they depend on is unreachable or holds on: a browser tab with its
WebSocket open, a busy worker, a studio that is down or answers nothing. Real processes,
real signals. (The worker's own stops: tests/worker/test_graceful_stop.py.)

The bound is the issue's (`docker stop` sends SIGTERM and kills 10 s later) and is each
test's only timing assertion; everything else waits on a condition: a line in the
output, a port answering, a job running.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.app.test_serve import free_port, http
from tests.test_cli import DOLLY

STOP_WITHIN_S = 10.0
"""What a stop may take: `docker stop`'s grace before it kills."""
START_WITHIN_S = 180.0
"""Generous: the first start of a process imports torch on a busy machine."""


class Output:
    """What a process writes (stdout and stderr together), read as it comes, so that a
    test waits on a line rather than for a fixed time."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        assert process.stdout is not None
        self.lines: list[str] = []
        self._closed = False
        self._changed = threading.Condition()
        threading.Thread(target=self._read, args=(process.stdout,), daemon=True).start()

    def _read(self, stream: object) -> None:
        for line in stream:  # type: ignore[attr-defined]
            with self._changed:
                self.lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self._closed = True
            self._changed.notify_all()

    @property
    def text(self) -> str:
        with self._changed:
            return "".join(self.lines)

    def wait_for(self, text: str, timeout_s: float = START_WITHIN_S) -> None:
        """Until a line holds `text`; fails when the process ends first or after `timeout_s`."""
        with self._changed:
            self._changed.wait_for(lambda: self._closed or any(text in line for line in self.lines), timeout_s)
            if not any(text in line for line in self.lines):
                raise AssertionError(f"no line with {text!r}; the output:\n{''.join(self.lines)}")


def sigterm_and_time(
    process: subprocess.Popen[str], output: Output | None = None, stop: signal.Signals = signal.SIGTERM
) -> float:
    """SIGTERM (or `stop`) `process`, require it gone within STOP_WITHIN_S; returns how long
    it took. With its `output`, a failure shows what the process said."""
    sent = time.monotonic()
    process.send_signal(stop)
    try:
        process.wait(timeout=STOP_WITHIN_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        said = f"; its output:\n{output.text[-4000:]}" if output is not None else ""
        raise AssertionError(f"still running {STOP_WITHIN_S:.0f} s after SIGTERM{said}") from None
    took = time.monotonic() - sent
    print(f"{process.args}: stopped {took:.2f} s after SIGTERM, status {process.returncode}")
    return took


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def start_dolly(*args: str, ignore_sigint: bool = False, **env: str) -> tuple[subprocess.Popen[str], Output]:
    """`dolly ARGS` with its output read as it comes; `ignore_sigint` starts it the way a
    shell starts a background job (SIGINT ignored, so no KeyboardInterrupt)."""
    process = subprocess.Popen(
        [DOLLY, *args],
        env={**os.environ, **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=_ignore_sigint if ignore_sigint else None,
    )
    return process, Output(process)


def wait_until(check: object, what: str, timeout_s: float = START_WITHIN_S) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if check():  # type: ignore[operator]
                return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.2)


@pytest.fixture
def processes() -> Iterator[list[subprocess.Popen[str]]]:
    """Processes a test starts; any left running are killed after it."""
    started: list[subprocess.Popen[str]] = []
    yield started
    for process in started:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=30)


def test_dolly_serve_stops_on_sigterm_with_a_teleop_tab_connected(tmp_path: Path, processes: list) -> None:
    from websockets.sync.client import connect

    port = free_port()
    server, output = start_dolly("serve", "--port", str(port), DOLLY_DATA_DIR=str(tmp_path / "data"))
    processes.append(server)
    wait_until(lambda: http("GET", f"http://127.0.0.1:{port}/api/health")[0] == 200, "dolly serve to answer")
    with connect(f"ws://127.0.0.1:{port}/ws/teleop", max_size=None, open_timeout=60) as tab:
        assert json.loads(tab.recv(timeout=60))["type"] == "hello"  # the tab is driving
        sigterm_and_time(server)
    assert server.returncode == 0, output.text


@pytest.mark.slow
def test_dolly_up_stops_on_sigterm_with_its_twin_online_and_its_worker_busy(tmp_path: Path, processes: list) -> None:
    """The worker runs an evaluation of thousands of episodes (which does not check for a
    stop), the twin's agent is connected, the 3D viewer is up."""
    port, viewer_port = free_port(), free_port()
    up, output = start_dolly(
        "up", "--port", str(port), "--viewer-port", str(viewer_port), "--no-samples", DOLLY_DATA_DIR=str(tmp_path)
    )
    processes.append(up)
    base = f"http://127.0.0.1:{port}"
    long_eval = {"kind": "eval", "task": "base", "config": {"eval": {"episodes": 5000, "per_canonical_start": 1}}}
    wait_until(lambda: http("GET", f"{base}/api/health")[0] == 200, "dolly up to answer")
    status, job = http("POST", f"{base}/api/jobs", long_eval)
    assert status == 201, job
    wait_until(lambda: http("GET", f"{base}/api/jobs/{job['id']}")[1]["status"] == "running", "the worker to start")
    wait_until(lambda: any(r["online"] for r in http("GET", f"{base}/api/robots")[1]["items"]), "the twin online")
    # Training yields the CPU, the twin's control loop takes it first (every thread of each).
    priorities = children_priorities(up.pid)
    assert priorities["worker"] == {10}, priorities
    assert priorities["agent"] == ({-10} if os.geteuid() == 0 else {0}), priorities
    sigterm_and_time(up)
    assert up.returncode == 0, output.text
    assert "Dolly Studio stopped." in output.text


def children_priorities(pid: int) -> dict[str, set[int]]:
    """The nice values of the threads of `pid`'s `dolly worker` and `dolly agent` children."""
    children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    found: dict[str, set[int]] = {}
    for child in children:
        command = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        kind = next((k for k in ("worker", "agent") if k.encode() in command), None)
        if kind is not None:
            tasks = Path(f"/proc/{child}/task").iterdir()
            found[kind] = {int(Path(t, "stat").read_text().rsplit(")", 1)[1].split()[16]) for t in tasks}
    return found


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "Ctrl-C"])
def test_dolly_agent_stops_on_sigterm_while_the_studio_is_down(tmp_path: Path, processes: list, stop) -> None:
    """Ctrl-C too, even started with SIGINT ignored (as a shell's background job is)."""
    studio = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    agent, output = start_dolly(
        "agent", "--studio", studio, "--name", "bot", "--token", "t", "--state-dir", str(tmp_path / "agent"),
        ignore_sigint=True,
    )  # fmt: skip
    processes.append(agent)
    output.wait_for("retrying in")  # in its reconnect backoff
    sigterm_and_time(agent, output, stop)
    assert agent.returncode == 0, output.text


class SilentStudio:
    """A studio that accepts the agent's WebSocket and then says nothing, not even to a
    close (a hung server, a proxy whose backend is gone)."""

    def __init__(self) -> None:
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.listener.getsockname()[1]}"
        self.upgraded = threading.Event()
        self._held: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                connection, _ = self.listener.accept()
            except OSError:  # closed
                return
            self._held.append(connection)
            request = b""
            while b"\r\n\r\n" not in request:
                request += connection.recv(4096)
            key = next(
                line.split(b":", 1)[1].strip()
                for line in request.split(b"\r\n")
                if line.lower().startswith(b"sec-websocket-key:")
            )
            accept = base64.b64encode(hashlib.sha1(key + b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11").digest())
            connection.sendall(
                b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                b"Sec-WebSocket-Accept: " + accept + b"\r\n\r\n"
            )
            self.upgraded.set()

    def close(self) -> None:
        self.listener.close()
        for connection in self._held:
            connection.close()


def test_dolly_agent_stops_on_sigterm_while_the_studio_says_nothing(tmp_path: Path, processes: list) -> None:
    silent = SilentStudio()
    try:
        agent, output = start_dolly(
            "agent", "--studio", silent.url, "--name", "bot", "--token", "t", "--state-dir", str(tmp_path / "agent")
        )
        processes.append(agent)
        assert silent.upgraded.wait(START_WITHIN_S), output.text  # the agent waits for its welcome
        sigterm_and_time(agent)
        assert agent.returncode == 0, output.text
    finally:
        silent.close()
