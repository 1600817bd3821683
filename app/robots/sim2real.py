"""The paper's sim-to-real tables (its Tables II-V), from recorded robot runs.

Pure functions over per-step series (`app.robots.runs` has their format), so that every
number is unit-tested without a robot.

- Table II, per canonical start (left P1, centre P3, right P5): the mean over runs of
  the cumulative reward, the final object area and the final x and y, sim and real,
  and the SRCC of area, x and y. The SRCC of one run is the Pearson correlation of its
  sim and real per-step series over their common prefix (the twin runs in lockstep, so
  step k of one is step k of the other); it is undefined (None) where either series is
  constant, and the table averages it over the start's runs that have one. (The paper
  calls it a rank correlation in one caption; DESIGN.md and its text define it as the
  sim-real correlation of the per-step series, which is what is computed here.)
- Tables III-V: the final framing error |final - target| for area (target 10), x (60)
  and y (40), real and sim, averaged over the start's runs, with the error relative to
  the target in percent. With one run per start (the paper) it is the paper's number.
- The success rate over the random-start runs (the paper's 75 trials): the runs that
  completed the shot.
- The framed rate, per canonical start and over the random-start runs, real and sim: the
  runs that completed the shot with the subject's centre within
  `FramingTargets.framed_x_tolerance` of x and `framed_y_tolerance` of y at the end, as
  `robot.evaluation` scores an evaluation episode `framed` (the studio's headline figure).

"Final" is the last step in which the subject was seen, as in `robot.evaluation`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from robot.config import FramingTargets

METRICS = ("area", "x", "y")
START_GROUPS: dict[str, tuple[str, ...]] = {
    "left": ("P1", "left"),
    "centre": ("P3", "centre"),
    "right": ("P5", "right"),
}
"""Each canonical start and the run starts that count as it."""
POSITIONS = {"left": "P1", "centre": "P3", "right": "P5"}
MISSING = "n/a"
"""A table cell without a value (no run of that start, or an undefined SRCC)."""
METRIC_TITLES = {"area": "Object area", "x": "X position", "y": "Y position"}
COLUMN_TITLES = {"area": "Area", "x": "X", "y": "Y"}


@dataclass(frozen=True)
class RunRecord:
    """One run's data for the tables: what its row and its series file say."""

    start: str
    outcome: str | None
    total_reward: float | None
    sim_total_reward: float | None
    real: dict[str, list[Any]] = field(default_factory=dict)
    sim: dict[str, list[Any]] = field(default_factory=dict)
    sim_outcome: str | None = None
    """How the sim twin's episode ended (the series file's `sim_outcome`); None without a twin."""


def pearson(first: Sequence[float], second: Sequence[float]) -> float | None:
    """Pearson correlation over the common prefix; None with fewer than two points or a
    constant series (its correlation is undefined)."""
    n = min(len(first), len(second))
    if n < 2:
        return None
    a, b = [float(v) for v in first[:n]], [float(v) for v in second[:n]]
    # Tested on the values, not the variance: the mean of a constant series is not always
    # exactly its value in floating point, and a variance of 1e-32 would make noise a correlation.
    if min(a) == max(a) or min(b) == max(b):
        return None
    mean_a, mean_b = sum(a) / n, sum(b) / n
    da, db = [v - mean_a for v in a], [v - mean_b for v in b]
    r = sum(x * y for x, y in zip(da, db, strict=True)) / math.sqrt(sum(v * v for v in da) * sum(v * v for v in db))
    return max(-1.0, min(1.0, r))  # rounding can step just past +-1


def srcc(record: RunRecord, metric: str) -> float | None:
    """The run's sim-to-real correlation of one framing metric."""
    return pearson(record.sim.get(metric, []), record.real.get(metric, []))


def final_framing(series: dict[str, list[Any]]) -> dict[str, float] | None:
    """Area, x and y at the last step in which the subject was seen; None if never seen."""
    visible = series.get("visible", [])
    for index in range(len(visible) - 1, -1, -1):
        if visible[index]:
            return {metric: float(series[metric][index]) for metric in METRICS}
    return None


def is_framed(outcome: str | None, series: dict[str, list[Any]], targets: FramingTargets) -> bool:
    """A framed shot, as `robot.evaluation.score_arrays` scores an episode: completed
    (`success`) with the subject's centre within the framing tolerances of the target at
    the last step it was seen. A run whose subject was never seen is not framed."""
    final = final_framing(series) if outcome == "success" else None
    return (
        final is not None
        and abs(final["x"] - targets.x) <= targets.framed_x_tolerance
        and abs(final["y"] - targets.y) <= targets.framed_y_tolerance
    )


