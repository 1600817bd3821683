"""`dolly bench agent`: ONNX inference latency and control-loop jitter on the twin.

Inference: `OnnxPolicy.act` on one observation at a time (as the loop calls it), after
a warm-up. Jitter: real-time runs of the policy on the twin at the contract's 30 Hz, the
period of every step against the nominal 33.3 ms. Goals: inference p99 at most 1 ms,
jitter p99 at most 5 ms.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from robot.agent.control import ControlLoop
from robot.agent.policy import OnnxPolicy, RobotProfile
from robot.agent.protocol import Run, Telemetry
from robot.agent.twin import TwinRobot

GOALS = {"inference_p99_ms": 1.0, "jitter_p99_ms": 5.0}


def _percentiles(values: list[float]) -> dict[str, float]:
    array = np.asarray(values)
    return {
        "p50": round(float(np.percentile(array, 50)), 3),
        "p99": round(float(np.percentile(array, 99)), 3),
        "max": round(float(array.max()), 3),
    }


def bench_agent(policy_folder: Path, inferences: int = 5000, seconds: float = 20.0) -> dict[str, Any]:
    policy = OnnxPolicy.from_folder(policy_folder, RobotProfile.from_task_config())
    rng = np.random.default_rng(0)
    observations = rng.uniform(-1, 1, (inferences, policy.obs_size)).astype(np.float32)
    for obs in observations[:200]:
        policy.act(obs)
    latencies = []
    for obs in observations:
        start = time.perf_counter()
        policy.act(obs)
        latencies.append((time.perf_counter() - start) * 1000)

    twin = TwinRobot(seed=0)
    twin.connect()
    periods: list[float] = []
    steps_in_runs = 0
    runs = 0

    def collect(message: Any) -> None:
        if isinstance(message, Telemetry) and message.step > 1:
            periods.append(message.loop_ms)

    loop = ControlLoop(twin, policy, collect)
    deadline = time.monotonic() + seconds
    try:
        while time.monotonic() < deadline:
            left = max(1.0, deadline - time.monotonic())
            done = loop.run(Run(run_id=runs, start="random", seed=runs, realtime=True, frame_hz=0, max_seconds=left))
            runs += 1
            steps_in_runs += done.steps
    finally:
        loop.close()
        twin.disconnect()
    nominal = 1000.0 / policy.contract["control_hz"]
    jitter = [abs(p - nominal) for p in periods]
    inference = _percentiles(latencies)
    jitter_stats = _percentiles(jitter)
    return {
        "policy": {"algo": policy.contract.get("algo"), "task": policy.task, "sha256": policy.sha256[:12]},
        "inference_ms": inference,
        "inferences": inferences,
        "control_hz": policy.contract["control_hz"],
        "period_ms": _percentiles(periods),
        "jitter_ms": jitter_stats,
        "twin_runs": runs,
        "twin_steps": steps_in_runs,
        "goals": GOALS,
        "goals_met": {
            "inference_p99_ms": inference["p99"] <= GOALS["inference_p99_ms"],
            "jitter_p99_ms": jitter_stats["p99"] <= GOALS["jitter_p99_ms"],
        },
    }


def format_agent_report(report: dict[str, Any]) -> str:
    met = {name: "met" if ok else "NOT met" for name, ok in report["goals_met"].items()}
    inf, jit, per = report["inference_ms"], report["jitter_ms"], report["period_ms"]
    policy = report["policy"]
    return "\n".join(
        [
            f"agent benchmark: {policy['algo']} policy ({policy['task']}), {report['inferences']:,} inferences, "
            f"{report['twin_runs']} real-time twin runs ({report['twin_steps']:,} steps at {report['control_hz']} Hz)",
            f"ONNX inference     p50 {inf['p50']:6.3f} ms  p99 {inf['p99']:6.3f} ms  max {inf['max']:7.3f} ms  "
            f"(goal p99 <= 1 ms: {met['inference_p99_ms']})",
            f"loop period        p50 {per['p50']:6.2f} ms  p99 {per['p99']:6.2f} ms  max {per['max']:7.2f} ms",
            f"loop jitter        p50 {jit['p50']:6.3f} ms  p99 {jit['p99']:6.3f} ms  max {jit['max']:7.3f} ms  "
            f"(goal p99 <= 5 ms: {met['jitter_p99_ms']})",
        ]
    )
