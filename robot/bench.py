"""`dolly bench env`: env steps per second and rendering frames per second.

Each figure is printed next to gymnasium's `Pendulum-v1` steps per second measured
right before it in the same process, so that runs on a busy, shared machine can be
compared by their ratio. The process pins itself to one core.

Every figure is measured over at least `seconds` and at least a number of calls (2,000
env steps, 100 with an image sensor, 200 batched steps, 30 rendered frames, 2,000
Pendulum steps), so a short run still averages over many calls; `min_calls` replaces
those counts (a smoke run of the command, not a measurement).
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from robot import ENV_IDS
from robot.config import DYNAMICS_NAMES
from robot.envs.dolly_in import DollyInEnv
from robot.framing_sensors import SENSOR_NAMES

GOALS_STEPS_PER_S = {("kinematic", "analytic"): 10_000, ("bullet", "analytic"): 2_000}
RENDER_SIZES = ((120, 80), (320, 240))
BATCH_SIZES = (8, 64, 256)
BATCHED_GOAL_RATIO = {64: 20.0}
"""The batched env at 64 robots against one single env (issue 13)."""


def _pin_to_one_core() -> int | None:
    """Run on one core, as the goals ask; returns the core, or None where unsupported."""
    if not hasattr(os, "sched_setaffinity"):
        return None
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


def _rate(step: Callable[[], None], min_steps: int, min_seconds: float) -> float:
    """Calls per second of `step`, over at least `min_steps` calls and `min_seconds`."""
    for _ in range(min(20, min_steps)):  # warm up caches and lazy initialisation
        step()
    count, start = 0, time.perf_counter()
    while True:
        step()
        count += 1
        elapsed = time.perf_counter() - start
        if count >= min_steps and elapsed >= min_seconds:
            return count / elapsed


def _env_stepper(env: gym.Env, seed: int) -> Callable[[], None]:
    rng = np.random.default_rng(seed)
    shape = env.action_space.shape or ()
    actions = rng.uniform(-1, 1, size=(4096, *shape)).astype(np.float32)
    env.reset(seed=seed)
    index = 0

    def step() -> None:
        nonlocal index
        _, _, terminated, truncated, _ = env.step(actions[index % len(actions)])
        index += 1
        if terminated or truncated:
            env.reset()

    return step


def pendulum_rate(seconds: float, min_calls: int | None = None) -> float:
    env = gym.make("Pendulum-v1")
    try:
        return _rate(_env_stepper(env, 0), min_calls or 2000, seconds)
    finally:
        env.close()


def bench_env(task: str = "base", seconds: float = 2.0, seed: int = 0, min_calls: int | None = None) -> dict[str, Any]:
    """Measure every dynamics x sensor pair and both render sizes; returns the report.
    `min_calls` replaces each figure's least number of calls (module docstring)."""
    core = _pin_to_one_core()
    try:
        import cv2

        cv2.setNumThreads(1)
    except ImportError:  # pragma: no cover - opencv is a dependency
        pass
    report: dict[str, Any] = {
        "task": task,
        "core": core,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
        },
        "env_steps": [],
        "render": [],
    }
    for dynamics in DYNAMICS_NAMES:
        for sensor in SENSOR_NAMES:
            baseline = pendulum_rate(seconds / 2, min_calls)
            env = gym.make(ENV_IDS[task], dynamics=dynamics, sensor=sensor)
            image_sensor = sensor != "analytic"
            rate = _rate(_env_stepper(env, seed), min_calls or (100 if image_sensor else 2000), seconds)
            env.close()
            goal = GOALS_STEPS_PER_S.get((dynamics, sensor))
            report["env_steps"].append(
                {
                    "dynamics": dynamics,
                    "sensor": sensor,
                    "steps_per_s": round(rate, 1),
                    "pendulum_steps_per_s": round(baseline, 1),
                    "ratio_to_pendulum": round(rate / baseline, 4),
                    "goal_steps_per_s": goal,
                    "goal_met": None if goal is None else rate >= goal,
                }
            )
    report["batched"] = bench_batched(task, seconds, seed, min_calls)
    env = gym.make(ENV_IDS[task])
    env.reset(seed=seed)
    unwrapped = env.unwrapped
    assert isinstance(unwrapped, DollyInEnv)
    for width, height in RENDER_SIZES:
        baseline = pendulum_rate(seconds / 2, min_calls)

        def render(width: int = width, height: int = height) -> None:
            unwrapped.render_camera(width, overlay=True, height_px=height)

        fps = _rate(render, min_calls or 30, seconds)
        report["render"].append(
            {
                "width": width,
                "height": height,
                "frames_per_s": round(fps, 1),
                "pendulum_steps_per_s": round(baseline, 1),
                "ratio_to_pendulum": round(fps / baseline, 5),
            }
        )
    env.close()
    return report


