"""Quality metrics of a demonstration, and outliers among the demos of a task.

Computed on save from the demo file alone. Outliers are judged against the other
saved demos of the same task with a robust z-score (median and MAD), so a handful of
bad takes cannot hide themselves by inflating the spread.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from app.demo_files import Demonstration
from app.models import DemoQuality
from robot.config import FramingTargets, TaskConfig
from robot.metrics import mean_squared_jerk
from robot.spaces import ACTION_FIELDS

OUTLIER_Z = 3.5
"""Robust z-score beyond which a metric is flagged (Iglewicz and Hoaglin's cut-off)."""


class OutlierRule(NamedTuple):
    two_sided: bool
    """Flag unusually low values too (for a length, yes; for an error, a low one is good)."""
    min_spread: float
    """Smallest robust spread (MAD / 0.6745) to judge by, in the metric's unit: demos that
    all agree closely must not turn a tiny difference into an outlier."""
    relative_min_spread: float = 0.0
    """...or this fraction of the median, whichever is larger."""


OUTLIER_RULES: dict[str, OutlierRule] = {
    "length": OutlierRule(two_sided=True, min_spread=15.0, relative_min_spread=0.05),  # steps
    "path_length_m": OutlierRule(two_sided=True, min_spread=0.2, relative_min_spread=0.05),
    "jerk": OutlierRule(two_sided=False, min_spread=0.0, relative_min_spread=0.2),
    "final_x_error": OutlierRule(two_sided=False, min_spread=1.5),  # frame units
    "final_y_error": OutlierRule(two_sided=False, min_spread=1.5),
    "final_area_error": OutlierRule(two_sided=False, min_spread=0.2),  # area percent points
}
OUTLIER_METRICS = tuple(OUTLIER_RULES)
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
    path = float(sum(math.dist(a, b) for a, b in itertools.pairwise(positions)))
    fields = ACTION_FIELDS.get(task, tuple(f"action_{i}" for i in range(demo.acts.shape[1])))
    per_action = {
        name: mean_squared_jerk(demo.acts[:, [i]].astype(np.float64), CONTROL_DT_S)
        for i, name in enumerate(fields)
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


def outlier_reasons(values: dict[str, np.ndarray]) -> dict[int, list[str]]:
    """The demos (by position) that are outliers, with the metrics they stand out on.

    `values[metric]` holds every demo's metric (NaN when unknown). A metric flags a
    demo when its robust z-score, (value - median) / spread with spread = MAD / 0.6745
    floored by the metric's rule, exceeds `OUTLIER_Z` (on the bad side, or either side).
    """
    reasons: dict[int, list[str]] = {}
    for metric, column in values.items():
        data = np.asarray(column, dtype=float)
        known = data[~np.isnan(data)]
        if known.size < MIN_DEMOS_FOR_OUTLIERS:
            continue
        rule = OUTLIER_RULES[metric]
        median = float(np.median(known))
        spread = float(np.median(np.abs(known - median))) / 0.6745
        spread = max(spread, rule.min_spread, rule.relative_min_spread * abs(median), 1e-12)
        with np.errstate(invalid="ignore"):
            z = (data - median) / spread
            flagged = (z > OUTLIER_Z) | (z < -OUTLIER_Z) if rule.two_sided else z > OUTLIER_Z
        for i in np.flatnonzero(flagged):
            reasons.setdefault(int(i), []).append(metric)
    return reasons
