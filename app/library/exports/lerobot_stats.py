"""LeRobot's feature statistics, as lerobot 0.4's `compute_stats.get_feature_stats` writes
them into `meta/stats.json` and the episode table's `stats/<feature>/<stat>` columns.

Per feature, one value per dimension (a list as long as the feature's shape): `min`,
`max`, `mean`, `std` (population), `count` (frames, a list of one) and the quantiles
`q01`, `q10`, `q50`, `q90`, `q99` that quantile-normalising policies read. Every feature
gets them, flags included: LeRobot reads a bool as 0 or 1 for the mean, the std and the
quantiles, and keeps its min and max as bools.

The quantiles are numpy's, exact, by the inverse of the frames' distribution
(`method="inverted_cdf"`: the smallest value with at least that share of frames at or
below it), which is what LeRobot estimates from a 5000-bin histogram: an episode's agree
with LeRobot's own to within one of its bins (a 5000th of the range), ties and flags
included. For the whole dataset (`stats.json`) LeRobot averages its episodes' estimates,
weighted by their frames; the quantiles here are the dataset's own, which that average
only approximates (the two part where episodes differ). LeRobot's tools that make a new
dataset (`split_dataset`, merges) aggregate the episode table's columns their way.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np
import pyarrow as pa

LEROBOT_QUANTILES: dict[str, float] = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
"""LeRobot's DEFAULT_QUANTILES, under the keys it writes them (`f"q{int(q * 100):02d}"`)."""
QUANTILE_METHOD: Final = "inverted_cdf"
"""numpy's quantile method closest to LeRobot's histogram estimate (see the module's docstring)."""
LEROBOT_STATS = ("min", "max", "mean", "std", "count", *LEROBOT_QUANTILES)
"""The statistics of every feature, in the order LeRobot writes them."""


def feature_stats(values: np.ndarray) -> dict[str, list[Any]]:
    """LeRobot's statistics of one feature over `values` (one row per frame): per dimension,
    with `min` and `max` in the feature's own type (bool, int or float)."""
    if len(values) == 0:
        raise ValueError("statistics need at least one frame")
    matrix = values.reshape(len(values), -1)
    numbers = matrix.astype(np.float64)  # a flag as 0 or 1, as LeRobot's histogram reads it
    stats: dict[str, list[Any]] = {
        "min": matrix.min(axis=0).tolist(),
        "max": matrix.max(axis=0).tolist(),
        "mean": numbers.mean(axis=0).tolist(),
        "std": numbers.std(axis=0).tolist(),
        "count": [len(matrix)],
    }
    for key, quantile in LEROBOT_QUANTILES.items():
        stats[key] = np.quantile(numbers, quantile, axis=0, method=QUANTILE_METHOD).tolist()
    return stats


def stats_schema(name: str, dtype: str) -> list[tuple[str, Any]]:
    """The episode table's `stats/<name>/<stat>` columns of a feature of `dtype` (its info.json
    dtype), typed as LeRobot's: min and max in the feature's type, the rest float64, count int64."""
    extreme = {"bool": pa.bool_(), "int64": pa.int64()}.get(dtype, pa.float64())
    types = {"min": extreme, "max": extreme, "count": pa.int64()}
    return [(f"stats/{name}/{stat}", pa.list_(types.get(stat, pa.float64()))) for stat in LEROBOT_STATS]
