"""Outliers: which saved demos of a task stand out from the others, and on what.

A robust z-score, (value - median) / spread with spread = MAD / 0.6745 (so that it
estimates a standard deviation), beyond `OUTLIER_Z` flags a metric. Median and MAD
resist the outliers themselves: a handful of bad takes cannot hide by inflating the
spread. Each metric's rule says whether unusually low values count too and floors the
spread, so a crowd of near-identical takes cannot turn a tiny difference into an
outlier.

Refreshing reads the metric columns of a task in one query and judges them with numpy,
then writes only the rows whose verdict changed: milliseconds with thousands of demos.
"""

from __future__ import annotations

import json
from typing import NamedTuple

import numpy as np
from sqlalchemy import text
from sqlalchemy.engine import Connection

OUTLIER_Z = 3.5
"""Robust z-score beyond which a metric is flagged (Iglewicz and Hoaglin's cut-off)."""
MIN_DEMOS_FOR_OUTLIERS = 5
"""With fewer demos of a task there is no 'usual' to stand out from."""
MAD_TO_SIGMA = 0.6745


class OutlierRule(NamedTuple):
    two_sided: bool
    """Flag unusually low values too (for a length, yes; for an error, a low one is good)."""
    min_spread: float
    """Smallest spread to judge by, in the metric's unit."""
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

# The demos judged: saved, not in the trash, of one task.
_SCOPE = "task = :task AND status = 'saved' AND deleted_at IS NULL"


def find_outliers(connection: Connection, task: str) -> dict[int, list[str]]:
    """Demo id -> the metrics on which it is an outlier, for the saved demos of `task`."""
    # One query for the metric columns, read through the driver's cursor as plain tuples
    # straight into numpy: thousands of rows, few Python objects for the collector.
    cursor = connection.connection.cursor()
    try:
        query = f"SELECT id, {', '.join(OUTLIER_METRICS)} FROM demos WHERE {_SCOPE}"
        cursor.execute(_driver_query(connection, query), {"task": task})
        table = np.array(cursor.fetchall(), dtype=float)  # NULL becomes NaN
    finally:
        cursor.close()
    reasons: dict[int, list[str]] = {}
    if table.size == 0:
        return reasons
    ids = table[:, 0].astype(np.int64)
    for column, (metric, rule) in enumerate(OUTLIER_RULES.items(), start=1):
        values = table[:, column]
        known = values[~np.isnan(values)]
        if known.size < MIN_DEMOS_FOR_OUTLIERS:
            continue
        median = float(np.median(known))
        spread = float(np.median(np.abs(known - median))) / MAD_TO_SIGMA
        spread = max(spread, rule.min_spread, rule.relative_min_spread * abs(median), 1e-12)
        with np.errstate(invalid="ignore"):  # NaN compares False: unknown is never an outlier
            z = (values - median) / spread
            flagged = (np.abs(z) if rule.two_sided else z) > OUTLIER_Z
        for demo_id in ids[flagged]:
            reasons.setdefault(int(demo_id), []).append(metric)
    return reasons


def _driver_query(connection: Connection, query: str) -> str:
    """`query` with its `:task` parameter in the driver's style: sqlite3 reads `:name`,
    psycopg `%(name)s`."""
    if connection.dialect.name == "sqlite":
        return query
    return query.replace(":task", "%(task)s")


def refresh_outliers(connection: Connection, task: str) -> int:
    """Store the current verdicts on the demos of `task`; returns how many rows changed."""
    verdicts = find_outliers(connection, task)
    flagged_before = {
        int(demo_id): json.loads(stored) if isinstance(stored, str) else list(stored or [])
        for demo_id, stored in connection.execute(
            text(f"SELECT id, outlier_reasons FROM demos WHERE {_SCOPE} AND outlier = :flag"),
            {"task": task, "flag": True},
        ).all()
    }
    changes = [{"demo_id": i, "flag": False, "reasons": "[]"} for i in flagged_before if i not in verdicts]
    changes += [
        {"demo_id": i, "flag": True, "reasons": json.dumps(metrics)}
        for i, metrics in verdicts.items()
        if flagged_before.get(i) != metrics
    ]
    if changes:
        connection.execute(
            text("UPDATE demos SET outlier = :flag, outlier_reasons = :reasons WHERE id = :demo_id"), changes
        )
    return len(changes)
