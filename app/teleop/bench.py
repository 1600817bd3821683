"""`dolly bench teleop`: frames per second and input-to-frame latency over a real socket.

A `dolly serve` subprocess on loopback (its own temporary library), and a WebSocket
client here that sends controller input at 60 Hz for a while. Each input carries its
send time `t`; the server echoes the `t` of the input each step applied in that step's
telemetry, and the step's JPEG follows. The latency of an input is the time from
sending it to receiving the first frame whose telemetry echoes it (or a later input):
the frame that reflects the command. The baseline of the same run is the socket's
round trip (`ping` to `pong`).

With a policy (`--policy DIR`, or a fresh untrained one), it then measures takeovers:
the policy drives a rollout, and the client presses the dead-man for half a second at a
time. A takeover's latency is the time from sending the first input with the dead-man
held to receiving the first telemetry whose step the operator drove (`driver: "you"`):
the robot obeying the pad. Its goal is one control step (33 ms) plus the socket's round
trip of the same run. Hand-backs (release to `driver: "policy"`) are measured alike.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

GOALS = {"fps": 30.0, "latency_p95_ms": 50.0}
INPUT_HZ = 60.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def _start_server(data_dir: str, port: int) -> subprocess.Popen[str]:
    env = {**os.environ, "DOLLY_DATA_DIR": data_dir, "DOLLY_PORT": str(port)}
    process = subprocess.Popen(
        [sys.executable, "-m", "dolly", "serve"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2):
                return process
        except OSError:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                output = process.stderr.read() if process.stderr else ""
                raise RuntimeError(f"dolly serve did not start: {output}") from None
            time.sleep(0.2)


def _percentile(values: list[float], q: float) -> float:
    return round(float(np.percentile(values, q)), 2) if values else float("nan")


def register_policy_folder(data_dir: Path, policy_folder: Path) -> int:
    """Put an exported policy (`policy.onnx`, `contract.json`) into a library's registry."""
    from app.core.config import Settings
    from app.core.storage import sha256_of_file
    from app.studio import Studio

    studio = Studio(Settings(data_dir=data_dir))
    try:
        contract = json.loads((policy_folder / "contract.json").read_text())
        policy = studio.policies.create(algo=str(contract.get("algo", "ppo")), task=contract["task"])
        assert policy.id is not None
        folder = studio.policies.folder(policy.id)
        folder.mkdir(parents=True, exist_ok=True)
        onnx = Path(shutil.copy(policy_folder / "policy.onnx", folder / "policy.onnx"))
        (folder / "contract.json").write_text(json.dumps({**contract, "policy_id": policy.id}, indent=2))
        files = {"onnx": onnx, "contract": folder / "contract.json"}
        studio.policies.update(
            policy.id, artifacts={name: {"file": f.name, "sha256": sha256_of_file(f)} for name, f in files.items()}
        )
        return policy.id
    finally:
        studio.close()


def bench_teleop(seconds: float = 10.0, policy_folder: Path | None = None, takeovers: int = 20) -> dict[str, Any]:
    """Free driving for `seconds`; then, given a policy, `takeovers` takeovers of its rollouts."""
    from websockets.sync.client import connect

    with tempfile.TemporaryDirectory(prefix="dolly-bench-teleop-") as folder:
        policy_id = register_policy_folder(Path(folder), policy_folder) if policy_folder is not None else None
        port = _free_port()
        server = _start_server(folder, port)
        try:
            with connect(f"ws://127.0.0.1:{port}/ws/teleop", max_size=None) as ws:
                hello = json.loads(ws.recv())
                report = _measure(ws, seconds)
                report["frame"] = f"{hello['frame_width']} x {hello['frame_height']} JPEG with the overlay"
                if policy_id is not None:
                    report["takeover"] = _measure_takeovers(ws, policy_id, takeovers, 1000.0 / hello["control_hz"])
        finally:
            server.terminate()
            server.wait(timeout=30)
    report["goals"] = GOALS
    report["goals_met"] = {
        "fps": report["fps"] >= GOALS["fps"],
        "latency_p95_ms": report["latency_ms"]["p95"] <= GOALS["latency_p95_ms"],
    }
    if "takeover" in report:
        takeover = report["takeover"]
        report["goals_met"]["takeover_p95_ms"] = takeover["latency_ms"]["p95"] <= takeover["goal_ms"]
    return report


