"""Scoring an episode: a completed shot counts as framed only when it ends centred."""

from __future__ import annotations

import numpy as np
import pytest

from robot.config import FramingTargets
from robot.evaluation import final_second_framing_error, score_arrays, summarize

TARGETS = FramingTargets()
DT = 1 / 30


def episode(final_x: float, final_y: float, outcome: str = "success", steps: int = 60, targets=TARGETS):
    """An episode whose subject sits at (final_x, final_y) on every step."""
    framings = np.tile((1.0, final_x, final_y, 10.0), (steps + 1, 1))
    return score_arrays(
        "P3", outcome, np.zeros((steps, 2)), np.zeros(steps), framings, ["success"], np.zeros((steps, 1)), targets, DT
    )


@pytest.mark.parametrize(
    ("x", "y", "outcome", "framed"),
    [
        (60.0, 40.0, "success", True),
        (71.9, 47.9, "success", True),  # inside both tolerances (12 and 8 frame units)
        (48.0, 32.0, "success", True),  # on their edges
        (72.5, 40.0, "success", False),  # completed, but off-centre sideways
        (60.0, 48.5, "success", False),  # ... or vertically
        (60.0, 40.0, "timeout", False),  # centred, but the shot never completed
        (60.0, 40.0, "subject_lost", False),
    ],
)
def test_a_shot_is_framed_when_completed_and_centred(x, y, outcome, framed):
    result = episode(x, y, outcome)
    assert result.framed is framed
    assert result.success is (outcome == "success")


def test_the_tolerances_come_from_the_task_config():
    loose = FramingTargets(framed_x_tolerance=20.0)
    assert not episode(75.0, 40.0).framed
    assert episode(75.0, 40.0, targets=loose).framed


def test_the_final_second_error_averages_the_last_30_steps_and_counts_unseen_steps_as_the_worst():
    framings = np.tile((1.0, 66.0, 48.0, 10.0), (101, 1))  # 10 units from the target
    framings[:71, 1] = 0.0  # far off before the last second: not counted
    assert final_second_framing_error(framings, TARGETS, DT) == pytest.approx(10.0)
    framings[-15:, 0] = 0.0  # unseen for the last half second
    half_diagonal = np.hypot(60.0, 40.0)
    assert final_second_framing_error(framings, TARGETS, DT) == pytest.approx((15 * 10.0 + 15 * half_diagonal) / 30)


def test_the_summary_reports_the_framed_rate_beside_the_completed_rate():
    summary = summarize([episode(60.0, 40.0), episode(80.0, 40.0), episode(60.0, 40.0, "timeout")])
    assert summary["framed_rate"] == pytest.approx(1 / 3)
    assert summary["success_rate"] == pytest.approx(2 / 3)
    assert summary["mean_final_second_framing_error"] == pytest.approx(20.0 / 3)
