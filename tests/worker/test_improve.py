"""Improve jobs (HG-DAgger): a person's corrections of a policy, aggregated with its demos,
train a new policy whose row names its parent and lineage. The jobs run in-process through
the worker's own handler (`run_any_job`, what `dolly worker` runs), on tiny budgets."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np
import pytest

from app.jobs.queue import JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.library.datasets import DatasetCreate
from app.models import Job, JobKind, Policy
from app.studio import Studio
from tests.worker.conftest import TINY, DemoLibrary

TINY_IMPROVE = {"bc": {"n_epochs": 2}, "eval": {"episodes": 3, "per_canonical_start": 0}, "torch_threads": 1}


@dataclass
class Corrections:
    studio: Studio
    library: DemoLibrary
    parent: Policy
    version_id: int
    """The corrected rollouts' dataset version."""
    flagged: int
    """Steps the person drove in them."""
    base_steps: int


@pytest.fixture
def corrections(library: DemoLibrary, tmp_path) -> Iterator[Corrections]:
    """A BC parent of the base demos, and two of its rollouts that a person took over twice
    each. The parent's network is an untrained BC one and its train job a finished row with
    the tiny settings (which a GAIL fine-tune continues): nothing here trains."""
    from robot.envs.dolly_in import DollyInEnv
    from worker.algorithms.bc import make_policy

    studio = Studio(library.settings)
    base = library.versions["base"]
    trained_by = JobQueue(studio.db).submit(
        JobKind.train, {**TINY, "algo": "bc", "task": "base", "dataset_version": base}
    )
    parent = studio.policies.create(algo="bc", task="base", dataset_version_id=base, job_id=trained_by.id)
    JobQueue(studio.db).claim("earlier", kinds=[JobKind.train.value])
    JobQueue(studio.db).succeed(trained_by.id, policy_id=parent.id)
    env = DollyInEnv(task="base")
    network = make_policy(env.observation_space, env.action_space, (64, 64), 1e-3)
    env.close()
    network.save(str(tmp_path / "model.zip"))
    artifacts = studio.policies.store_artifacts(parent.id, {"model": tmp_path / "model.zip"})
    parent = studio.policies.update(parent.id, artifacts=artifacts)

    demos = studio.datasets.demos_of(studio.datasets.version(base))
    flagged, ids = 0, []
    for demo in demos[:2]:
        take = studio.library.load(demo)
        flags = np.zeros(len(take), dtype=bool)
        flags[20:60] = True  # took over, handed back
        flags[-30:] = True  # took over to the end of the shot
        flagged += int(flags.sum())
        rollout = replace(take, meta={**take.meta, "policy_id": parent.id}, intervention=flags)
        ids.append(studio.library.add(rollout, "base", start=demo.start).id)
    _, version = studio.datasets.create(DatasetCreate(name="corrections", demo_ids=ids))
    yield Corrections(studio, library, parent, version.id, flagged, sum(d.length for d in demos))
    studio.close()


def run_queued(corrections: Corrections, job: Job) -> Job:
    """Run a queued job as `dolly worker` does; the job as it ended."""
    from worker.experiments import run_any_job
    from worker.runner import Worker

    worker = Worker(corrections.library.settings, worker_id="test", run_job=run_any_job)
    try:
        worker.run_job(worker.queue.claim("test"))
        return worker.queue.get(job.id)
    finally:
        worker.close()


def run_improve_job(corrections: Corrections, **config) -> tuple[Job, Policy]:
    """Queue an improve job as the API does, run it as `dolly worker` does."""
    request = JobRequest(
        kind="improve",
        policy_id=corrections.parent.id,
        dataset_version=corrections.version_id,
        seed=1,
        config={**TINY_IMPROVE, **config},
    )
    job = run_queued(corrections, submit_job(corrections.studio, request))
    assert job.status == "succeeded", job.error
    return job, corrections.studio.policies.get(job.policy_id)


