"""Observation and action spaces of the two dolly-in tasks, field by field.

Observations are what a real robot can measure (framing from its camera, its own
motion and turret), never its pose in the world: so a policy trained here runs on
the real robot unchanged. All float32; `docs/task.md` documents each field.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

TASKS = ("base", "full")

ACTION_FIELDS: dict[str, tuple[str, ...]] = {
    "base": ("throttle", "steering"),
    "full": ("throttle", "steering", "pan", "tilt"),
}
"""Each action in [-1, 1]: throttle and steering scale to the top speed and yaw rate,
pan and tilt to the turret's top rates. Positive steering and pan turn left,
positive tilt looks up."""

_FIELD_BOUNDS: dict[str, tuple[float, float]] = {
    "x_error": (-1.0, 1.0),  # (x - 60) / 60: subject right of centre is positive
    "y_error": (-1.0, 1.0),  # (y - 40) / 40: subject below centre is positive
    "area_error": (-1.0, 9.0),  # area / target - 1: -1 unseen or tiny, 0 on target
    "visible": (0.0, 1.0),  # 1 when the subject is in frame this step
    "speed": (-1.0, 1.0),  # forward speed / top speed
    "yaw_rate": (-1.0, 1.0),  # yaw rate / top yaw rate
    "pan": (-1.0, 1.0),  # pan angle / pan limit
    "tilt": (-1.0, 1.0),  # tilt angle / tilt limit
    "prev_throttle": (-1.0, 1.0),  # the previous action (so smoothness is observable)
    "prev_steering": (-1.0, 1.0),
    "prev_pan": (-1.0, 1.0),
    "prev_tilt": (-1.0, 1.0),
}

OBSERVATION_FIELDS: dict[str, tuple[str, ...]] = {
    "base": (
        "x_error",
        "y_error",
        "area_error",
        "visible",
        "speed",
        "yaw_rate",
        "prev_throttle",
        "prev_steering",
    ),
    "full": (
        "x_error",
        "y_error",
        "area_error",
        "visible",
        "speed",
        "yaw_rate",
        "pan",
        "tilt",
        "prev_throttle",
        "prev_steering",
        "prev_pan",
        "prev_tilt",
    ),
}


def validate_task(task: str) -> str:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose 'base' or 'full'")
    return task


def observation_bounds(task: str) -> tuple[np.ndarray, np.ndarray]:
    fields = OBSERVATION_FIELDS[validate_task(task)]
    low = np.array([_FIELD_BOUNDS[f][0] for f in fields], dtype=np.float32)
    high = np.array([_FIELD_BOUNDS[f][1] for f in fields], dtype=np.float32)
    return low, high


def observation_space(task: str) -> gym.spaces.Box:
    low, high = observation_bounds(task)
    return gym.spaces.Box(low, high, dtype=np.float32)


def action_space(task: str) -> gym.spaces.Box:
    size = len(ACTION_FIELDS[validate_task(task)])
    return gym.spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)


def field_index(task: str, name: str) -> int:
    return OBSERVATION_FIELDS[task].index(name)
