"""The robustness evaluations: the conditions change what they say, and only that."""

from __future__ import annotations

import math

import pytest

from robot.config import TaskConfig
from robot.envs.batch import DollyInBatch
from robot.expert import ScriptedExpert
from worker.robustness import CONDITIONS, evaluate_robustness, to_markdown


@pytest.mark.parametrize(("condition", "distance_m", "max_bearing_deg"), [("far", 9.5, 40.0), ("wide", 7.0, 55.0)])
def test_the_conditions_move_the_starts_beyond_the_training_ones(condition, distance_m, max_bearing_deg):
    config = TaskConfig(starts=CONDITIONS[condition].starts)
    batch = DollyInBatch(5, task="base", config=config)
    for index, start in enumerate(("P1", "P2", "P3", "P4", "P5")):
        batch.reset_one(index, seed=index, start=start)
    poses = batch.start_poses
    assert [round(math.hypot(p.x_m, p.y_m), 6) for p in poses] == [distance_m] * 5
    bearings = [math.degrees(math.atan2(p.x_m, -p.y_m)) for p in poses]
    assert bearings[0] == pytest.approx(-max_bearing_deg) and bearings[-1] == pytest.approx(max_bearing_deg)


def test_the_expert_is_evaluated_under_each_condition_and_the_table_says_so():
    results = evaluate_robustness(
        lambda: ScriptedExpert("base", "steady", seed=0),
        "base",
        ["trained", "far", "bullet"],
        episodes=10,
        bullet_episodes=2,
    )
    assert set(results) == {"trained", "far", "bullet"}
    assert results["bullet"]["episodes"] == 2 and results["far"]["episodes"] == 10
    assert results["far"]["mean_length"] > results["trained"]["mean_length"]  # 2.5 m farther to drive
    assert results["trained"]["framed_rate"] == 1.0  # the expert frames every shot as trained
    table = to_markdown([{"policy_id": 7, "algo": "gail", "task": "base", "seed": 0, **results}])
    assert "| GAIL base seed 0 (policy 7) | 100% / 100% /" in table and "| - |" in table  # wide, heading not run
