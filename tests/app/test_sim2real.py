"""The sim-to-real tables: SRCC, final framing errors, completed and framed rates, and their Markdown."""

from __future__ import annotations

import pytest

from app.robots.sim2real import RunRecord, final_framing, is_framed, make_report, pearson, srcc, to_markdown
from robot.config import FramingTargets


def series(area: list[float], x: list[float] | None = None, y: list[float] | None = None, visible=None) -> dict:
    n = len(area)
    return {
        "area": area,
        "x": x if x is not None else [60.0] * n,
        "y": y if y is not None else [40.0] * n,
        "visible": visible if visible is not None else [True] * n,
    }


def record(
    start: str, real: dict, sim: dict, outcome: str = "success", reward=(-10.0, -12.0), sim_outcome="success"
) -> RunRecord:
    return RunRecord(
        start=start,
        outcome=outcome,
        total_reward=reward[0],
        sim_total_reward=reward[1],
        real=real,
        sim=sim,
        sim_outcome=sim_outcome,
    )


def test_srcc_is_one_for_identical_series_minus_one_for_a_negated_one_and_none_for_a_constant_one():
    rising = [1.0, 2.0, 4.0, 7.0, 11.0]
    assert pearson(rising, rising) == pytest.approx(1.0)
    assert pearson(rising, [-v for v in rising]) == pytest.approx(-1.0)
    assert pearson(rising, [3.0] * 5) is None
    assert pearson([0.1] * 7, [0.1] * 7) is None  # constant, whatever floating point makes of its mean
    assert pearson([1.0], [1.0]) is None


def test_srcc_compares_the_common_prefix_of_the_sim_and_real_series():
    real = series([1.0, 2.0, 3.0, 4.0, 0.0, 0.0])  # the real run went on after the sim episode ended
    sim = series([2.0, 4.0, 6.0, 8.0])
    assert srcc(record("P3", real, sim), "area") == pytest.approx(1.0)
    assert srcc(record("P3", real, sim), "x") is None  # constant x: undefined, not zero


def test_the_final_framing_is_the_last_one_in_which_the_subject_was_seen():
    assert final_framing(series([5.0, 9.0, 0.0], x=[50, 58, 0], visible=[True, True, False])) == {
        "area": 9.0,
        "x": 58.0,
        "y": 40.0,
    }
    assert final_framing(series([0.0, 0.0], visible=[False, False])) is None


def test_the_tables_average_over_the_runs_of_each_start_and_give_errors_against_the_targets():
    runs = [
        record("P1", series([8.0, 10.2], x=[55, 59.6], y=[35, 37.2]), series([8.0, 10.4], x=[55, 59.8], y=[35, 38.8])),
        record("left", series([8.0, 10.2], x=[55, 59.6], y=[35, 37.2]), series([9.0, 10.0], x=[55, 59.8], y=[35, 39])),
        record("P3", series([7.0, 9.0]), series([7.0, 9.0]), reward=(-5.0, -4.0)),
        record("random", series([1.0]), series([1.0]), outcome="success"),
        record("random", series([1.0]), series([1.0]), outcome="subject_lost"),
    ]
    report = make_report(runs, policy_id=3)
    left, centre, right = report.starts
    assert (left.start, left.position, left.runs, centre.runs, right.runs) == ("left", "P1", 2, 1, 0)
    assert left.area.real == pytest.approx(10.2) and left.area.sim == pytest.approx(10.2)
    assert left.x.real == pytest.approx(59.6) and left.y.sim == pytest.approx(38.9)
    assert left.area.srcc == pytest.approx(1.0)  # both runs: two points each, rising together
    assert centre.reward.real == -5.0 and centre.reward.sim == -4.0
    assert right.area.real is None and right.reward.real is None

    area, x, y = report.errors
    assert (area.target, x.target, y.target) == (10.0, 60.0, 40.0)
    assert area.rows[0].real.error == pytest.approx(0.2)
    assert area.rows[0].real.relative_pct == pytest.approx(2.0)
    assert y.rows[0].real.error == pytest.approx(2.8) and y.rows[0].real.relative_pct == pytest.approx(7.0)
    assert x.rows[1].real.error == pytest.approx(0.0)  # centre: x held at the target
    assert area.rows[2].real.error is None  # no run from the right
    assert (report.random.runs, report.random.successes, report.random.rate) == (2, 1, 0.5)


