"""Quality metrics of a demonstration, computed on save from the demo file alone.

Whether a demo is an outlier among the others of its task is `app.library.outliers`' job.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from app.library.demo_files import Demonstration
from app.models import DemoQuality
from robot.config import FramingTargets, TaskConfig
from robot.metrics import mean_squared_jerk
from robot.spaces import ACTION_FIELDS

CONTROL_DT_S = TaskConfig().control_dt_s


def compute_quality(demo: Demonstration, task: str, targets: FramingTargets | None = None) -> DemoQuality:
    """Length, duration, success, final framing errors, path length and smoothness."""
    targets = targets or FramingTargets()
    steps = len(demo)
    final = _final_framing(demo.infos)
    positions = [(info["robot"]["x"], info["robot"]["y"]) for info in demo.infos if isinstance(info.get("robot"), dict)]
    path = float(sum(math.dist(a, b) for a, b in itertools.pairwise(positions)))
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
        intervention_share=demo.intervention_share,
        policy_id=demo.meta.get("policy_id"),
    )


def _final_framing(infos: Sequence[dict]) -> dict[str, float] | None:
    """The last framing in which the subject was seen."""
    for info in reversed(infos):
        framing = info.get("framing")
        if isinstance(framing, dict) and framing.get("visible"):
            return {key: float(framing[key]) for key in ("x", "y", "area")}
    return None
