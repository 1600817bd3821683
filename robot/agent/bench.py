"""`dolly bench agent`: ONNX inference latency and control-loop jitter on the twin.

Inference: `OnnxPolicy.act` on one observation at a time (as the loop calls it), after
a warm-up. Jitter: real-time runs of the policy on the twin at the contract's 30 Hz, the
period of every step against the nominal 33.3 ms. Goals: inference p99 at most 1 ms,
jitter p99 at most 5 ms.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from robot.agent.control import ControlLoop
from robot.agent.policy import OnnxPolicy, RobotProfile
from robot.agent.protocol import Run, Telemetry
from robot.agent.twin import TwinRobot
from robot.priority import AGENT_NICE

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


# -- real-time runs on a busy machine ---------------------------------------------------------


def _spin(stop: Any) -> None:
    """A core's worth of load: what a training job or `stress-ng --cpu` does to the loop."""
    while not stop.is_set():
        sum(i * i for i in range(10_000))


class _TimedTwin:
    """The twin with the loop's two robot calls timed (where a period's time goes)."""

    def __init__(self, twin: TwinRobot) -> None:
        self.twin = twin
        self.observe_ms: list[float] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.twin, name)

    def get_observation(self) -> Any:
        start = time.perf_counter()
        observation = self.twin.get_observation()
        self.observe_ms.append((time.perf_counter() - start) * 1000)
        return observation


def _runs_at_priority(
    policy_folder: Path, nice: int, runs: int, frame_hz: float, max_seconds: float, results: Any
) -> None:
    """One priority's runs, in a process of their own (a child process: every thread the
    loop starts inherits the priority, as in `dolly agent`); the report goes to `results`."""
    from robot.agent.protocol import RunFinished
    from robot.priority import current_nice, set_nice

    not_set = set_nice(nice, "the bench")
    policy = OnnxPolicy.from_folder(policy_folder, RobotProfile.from_task_config())
    twin = TwinRobot(seed=0)
    twin.connect()
    timed = _TimedTwin(twin)
    periods: list[float] = []
    sent_bytes = 0

    def collect(message: Any) -> None:
        nonlocal sent_bytes
        sent_bytes += len(message.model_dump_json())  # the agent's send loop does this for every message
        if isinstance(message, Telemetry) and message.step > 1:
            periods.append(message.loop_ms)

    loop = ControlLoop(timed, policy, collect)  # type: ignore[arg-type]
    finished: list[RunFinished] = []
    try:
        for index in range(runs):
            order = Run(
                run_id=index,
                start=f"P{index % 5 + 1}",
                seed=index,
                realtime=True,
                frame_hz=frame_hz,
                max_seconds=max_seconds,
            )
            finished.append(loop.run(order))
    finally:
        loop.close()
        twin.disconnect()
    stopped = [f for f in finished if f.outcome == "stopped" and f.reason == "watchdog"]
    steps = sum(f.steps for f in finished)
    results.put(
        {
            "nice": current_nice(),
            "asked_nice": nice,
            "not_set": not_set,
            "deadline_ms": round(loop.deadline_s * 1000, 1),
            "watchdog_stops": len(stopped),
            "stopped_at_steps": [f.steps for f in stopped],
            "outcomes": {o: sum(f.outcome == o for f in finished) for o in sorted({f.outcome for f in finished})},
            "steps": steps,
            "period_ms": _percentiles(periods) if periods else None,
            "observation_ms": _percentiles(timed.observe_ms) if timed.observe_ms else None,
            "sent_kib_per_step": round(sent_bytes / 1024 / max(1, steps), 2),
        }
    )


def bench_realtime_runs(
    policy_folder: Path,
    runs: int = 20,
    load: int = 12,
    frame_hz: float = 10.0,
    max_seconds: float = 30.0,
    nice_levels: tuple[int, ...] = (0, AGENT_NICE),
) -> dict[str, Any]:
    """`runs` consecutive real-time runs of the policy on the twin, from P1 to P5 in turn,
    with `load` processes spinning on the cores meanwhile (0: a quiet machine), once per
    priority in `nice_levels` (0: an ordinary process; `AGENT_NICE`: as `dolly agent` runs),
    the same load throughout, each message serialised to JSON as the agent sends it.
    Counts the runs the watchdog stopped, and where the periods went: the robot's
    observation (render, noise, detector), the period between commands."""
    import multiprocessing

    policy = OnnxPolicy.from_folder(policy_folder, RobotProfile.from_task_config())
    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    spinners = [context.Process(target=_spin, args=(stop,), daemon=True) for _ in range(load)]
    for spinner in spinners:
        spinner.start()
    levels = []
    try:
        for nice in nice_levels:
            results = context.Queue()
            child = context.Process(
                target=_runs_at_priority, args=(policy_folder, nice, runs, frame_hz, max_seconds, results)
            )
            child.start()
            levels.append(results.get())
            child.join()
    finally:
        stop.set()
        for spinner in spinners:
            spinner.join(timeout=5)
    return {
        "policy": {"algo": policy.contract.get("algo"), "task": policy.task, "sha256": policy.sha256[:12]},
        "runs": runs,
        "load_processes": load,
        "cores": os.cpu_count(),
        "frame_hz": frame_hz,
        "control_hz": policy.contract["control_hz"],
        "levels": levels,
    }


def format_realtime_report(report: dict[str, Any]) -> str:
    def spread(stats: dict[str, float] | None) -> str:
        p50, p99, top = ((stats or {}).get(key, 0.0) for key in ("p50", "p99", "max"))
        return f"p50 {p50:6.2f} ms  p99 {p99:6.2f} ms  max {top:7.2f} ms"

    lines = [
        f"real-time runs: {report['runs']} runs from P1-P5 on the twin at {report['control_hz']} Hz per priority, "
        f"frames at {report['frame_hz']:g} Hz, {report['load_processes']} processes spinning on "
        f"{report['cores']} cores"
    ]
    for level in report["levels"]:
        stops = f"{level['watchdog_stops']} of {report['runs']} (deadline {level['deadline_ms']:.0f} ms)"
        if level["stopped_at_steps"]:
            stops += f", at steps {level['stopped_at_steps']}"
        lines += [
            f"nice {level['nice']:>3}"
            + (f" (asked {level['asked_nice']}: {level['not_set']})" if level["not_set"] else ""),
            f"  watchdog stops   {stops}",
            f"  outcomes         {level['outcomes']}, {level['steps']:,} steps",
            f"  loop period      {spread(level['period_ms'])}",
            f"  observation      {spread(level['observation_ms'])} (render, camera noise, detector)",
        ]
    return "\n".join(lines)