def _mean(values: Sequence[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return sum(present) / len(present) if present else None


def target_of(metric: str, targets: FramingTargets) -> float:
    return {"area": targets.area_pct, "x": targets.x, "y": targets.y}[metric]


# -- the report ----------------------------------------------------------------------------


class SimReal(BaseModel):
    sim: float | None
    real: float | None


class MetricComparison(BaseModel):
    sim: float | None
    """Mean final value of the sim twins."""
    real: float | None
    srcc: float | None
    """Mean over the runs of each run's sim-real correlation."""


class FramedCount(BaseModel):
    runs: int
    """The runs counted: every run on the real side; on the sim side, those with a sim twin."""
    framed: int
    rate: float | None
    """framed / runs; None without runs."""


class FramedRates(BaseModel):
    """How many runs ended framed (completed, the subject's centre within the framing
    tolerances of the target at the last step it was seen), real and their sim twins."""

    real: FramedCount
    sim: FramedCount


class StartRow(BaseModel):
    """Table II's row for one canonical start."""

    start: str
    """left, centre or right."""
    position: str
    """P1, P3 or P5."""
    runs: int
    successes: int
    """Runs that completed the shot (outcome `success`)."""
    framed: FramedRates
    reward: SimReal
    area: MetricComparison
    x: MetricComparison
    y: MetricComparison


class ErrorCell(BaseModel):
    error: float | None
    """Mean over the runs of |final - target|, in frame units (area: percent points)."""
    relative_pct: float | None
    """The error as a percent of the target."""


class ErrorRow(BaseModel):
    start: str
    position: str
    runs: int
    real: ErrorCell
    sim: ErrorCell


class ErrorTable(BaseModel):
    """Tables III (area), IV (x) and V (y)."""

    metric: str
    target: float
    rows: list[ErrorRow]


class SuccessRate(BaseModel):
    """The random-start runs: how many completed the shot, and how many were framed."""

    runs: int
    successes: int
    rate: float | None
    """successes / runs; None without runs."""
    framed: FramedRates


class Sim2RealReport(BaseModel):
    policy_id: int
    robot_id: int | None
    campaign_id: int | None
    runs: int
    """Runs the report is made from (finished or stopped ones)."""
    starts: list[StartRow]
    errors: list[ErrorTable]
    random: SuccessRate
    framed_x_tolerance: float
    """A framed shot ends with the subject's centre within this of the target x (frame units)..."""
    framed_y_tolerance: float
    """... and within this of the target y."""


def _error(finals: Sequence[dict[str, float] | None], metric: str, target: float) -> ErrorCell:
    error = _mean([abs(f[metric] - target) if f is not None else None for f in finals])
    return ErrorCell(error=error, relative_pct=None if error is None else 100.0 * error / target)


def _count(framed: Sequence[bool]) -> FramedCount:
    return FramedCount(runs=len(framed), framed=sum(framed), rate=sum(framed) / len(framed) if framed else None)


def framed_rates(records: Sequence[RunRecord], targets: FramingTargets) -> FramedRates:
    """The framed counts of these runs, real and sim (the sim over the runs with a twin)."""
    twinned = [r for r in records if r.sim.get("visible")]
    return FramedRates(
        real=_count([is_framed(r.outcome, r.real, targets) for r in records]),
        sim=_count([is_framed(r.sim_outcome, r.sim, targets) for r in twinned]),
    )


def make_report(
    records: Sequence[RunRecord],
    policy_id: int,
    robot_id: int | None = None,
    campaign_id: int | None = None,
    targets: FramingTargets | None = None,
) -> Sim2RealReport:
    targets = targets or FramingTargets()
    rows: list[StartRow] = []
    errors: dict[str, list[ErrorRow]] = {metric: [] for metric in METRICS}
    for name, starts in START_GROUPS.items():
        group = [r for r in records if r.start in starts]
        real_finals = [final_framing(r.real) for r in group]
        sim_finals = [final_framing(r.sim) for r in group]
        comparisons = {
            metric: MetricComparison(
                sim=_mean([f[metric] if f else None for f in sim_finals]),
                real=_mean([f[metric] if f else None for f in real_finals]),
                srcc=_mean([srcc(r, metric) for r in group]),
            )
            for metric in METRICS
        }
        rows.append(
            StartRow(
                start=name,
                position=POSITIONS[name],
                runs=len(group),
                successes=sum(r.outcome == "success" for r in group),
                framed=framed_rates(group, targets),
                reward=SimReal(
                    sim=_mean([r.sim_total_reward for r in group]), real=_mean([r.total_reward for r in group])
                ),
                **comparisons,
            )
        )
        for metric in METRICS:
            target = target_of(metric, targets)
            errors[metric].append(
                ErrorRow(
                    start=name,
                    position=POSITIONS[name],
                    runs=len(group),
                    real=_error(real_finals, metric, target),
                    sim=_error(sim_finals, metric, target),
                )
            )
    random = [r for r in records if r.start == "random"]
    successes = sum(r.outcome == "success" for r in random)
    return Sim2RealReport(
        policy_id=policy_id,
        robot_id=robot_id,
        campaign_id=campaign_id,
        runs=len(records),
        starts=rows,
        errors=[
            ErrorTable(metric=metric, target=target_of(metric, targets), rows=errors[metric]) for metric in METRICS
        ],
        random=SuccessRate(
            runs=len(random),
            successes=successes,
            rate=successes / len(random) if random else None,
            framed=framed_rates(random, targets),
        ),
        framed_x_tolerance=targets.framed_x_tolerance,
        framed_y_tolerance=targets.framed_y_tolerance,
    )


# -- markdown ------------------------------------------------------------------------------


def _number(value: float | None, digits: int = 2) -> str:
    return MISSING if value is None else f"{value:.{digits}f}"


def _cell(cell: ErrorCell) -> str:
    if cell.error is None or cell.relative_pct is None:
        return MISSING
    return f"{cell.error:.2f} ({cell.relative_pct:.1f}%)"


def _framed(count: FramedCount) -> str:
    if count.rate is None:
        return MISSING
    return f"{count.framed} / {count.runs} ({100 * count.rate:.1f}%)"


def _completed(successes: int, runs: int) -> str:
    return f"{successes} / {runs}" if runs else MISSING


def _start(name: str, position: str) -> str:
    return f"{name.capitalize()} ({position})"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" for _ in header) + "|",
        *("| " + " | ".join(row) + " |" for row in rows),
    ]


def _framed_rows(report: Sim2RealReport) -> list[list[str]]:
    """The framed-shots table's rows: each canonical start, then the random starts."""
    rows = [(_start(r.start, r.position), r.runs, r.successes, r.framed) for r in report.starts]
    rows.append(("Random", report.random.runs, report.random.successes, report.random.framed))
    return [
        [label, str(runs), _framed(framed.real), _framed(framed.sim), _completed(successes, runs)]
        for label, runs, successes, framed in rows
    ]


def _percent(rate: float | None) -> str:
    return MISSING if rate is None else f"{100 * rate:.1f}%"


def random_text(random: SuccessRate) -> str:
    """The random starts' line: "30 of 75 runs were framed (40.0%); 52 of 75 runs completed
    the shot (69.3%)." (the framed count is the real runs')."""
    framed = random.framed.real
    return (
        f"{framed.framed} of {framed.runs} runs were framed ({_percent(framed.rate)}); "
        f"{random.successes} of {random.runs} runs completed the shot ({_percent(random.rate)})."
    )


def to_markdown(report: Sim2RealReport) -> str:
    """The report as the paper's tables, in Markdown."""
    scope = f"policy {report.policy_id}"
    if report.robot_id is not None:
        scope += f", robot {report.robot_id}"
    if report.campaign_id is not None:
        scope += f", campaign {report.campaign_id}"
    lines = [f"# Sim-to-real: {scope}", "", f"{report.runs} runs (finished or stopped).", ""]
    targets = {table.metric: table.target for table in report.errors}
    lines += [
        "## Framed shots",
        "",
        f"Runs that completed the shot with the subject's centre within {report.framed_x_tolerance:g} of x "
        f"{targets['x']:g} and {report.framed_y_tolerance:g} of y {targets['y']:g} (frame units) at the last step it "
        "was seen; sim: each run's sim twin. Completed: the runs that completed the shot, framed or not.",
        "",
        *_table(["Start", "Runs", "Framed real", "Framed sim", "Completed real"], _framed_rows(report)),
        "",
    ]
    lines += [
        "## Table II: sim vs real per start",
        "",
        "Means over the runs of each start: cumulative reward, final object area (percent of the frame) "
        "and position (frame units, 120 x 80); SRCC is the Pearson correlation of the sim and real "
        "per-step series of the same run, averaged over the runs.",
        "",
    ]
    header = ["Start", "Runs", "Reward sim", "Reward real"]
    for metric in METRICS:
        title = COLUMN_TITLES[metric]
        header += [f"{title} sim", f"{title} real", f"{title} SRCC"]
    body = []
    for row in report.starts:
        cells = [_start(row.start, row.position), str(row.runs)]
        cells += [_number(row.reward.sim), _number(row.reward.real)]
        for metric in METRICS:
            comparison: MetricComparison = getattr(row, metric)
            cells += [_number(comparison.sim), _number(comparison.real), _number(comparison.srcc)]
        body.append(cells)
    lines += [*_table(header, body), ""]
    for number, table in zip(("III", "IV", "V"), report.errors, strict=True):
        lines += [
            f"## Table {number}: {METRIC_TITLES[table.metric].lower()} error (target {table.target:g})",
            "",
            "Mean |final - target| over the runs, with the error relative to the target.",
            "",
            *_table(
                ["Start", "Runs", "Real", "Sim"],
                [[_start(r.start, r.position), str(r.runs), _cell(r.real), _cell(r.sim)] for r in table.rows],
            ),
            "",
        ]
    lines += ["## Random starts", "", random_text(report.random), ""]
    return "\n".join(lines)
