"""`dolly experiment takeover` end to end on a tiny budget: a weak policy, a round of rollouts
the scripted expert corrects through the teleop session, an improve job, fresh demos."""

from __future__ import annotations

import json
import math

import numpy as np

from app.experiments.scripted_operator import TakeoverRule
from app.experiments.takeover import TakeoverExperiment, TakeoverPlan
from app.experiments.takeover_report import write_takeover_report
from app.jobs.queue import JobQueue
from worker.experiments import run_any_job
from worker.runner import Worker


def run_jobs(studio) -> None:
    """A worker in this process, until the queue is empty (the command starts `dolly worker`)."""
    worker = Worker(studio.settings, run_job=run_any_job)
    try:
        worker.run(exit_when_idle=True)
    finally:
        worker.close()


def test_the_takeover_experiment_runs_end_to_end_and_reports_each_round(studio, tmp_path):
    plan = TakeoverPlan(base_demos=1, rounds=1, rollouts=2, epochs=2, eval_episodes=3, fresh_doublings=1, seed=3)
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
    # The control: the base demos alone, for as many gradient steps as the improve job took.
    control = studio.policies.get(corrected["control"]["policy_id"])
    assert control.dataset_version_id == studio.policies.get(start["policy_id"]).dataset_version_id
    lineage = improved.lineage
    expected_epochs = math.ceil(2 * (lineage["base_steps"] + lineage["corrected_steps"]) / lineage["base_steps"])
    assert corrected["control"]["epochs"] == expected_epochs
    (fresh,) = chain["fresh_demos"]
    assert fresh["fresh_demos"] >= 1 and fresh["human_steps"] > 0

    paths = write_takeover_report(report, tmp_path / "report")
    assert json.loads(paths[0].read_text())["chains"][0]["rounds"][1]["policy_id"] == corrected["policy_id"]
    assert report["summary"][1]["intervention_rate"]["mean"] == corrected["intervention_rate"]
    assert "| 1 |" in paths[1].read_text()
    assert (
        paths[2].stat().st_size > 10_000 and np.frombuffer(paths[2].read_bytes()[:8], np.uint8)[1:4].tobytes() == b"PNG"
    )


def test_a_round_nobody_took_over_keeps_its_policy_and_queues_nothing(studio):
    never = TakeoverRule(take_over_at=math.inf)
    plan = TakeoverPlan(base_demos=1, rounds=1, rollouts=1, epochs=1, eval_episodes=1, fresh_doublings=1, rule=never)
    report = TakeoverExperiment(studio, plan, run_jobs=run_jobs, log=lambda _: None).run()
    start, untouched = report["chains"][0]["rounds"]
    assert untouched["operator_steps"] == 0 and not untouched["improved"]
    assert untouched["policy_id"] == start["policy_id"]
    assert not any(job.kind == "improve" for job in JobQueue(studio.db).page()[0])
