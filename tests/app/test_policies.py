"""A policy's readiness to deploy, from its evaluation's framed rate."""

from __future__ import annotations

import pytest

from app.library.policies import READY_FRAMED_RATE, readiness


def overall(**summary) -> dict:
    return {"overall": {"success_rate": 1.0, "mean_return": 40.0, **summary}}


def test_a_policy_framing_at_least_90_percent_of_its_shots_is_ready():
    assert READY_FRAMED_RATE == 0.9
    assert readiness(overall(framed_rate=0.9)) == (True, "")
    assert readiness(overall(framed_rate=1)) == (True, "")


@pytest.mark.parametrize(
    ("metrics", "reason"),
    [
        (overall(framed_rate=0.4), "frames 40% of evaluation shots, below 90%"),
        (overall(framed_rate=0.899), "frames 89% of evaluation shots, below 90%"),  # never "90%, below 90%"
        (overall(framed_rate=0.29), "frames 29% of evaluation shots, below 90%"),  # 0.29 * 100 is 28.999...
        (overall(framed_rate=0.0), "frames 0% of evaluation shots, below 90%"),
        ({}, "not evaluated"),  # the worker died mid-evaluation
        ({"overall": None}, "not evaluated"),
        (overall(), "no framed rate measured (evaluated before framed shots were scored)"),
        (overall(framed_rate=None), "no framed rate measured (evaluated before framed shots were scored)"),
        (overall(framed_rate=float("nan")), "no framed rate measured (evaluated before framed shots were scored)"),
        (overall(framed_rate=True), "no framed rate measured (evaluated before framed shots were scored)"),
    ],
)
def test_a_policy_is_not_ready_with_the_reason(metrics, reason):
    ready, why = readiness(metrics)
    assert (ready, why) == (False, reason)