def _measure_takeovers(ws: Any, policy_id: int, presses: int, control_period_ms: float) -> dict[str, Any]:
    """Press and release the dead-man during policy rollouts; the latency of each change of driver."""
    origin = time.perf_counter()

    def now_ms() -> float:
        return (time.perf_counter() - origin) * 1000.0

    hold_ms, input_period_s = 500.0, 1.0 / INPUT_HZ
    ws.send(json.dumps({"type": "rollout", "policy_id": policy_id, "start": "P3"}))
    takeovers: list[float] = []
    handbacks: list[float] = []
    round_trips: list[float] = []
    held = False
    changed_at: float | None = None  # when the current press or release was sent, until it is obeyed
    next_change = now_ms() + hold_ms
    next_input = 0.0
    deadline = now_ms() + presses * 2 * hold_ms * 4 + 10_000
    while len(takeovers) < presses and now_ms() < deadline:
        t = now_ms()
        if t >= next_change and changed_at is None:
            held, changed_at, next_change = not held, t, t + hold_ms
        if t >= next_input:
            buttons = [0, 0, 0, 0, 1 if held else 0, 0]
            ws.send(json.dumps({"type": "input", "axes": [0.0, -0.5, 0.0, 0.0], "buttons": buttons, "t": t}))
            if int(t // 1000) != int((t - input_period_s * 1000) // 1000):
                ws.send(json.dumps({"type": "ping", "t": t}))
            next_input = t + input_period_s * 1000
        try:
            message = ws.recv(timeout=max(0.001, (next_input - now_ms()) / 1000))
        except TimeoutError:
            continue
        arrived = now_ms()
        if isinstance(message, bytes):
            continue
        body = json.loads(message)
        if body["type"] == "pong":
            round_trips.append(arrived - body["t"])
        elif body["type"] == "telemetry":
            if body["recording"]["state"] == "stopped":  # the rollout's episode ended: start another
                ws.send(json.dumps({"type": "discard"}))
                ws.send(json.dumps({"type": "rollout", "policy_id": policy_id, "start": "P3"}))
                changed_at, held = None, False
                continue
            if changed_at is not None and body["driver"] == ("you" if held else "policy"):
                (takeovers if held else handbacks).append(arrived - changed_at)
                changed_at = None
        elif body["type"] == "error":
            raise RuntimeError(f"the rollout failed: {body['message']}")
    ws.send(json.dumps({"type": "discard"}))
    round_trip_p50 = _percentile(round_trips, 50)
    return {
        "presses": len(takeovers),
        "latency_ms": {
            "p50": _percentile(takeovers, 50),
            "p95": _percentile(takeovers, 95),
            "max": round(max(takeovers), 2) if takeovers else float("nan"),
        },
        "hand_back_ms": {"p50": _percentile(handbacks, 50), "p95": _percentile(handbacks, 95)},
        "round_trip_ms": {"p50": round_trip_p50, "samples": len(round_trips)},
        "control_step_ms": round(control_period_ms, 2),
        "goal_ms": round(control_period_ms + round_trip_p50, 2),
    }


def _measure(ws: Any, seconds: float) -> dict[str, Any]:
    origin = time.perf_counter()

    def now_ms() -> float:
        return (time.perf_counter() - origin) * 1000.0

    sent: list[float] = []  # send times (ms) of the inputs, in order
    pings: dict[float, float] = {}
    stop = threading.Event()
    lock = threading.Lock()

    def send_inputs() -> None:
        period, tick = 1.0 / INPUT_HZ, 0
        while not stop.is_set():
            t = now_ms()
            phase = (tick // 60) % 2  # forward for a second, then back: the robot keeps moving
            message = {
                "type": "input",
                "axes": [0.0, -0.8 if phase == 0 else 0.8, 0.0, 0.0],
                "buttons": [0, 0, 0, 0, 1, 0],
                "t": t,
            }
            with lock:
                sent.append(t)
                ws.send(json.dumps(message))
                if tick % 30 == 0:
                    pings[t] = t
                    ws.send(json.dumps({"type": "ping", "t": t}))
            tick += 1
            stop.wait(max(0.0, period - (now_ms() - t) / 1000.0))

    sender = threading.Thread(target=send_inputs, daemon=True)
    latencies: list[float] = []
    round_trips: list[float] = []
    frame_times: list[float] = []
    answered = 0  # inputs[:answered] have their latency already
    echoed: float | None = None
    sender.start()
    warmup_ms = 1000.0
    try:
        while now_ms() < warmup_ms + seconds * 1000.0:
            message = ws.recv(timeout=5)
            arrived = now_ms()
            if isinstance(message, bytes):
                if arrived > warmup_ms:
                    frame_times.append(arrived)
                if echoed is not None:
                    with lock:
                        # Every input sent at or before the echoed one is reflected in this frame.
                        while answered < len(sent) and sent[answered] <= echoed:
                            if arrived > warmup_ms:
                                latencies.append(arrived - sent[answered])
                            answered += 1
                continue
            body = json.loads(message)
            if body["type"] == "telemetry":
                echoed = body["input"]["t"]
            elif body["type"] == "pong" and body["t"] in pings and arrived > warmup_ms:
                round_trips.append(arrived - pings.pop(body["t"]))
    finally:
        stop.set()
        sender.join(timeout=2)
    duration_s = (frame_times[-1] - frame_times[0]) / 1000.0 if len(frame_times) > 1 else float("nan")
    return {
        "seconds": seconds,
        "frames": len(frame_times),
        "fps": round((len(frame_times) - 1) / duration_s, 2) if len(frame_times) > 1 else 0.0,
        "latency_ms": {
            "p50": _percentile(latencies, 50),
            "p95": _percentile(latencies, 95),
            "max": round(max(latencies), 2) if latencies else float("nan"),
            "samples": len(latencies),
        },
        "baseline_round_trip_ms": {
            "p50": _percentile(round_trips, 50),
            "p95": _percentile(round_trips, 95),
            "samples": len(round_trips),
        },
    }


def format_teleop_report(report: dict[str, Any]) -> str:
    latency, baseline = report["latency_ms"], report["baseline_round_trip_ms"]
    met = report["goals_met"]
    return "\n".join(
        [
            f"teleop benchmark: {report['frame']}, {report['seconds']:.0f} s over a loopback WebSocket",
            f"frames per second     {report['fps']:8.2f}   goal >= 30: {'met' if met['fps'] else 'NOT met'}",
            f"input-to-frame        p50 {latency['p50']:7.2f} ms   p95 {latency['p95']:7.2f} ms   "
            f"goal p95 <= 50 ms: {'met' if met['latency_p95_ms'] else 'NOT met'}",
            f"socket round trip     p50 {baseline['p50']:7.2f} ms   p95 {baseline['p95']:7.2f} ms (baseline)",
            *_takeover_lines(report),
        ]
    )


def _takeover_lines(report: dict[str, Any]) -> list[str]:
    if "takeover" not in report:
        return []
    takeover = report["takeover"]
    latency, back = takeover["latency_ms"], takeover["hand_back_ms"]
    met = report["goals_met"]["takeover_p95_ms"]
    return [
        f"takeover (pad press to the robot obeying, {takeover['presses']} presses)   p50 {latency['p50']:7.2f} ms   "
        f"p95 {latency['p95']:7.2f} ms   max {latency['max']:7.2f} ms",
        f"    goal p95 <= one control step ({takeover['control_step_ms']:.1f} ms) + round trip "
        f"({takeover['round_trip_ms']['p50']:.2f} ms) = {takeover['goal_ms']:.2f} ms: {'met' if met else 'NOT met'}",
        f"hand-back (release to the policy driving)   p50 {back['p50']:7.2f} ms   p95 {back['p95']:7.2f} ms",
    ]