def test_a_bc_improve_job_learns_from_the_persons_steps_and_the_base_and_records_its_lineage(corrections):
    job, policy = run_improve_job(corrections)
    assert (policy.algo, policy.task, policy.job_id) == ("bc", "base", job.id)
    assert policy.parent_policy_id == corrections.parent.id
    assert policy.lineage == {
        "parent_policy_id": corrections.parent.id,
        "dataset_version_ids": [corrections.library.versions["base"], corrections.version_id],
        "method": "bc",
        "corrected_steps": corrections.flagged,  # the person's steps only, not the policy's
        "base_steps": corrections.base_steps,
    }
    # BC counts its samples: 2 epochs over exactly the aggregate.
    assert job.timesteps_done == 2 * (corrections.flagged + corrections.base_steps)
    assert policy.metrics["episodes"] == 3 and "framed_rate" in policy.metrics["overall"]
    assert {"model", "onnx", "contract"} <= set(policy.artifacts)
    # The parent (a BC policy) was a candidate too: the job kept whichever framed more.
    selection = policy.metrics["selection"]
    retrained, parent = selection["history"]
    assert (retrained["steps"], parent["steps"]) == (job.timesteps_done, 0)
    score = lambda p: (p["framed_rate"], p["success_rate"])  # noqa: E731  (no return tiebreak)
    assert selection["chosen_steps"] == (0 if score(parent) > score(retrained) else job.timesteps_done)


def test_a_gail_improve_job_continues_the_parents_network_with_its_settings(corrections):
    # The parent's train job ran 4 envs x 128 steps a rollout: 512 steps is one GAIL round.
    job, policy = run_improve_job(corrections, method="gail", gail_timesteps=512)
    assert (policy.algo, policy.total_timesteps, policy.parent_policy_id) == ("gail", 512, corrections.parent.id)
    assert policy.lineage["method"] == "gail" and policy.lineage["corrected_steps"] == corrections.flagged
    # The parent's network was the selection's first candidate (5 episodes, as its job's).
    selection = policy.metrics["selection"]
    assert selection["history"][0]["steps"] == 0 and selection["episodes"] == 5
    logs = [line.message for line in JobQueue(corrections.studio.db).logs(job.id, 0)]
    assert "the generator starts from the trained policy's network" in logs


def test_an_improve_job_queued_on_takes_alone_fails_saying_why_and_registers_nothing(corrections):
    # Queued past the studio's checks (as a script could): the worker checks it again.
    takes = corrections.library.versions["base"]  # no intervention data: nothing corrected
    config = {"parent_policy_id": corrections.parent.id, "dataset_version_id": takes, **TINY_IMPROVE}
    job = run_queued(corrections, JobQueue(corrections.studio.db).submit(JobKind.improve, config))
    assert (job.status, job.policy_id) == ("failed", None)
    assert job.error == (
        f"the job failed: dataset version {takes} holds no correction: no rollout of a policy that a person "
        "took over (takes a person drove alone can be the base: config.base_dataset_version_id)"
    )
    assert [p.id for p in corrections.studio.policies.page(limit=10)[0]] == [corrections.parent.id]


def test_a_rollout_gives_the_steps_the_person_drove_each_with_its_next_observation(expert_take):
    from worker.improve import intervention_segments

    flags = np.zeros(len(expert_take), dtype=bool)
    flags[5:9] = True
    flags[-3:] = True
    segments = intervention_segments(replace(expert_take, intervention=flags))
    assert [len(s.acts) for s in segments] == [4, 3]
    assert np.array_equal(np.concatenate([s.acts for s in segments]), expert_take.acts[flags])
    assert np.array_equal(segments[0].obs, expert_take.obs[5:10])  # obs[t + 1] of the last step too
    assert [s.terminal for s in segments] == [False, expert_take.terminal]
    assert intervention_segments(replace(expert_take, intervention=np.zeros(len(expert_take), dtype=bool))) == []
    (whole,) = intervention_segments(expert_take)  # a take the person drove alone counts whole
    assert len(whole.acts) == len(expert_take)


@pytest.fixture
def expert_take(demo_library: DemoLibrary):
    studio = Studio(demo_library.settings)
    try:
        version = studio.datasets.version(demo_library.versions["base"])
        return studio.library.load(studio.datasets.demos_of(version)[0])
    finally:
        studio.close()
