"""Shot metrics shared by evaluation and the demo library (numpy only: cheap to import)."""

from __future__ import annotations

import numpy as np


def mean_squared_jerk(actions: np.ndarray, dt_s: float) -> float:
    """Mean squared third difference of each action field, divided by dt^3, averaged."""
    if actions.shape[0] < 4:
        return 0.0
    jerk = np.diff(actions, n=3, axis=0) / dt_s**3
    return float(np.mean(jerk**2))