def test_a_run_is_framed_when_it_completed_with_the_subject_centred_at_the_last_step_it_was_seen():
    targets = FramingTargets()  # within 12 of x 60 and 8 of y 40
    assert is_framed("success", series([9.0, 10.0], x=[30, 72], y=[20, 32]), targets)  # both at the edge
    assert not is_framed("success", series([10.0], x=[72.5]), targets)
    assert not is_framed("success", series([10.0], y=[31.5]), targets)
    assert not is_framed("timeout", series([10.0]), targets)  # centred, but not completed
    assert not is_framed(None, series([10.0]), targets)
    seen_then_lost = series([10.0, 0.0], x=[60, 0], y=[40, 0], visible=[True, False])
    assert is_framed("success", seen_then_lost, targets)
    assert not is_framed("success", series([0.0], visible=[False]), targets)


def test_the_framed_rate_counts_per_start_and_over_random_starts_real_and_sim():
    centred, off = series([8.0, 10.0]), series([8.0, 10.0], x=[60, 80])
    runs = [
        record("P1", centred, centred),
        record("left", off, centred),
        record("P1", centred, off, outcome="timeout", sim_outcome="success"),
        record("random", centred, centred, sim_outcome="subject_lost"),
        record("random", centred, {}, outcome="too_close"),  # no twin: not counted on the sim side
    ]
    report = make_report(runs, policy_id=3)
    left, centre, _ = report.starts
    assert (left.framed.real.framed, left.framed.real.runs, left.framed.real.rate) == (1, 3, pytest.approx(1 / 3))
    assert (left.framed.sim.framed, left.framed.sim.runs) == (2, 3)
    assert left.successes == 2  # completed, framed or not
    assert (centre.framed.real.runs, centre.framed.real.rate, centre.framed.sim.rate) == (0, None, None)
    random = report.random.framed
    assert (random.real.framed, random.real.runs, random.sim.framed, random.sim.runs) == (1, 2, 0, 1)
    assert (report.framed_x_tolerance, report.framed_y_tolerance) == (12.0, 8.0)

    text = to_markdown(report)
    assert "| Start | Runs | Framed real | Framed sim | Completed real |" in text
    assert "| Left (P1) | 3 | 1 / 3 (33.3%) | 2 / 3 (66.7%) | 2 / 3 |" in text
    assert "| Centre (P3) | 0 | n/a | n/a | n/a |" in text
    assert "| Random | 2 | 1 / 2 (50.0%) | 0 / 1 (0.0%) | 1 / 2 |" in text
    assert "within 12 of x 60 and 8 of y 40" in text
    assert "1 of 2 runs were framed (50.0%); 1 of 2 runs completed the shot (50.0%)." in text


def test_the_markdown_holds_the_papers_tables():
    runs = [record(start, series([8.0, 10.0]), series([8.0, 10.5])) for start in ("P1", "P3", "P5")]
    text = to_markdown(make_report(runs, policy_id=7, robot_id=2))
    for heading in ("Table II", "Table III", "Table IV", "Table V", "Random starts"):
        assert heading in text
    assert "| Start | Runs | Reward sim | Reward real | Area sim | Area real | Area SRCC |" in text
    assert "| Left (P1) | 1 | -12.00 | -10.00 | 10.50 | 10.00 | 1.00 |" in text
    assert "| Centre (P3) | 1 | 0.00 (0.0%) | 0.50 (5.0%) |" in text  # the area errors, real then sim
    assert "0 of 0 runs completed the shot (n/a)" in text


def test_the_experiment_puts_the_methods_side_by_side():
    from app.experiments.sim2real import side_by_side

    def entry(policy_id: int, algo: str, final_area: float) -> dict:
        records = [
            record(start, series([2.0, 6.0, final_area]), series([2.0, 5.0, 10.0]))
            for start in ("P1", "P3", "P5", "random", "random")
        ]
        report = make_report(records, policy_id).model_dump()
        return {"policy": {"id": policy_id, "algo": algo}, "report": report}

    table = side_by_side([entry(4, "gail", 10.2), entry(11, "td3", 11.0)])
    entry_without_framed = entry(4, "gail", 10.2)
    lines = table.splitlines()
    assert lines[2].startswith("| GAIL (policy 4) | left (P1, 1 runs) | -12.00 | -10.00 | 10.00 | 10.20 |")
    assert any(line.startswith("| TD3 (policy 11) | left | 1.00 (10.0%)") for line in lines)
    assert "| method | random-start runs | framed | framed rate | completed | completed rate |" in lines
    assert "| GAIL (policy 4) | 2 | 2 | 100% | 2 | 100% |" in lines
    del entry_without_framed["report"]["random"]["framed"]  # a report from before framed shots
    assert "| GAIL (policy 4) | 2 | n/a | n/a | 2 | 100% |" in side_by_side([entry_without_framed]).splitlines()
