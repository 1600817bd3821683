"""`dolly experiment takeover` end to end on a tiny budget: a weak policy, a round of rollouts
the scripted expert corrects through the teleop session, an improve job, fresh demos."""

from __future__ import annotations

import json

import numpy as np

from app.teleop.takeover_experiment import TakeoverExperiment, TakeoverPlan, write_takeover_report
from worker.experiments import run_any_job
from worker.runner import Worker


def test_the_takeover_experiment_runs_end_to_end_and_reports_each_round(studio, tmp_path):
    def run_jobs(studio) -> None:
        worker = Worker(studio.settings, run_job=run_any_job)
        try:
            worker.run(exit_when_idle=True)
        finally:
            worker.close()

    plan = TakeoverPlan(
        base_demos=1, base_epochs=2, rounds=1, rollouts=2, epochs=2, eval_episodes=3, fresh_doublings=1, seed=3
    )
    report = TakeoverExperiment(studio, plan, run_jobs=run_jobs, log=lambda _: None).run()

    (chain,) = report["chains"]
    start, corrected = chain["rounds"]
    assert corrected["rollouts"] == 2 and corrected["steps"] > 0
    assert corrected["intervention_rate"] == corrected["operator_steps"] / corrected["steps"]
    # The round's rollouts are corrected demos in the library, each saying who drove every step.
    version = studio.datasets.version(corrected["dataset_version_id"])
    demos = studio.datasets.demos_of(version)
    flags = [studio.library.load(d).intervention for d in demos]
    assert all(f is not None for f in flags)
    assert sum(int(f.sum()) for f in flags) == corrected["operator_steps"]
    assert {d.policy_id for d in demos} == {start["policy_id"]}
    # The improve job registered the next policy with its lineage.
    improved = studio.policies.get(corrected["policy_id"])
    assert improved.parent_policy_id == start["policy_id"]
    assert corrected["dataset_version_id"] in improved.lineage["dataset_version_ids"]
    assert 0.0 <= corrected["framed_rate"] <= 1.0
    (fresh,) = chain["fresh_demos"]
    assert fresh["fresh_demos"] >= 1 and fresh["human_steps"] > 0

    paths = write_takeover_report(report, tmp_path / "report")
    assert json.loads(paths[0].read_text())["chains"][0]["rounds"][1]["policy_id"] == corrected["policy_id"]
    assert report["summary"][1]["intervention_rate"]["mean"] == corrected["intervention_rate"]
    assert "| 1 |" in paths[1].read_text()
    assert (
        paths[2].stat().st_size > 10_000 and np.frombuffer(paths[2].read_bytes()[:8], np.uint8)[1:4].tobytes() == b"PNG"
    )
