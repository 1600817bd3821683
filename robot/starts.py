"""Start positions: the paper's P1..P5, its diversity levels, and random starts.

P1..P5 lie left to right on an arc `arc_radius_m` south of the subject, at the
bearings of `StartConfig` (0 deg is straight south of it), each facing the subject
with a little heading noise. A start spec names one position (`P2`), a diversity
level (`low` = P3, `moderate` = P1, P3, P5, `high` = P1..P5; each episode draws one
of its positions), a canonical evaluation start (`left` = P1, `centre` = P3,
`right` = P5) or `random` (bearing, distance and heading drawn from the ranges of
`StartConfig`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot.config import StartConfig

START_POSITIONS = ("P1", "P2", "P3", "P4", "P5")
DIVERSITY_LEVELS: dict[str, tuple[str, ...]] = {
    "low": ("P3",),
    "moderate": ("P1", "P3", "P5"),
    "high": START_POSITIONS,
}
CANONICAL_STARTS: dict[str, str] = {"left": "P1", "centre": "P3", "right": "P5"}
START_SPECS = (*START_POSITIONS, *DIVERSITY_LEVELS, *CANONICAL_STARTS, "random")


@dataclass(frozen=True)
class StartPose:
    """Where an episode begins: a named position (or `random`) and the drawn pose."""

    name: str
    x_m: float
    y_m: float
    yaw_rad: float


def validate_start_spec(spec: str) -> str:
    if spec not in START_SPECS:
        raise ValueError(f"unknown start {spec!r}; choose one of {', '.join(START_SPECS)}")
    return spec


def pose_on_arc(bearing_rad: float, radius_m: float, heading_noise_rad: float) -> tuple[float, float, float]:
    """Position at `bearing_rad` (0 = due south of the subject, positive = east, to the
    right) and the yaw that faces the subject, plus `heading_noise_rad`."""
    x, y = radius_m * math.sin(bearing_rad), -radius_m * math.cos(bearing_rad)
    return x, y, math.atan2(-y, -x) + heading_noise_rad


def sample_start(spec: str, rng: np.random.Generator, config: StartConfig) -> StartPose:
    """Draw one start for an episode from a start spec."""
    validate_start_spec(spec)
    if spec == "random":
        bearing = math.radians(rng.uniform(-config.random_bearing_deg, config.random_bearing_deg))
        radius = rng.uniform(*config.random_radius_m)
        noise = math.radians(rng.uniform(-config.random_heading_noise_deg, config.random_heading_noise_deg))
        return StartPose("random", *pose_on_arc(bearing, radius, noise))
    if spec in DIVERSITY_LEVELS:
        choices = DIVERSITY_LEVELS[spec]
        name = choices[int(rng.integers(len(choices)))]
    else:
        name = CANONICAL_STARTS.get(spec, spec)
    bearing = math.radians(config.bearings_deg[START_POSITIONS.index(name)])
    noise = math.radians(rng.uniform(-config.heading_noise_deg, config.heading_noise_deg))
    return StartPose(name, *pose_on_arc(bearing, config.arc_radius_m, noise))
