"""Quality metrics of a demonstration, and outliers among the demos of a task.

Computed on save from the demo file alone. Outliers are judged against the other
saved demos of the same task with a robust z-score (median and MAD), so a handful of
bad takes cannot hide themselves by inflating the spread.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from app.demo_files import Demonstration
from app.models import DemoQuality
from robot.config import FramingTargets, TaskConfig
from robot.metrics import mean_squared_jerk
from robot.spaces import ACTION_FIELDS

OUTLIER_METRICS = ("length", "path_length_m", "jerk", "final_x_error", "final_y_error", "final_area_error")
OUTLIER_Z = 3.5
"""Robust z-score beyond which a metric is flagged (Iglewicz and Hoaglin's cut-off)."""
MIN_DEMOS_FOR_OUTLIERS = 5
"""With fewer demos of a task there is no 'usual' to stand out from."""
CONTROL_DT_S = TaskConfig().control_dt_s


def compute_quality(demo: Demonstration, task: str, targets: FramingTargets | None = None) -> DemoQuality:
    """Length, duration, success, final framing errors, path length and smoothness."""
    targets = targets or FramingTargets()
    steps = len(demo)
    final = _final_framing(demo.infos)
    positions = [
        (info["robot"]["x"], info["robot"]["y"]) for info in demo.infos if isinstance(info.get("robot"), dict)
    ]
    path = float(sum(math.dist(a, b) for a, b in zip(positions, positions[1:], strict=False)))
    fields = ACTION_FIELDS.get(task, tuple(f"action_{i}" for i in range(demo.acts.shape[1])))
    per_action = {
        name: mean_squared_jerk(demo.acts[:, [i]].astype(np.float64), CONTROL_DT_S) for i, name in enumerate(fields)
    }
    success = bool(steps and demo.infos[-1].get("is_success", demo.infos[-1].get("outcome") == "success"))
    return DemoQuality(
        length=steps,
        duration_s=float(demo.timestamps[-1] - demo.timestamps[0]) if steps else 0.0,
        success=success,
        final_area_error=None if final is None else abs(final["area"] - targets.area_pct),
        final_x_error=None if final is None else abs(final["x"] - targets.x),
        final_y_error=None if final is None else abs(final["y"] - targets.y),
        path_length_m=path,
        jerk=float(np.mean(list(per_action.values()))) if per_action else 0.0,
        jerk_per_action=per_action,
    )


def _final_framing(infos: Sequence[dict]) -> dict[str, float] | None:
    """The last framing in which the subject was seen."""
    for info in reversed(infos):
        framing = info.get("framing")
        if isinstance(framing, dict) and framing.get("visible"):
            return {key: float(framing[key]) for key in ("x", "y", "area")}
    return None


def outlier_reasons(values: dict[str, Sequence[float | None]]) -> list[list[str]]:
    """For each demo (by position), the metrics on which it is an outlier.

    `values[metric][i]` is demo i's metric (None when unknown). A metric flags a demo
    when its robust z-score, 0.6745 * (value - median) / MAD, exceeds `OUTLIER_Z`.
    """
    count = len(next(iter(values.values()))) if values else 0
    reasons: list[list[str]] = [[] for _ in range(count)]
    if count < MIN_DEMOS_FOR_OUTLIERS:
        return reasons
    for metric, column in values.items():
        known = np.array([v for v in column if v is not None], dtype=float)
        if known.size < MIN_DEMOS_FOR_OUTLIERS:
            continue
        median = float(np.median(known))
        mad = float(np.median(np.abs(known - median)))
        if mad < 1e-12:
            mad = 1e-12 + 1e-3 * (abs(median) + 1e-9)  # all alike: only real departures count
        for i, value in enumerate(column):
            if value is not None and 0.6745 * abs(value - median) / mad > OUTLIER_Z:
                reasons[i].append(metric)
    return reasons