def bench_batched(task: str, seconds: float, seed: int, min_calls: int | None = None) -> list[dict[str, Any]]:
    """Env steps per second of the batched env (robot.envs.vec_env) at each of BATCH_SIZES
    robots, through its VecEnv face (auto-resets and infos included), next to the single
    env (kinematic, analytic, minimal infos) measured right before it."""
    from robot.envs.vec_env import BatchedDollyInVecEnv

    rows = []
    for size in BATCH_SIZES:
        single = DollyInEnv(task=task, info="minimal")
        single_rate = _rate(_env_stepper(single, seed), min_calls or 2000, seconds / 2)
        venv = BatchedDollyInVecEnv(size, task=task)
        venv.seed(seed)
        venv.reset()
        shape = venv.action_space.shape or ()
        actions = np.random.default_rng(seed).uniform(-1, 1, size=(64, size, *shape)).astype(np.float32)
        step = _batch_stepper(venv, actions)
        rate = _rate(step, min_calls or 200, seconds) * size
        goal = BATCHED_GOAL_RATIO.get(size)
        rows.append(
            {
                "envs": size,
                "steps_per_s": round(rate, 1),
                "single_env_steps_per_s": round(single_rate, 1),
                "ratio_to_single_env": round(rate / single_rate, 2),
                "goal_ratio": goal,
                "goal_met": None if goal is None else rate / single_rate >= goal,
            }
        )
    return rows


def _batch_stepper(venv: Any, actions: np.ndarray) -> Callable[[], None]:
    index = 0

    def step() -> None:
        nonlocal index
        venv.step(actions[index % len(actions)])
        index += 1

    return step


def format_report(report: dict[str, Any]) -> str:
    lines = [f"env steps per second ({report['task']} task, one core)"]
    lines.append(f"{'dynamics':<10} {'sensor':<13} {'steps/s':>9} {'Pendulum':>9} {'ratio':>7}  goal")
    for row in report["env_steps"]:
        goal = (
            ""
            if row["goal_steps_per_s"] is None
            else (f">= {row['goal_steps_per_s']}: {'met' if row['goal_met'] else 'NOT met'}")
        )
        lines.append(
            f"{row['dynamics']:<10} {row['sensor']:<13} {row['steps_per_s']:>9.0f} "
            f"{row['pendulum_steps_per_s']:>9.0f} {row['ratio_to_pendulum']:>7.3f}  {goal}"
        )
    lines.append("batched env (kinematic, analytic; steps of all its envs per second)")
    lines.append(f"{'envs':>6} {'steps/s':>11} {'single env':>11} {'ratio':>7}  goal")
    for row in report.get("batched", []):
        met = "met" if row["goal_met"] else "NOT met"
        goal = "" if row["goal_ratio"] is None else f">= {row['goal_ratio']}x: {met}"
        lines.append(
            f"{row['envs']:>6} {row['steps_per_s']:>11.0f} {row['single_env_steps_per_s']:>11.0f} "
            f"{row['ratio_to_single_env']:>6.1f}x  {goal}"
        )
    lines.append("rendering (camera view with overlay)")
    for row in report["render"]:
        lines.append(
            f"{row['width']:>4} x {row['height']:<4} {row['frames_per_s']:>8.1f} frames/s "
            f"(Pendulum {row['pendulum_steps_per_s']:.0f} steps/s)"
        )
    return "\n".join(lines)
