"""Improve jobs: one round of HG-DAgger from a person's corrections of a policy.

HG-DAgger (Kelly et al., ICRA 2019, "HG-DAgger: Interactive Imitation Learning with Human
Experts"): the policy drives, a person takes over where it goes wrong and hands back, and
only the steps the person drove are expert labels; the steps the policy drove itself
teach nothing (they are what is being corrected). So of each corrected rollout the
aggregate takes the transitions of the intervention steps alone (obs[t], acts[t],
obs[t + 1], done), as trajectories cut at each hand-back (`intervention_segments`); a
demo without flags (a take the person drove alone) counts whole. The aggregate is those
plus every transition of the base demos (the parent's own), each demo once.

Method "bc" trains BC from scratch on the aggregate (HG-DAgger's own learner); "gail"
continues GAIL from the parent's network with the aggregate as the expert's data. The
new policy is exported, evaluated and registered exactly as a train job's
(`worker.policies.register_policy`), with its parent and lineage on its row.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from app.jobs.improve import ImproveConfig, plan_improve
from app.jobs.train import TrainConfig
from app.library.demo_files import Demonstration
from app.library.policies import PolicyRegistry
from app.models import Job, PolicyLineage
from app.studio import Studio
from worker.context import JobContext, JobPhaseName
from worker.policies import load_sb3_policy, register_policy


def intervention_segments(demonstration: Demonstration) -> list[Any]:
    """The steps a person drove, as imitation trajectories: each run of flagged steps
    [a, b) is obs[a : b + 1], acts[a : b] (so each step keeps its next observation), and is
    terminal only where it ends an episode that ended. A demo without flags is one whole
    trajectory; a rollout the person never took over gives none."""
    from imitation.data.types import TrajectoryWithRew

    if demonstration.intervention is None:
        return [demonstration.to_imitation()]
    flags = demonstration.intervention.astype(np.int8)
    edges = np.diff(np.concatenate(([0], flags, [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    steps = len(demonstration)
    return [
        TrajectoryWithRew(
            obs=demonstration.obs[a : b + 1],
            acts=demonstration.acts[a:b],
            infos=np.array(demonstration.infos[a:b], dtype=object),
            terminal=bool(demonstration.terminal and b == steps),
            rews=demonstration.rews[a:b].astype(np.float32),
        )
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True)
    ]


@dataclass(frozen=True)
class Aggregate:
    """HG-DAgger's training data: the corrections' expert steps and the base demos."""

    trajectories: list[Any]
    corrected_steps: int
    """Transitions from the corrections' dataset version."""
    base_steps: int
    """Transitions from the base versions' demos (those not in the corrections' version)."""
    corrected_rollouts: int
    """Demos of the corrections' version with intervention flags (policy rollouts)."""


def aggregate(
    studio: Studio, corrections_version_id: int, base_version_ids: list[int], ctx: JobContext | None = None
) -> Aggregate:
    """Read the demos of the corrections' version and of the base versions (each demo
    once, counted in `ctx`'s loading phase) into HG-DAgger's aggregate. Any policy
    rollout, in either, gives only the steps the person drove."""
    corrections = studio.datasets.demos_of(studio.datasets.version(corrections_version_id))
    base = []
    seen = {demo.id for demo in corrections}
    for version_id in base_version_ids:
        for demo in studio.datasets.demos_of(studio.datasets.version(version_id)):
            if demo.id not in seen:
                seen.add(demo.id)
                base.append(demo)
    if ctx is not None:
        ctx.phase(JobPhaseName.loading_demos, total=len(corrections) + len(base), unit="demos")
    trajectories: list[Any] = []
    steps = {"corrected": 0, "base": 0}
    rollouts = 0
    for index, (demo, part) in enumerate([(d, "corrected") for d in corrections] + [(d, "base") for d in base]):
        demonstration = studio.library.load(demo)
        if part == "corrected" and demonstration.intervention is not None:
            rollouts += 1
        segments = intervention_segments(demonstration)
        trajectories += segments
        steps[part] += sum(len(segment.acts) for segment in segments)
        if ctx is not None:
            ctx.advance(index + 1)
    return Aggregate(trajectories, steps["corrected"], steps["base"], rollouts)


def run_improve(job: Job, ctx: JobContext, studio: Studio, registry: PolicyRegistry) -> int:
    """Run an improve job: check it (`app.jobs.improve.plan_improve`, as the studio did
    before queuing it), aggregate, train, then register the policy with its lineage as a
    train job's; returns its id."""
    import torch

    from worker.algorithms import make_learner
    from worker.algorithms.base import Learner

    config = ImproveConfig.from_json(job.config)
    plan = plan_improve(studio, config)
    parent, train = plan.parent, plan.train
    assert parent.id is not None
    torch.set_num_threads(train.torch_threads)
    data = aggregate(studio, config.dataset_version_id, plan.base_version_ids, ctx)
    if not data.trajectories:
        raise ValueError(f"dataset version {config.dataset_version_id} and the base hold no step a person drove")
    if ctx.restore_checkpoint():
        ctx.log(f"fetched the job's checkpoint from {studio.storage.describe()}")
    base = ", ".join(str(v) for v in plan.base_version_ids) or "none"
    ctx.log(
        f"HG-DAgger aggregate: {data.corrected_steps} steps from dataset version {config.dataset_version_id} "
        f"({data.corrected_rollouts} corrected rollouts: the steps the person drove), {data.base_steps} from the "
        f"base (dataset versions {base})"
    )
    learner: Learner
    if config.method == "gail":
        from worker.algorithms.gail import GAILLearner

        weights, train = _parent_network(registry, parent.id, parent.algo, train, ctx)
        ctx.log(f"GAIL from policy {parent.id} ({parent.algo}) for {train.total_timesteps} steps (seed {train.seed})")
        learner = GAILLearner(train, ctx, data.trajectories, start_from=weights)
    else:
        ctx.log(f"BC from scratch for {train.bc.n_epochs} epochs (seed {train.seed})")
        learner = make_learner(train, ctx, data.trajectories)
    ctx.phase(JobPhaseName.training)
    learner.train()
    if config.method == "bc":
        _keep_the_parent_if_better(learner, registry, parent, train, ctx, data)
    lineage = PolicyLineage(
        parent_policy_id=parent.id,
        dataset_version_ids=[*plan.base_version_ids, config.dataset_version_id],
        method=config.method,
        corrected_steps=data.corrected_steps,
        base_steps=data.base_steps,
    )
    row: dict[str, Any] = {"parent_policy_id": parent.id, "lineage": lineage.model_dump()}
    if config.method == "bc":
        row["total_timesteps"] = 0  # BC steps no env: its budget is its epochs
    return register_policy(job, ctx, registry, learner, train, **row)


def _keep_the_parent_if_better(
    learner: Any, registry: PolicyRegistry, parent: Any, train: TrainConfig, ctx: JobContext, data: Aggregate
) -> None:
    """BC from scratch is not sure to beat the policy it corrects: on a few thousand
    transitions one seed can settle a hair short of the shot's size and time out every
    episode (docs/results.md, "Learning from corrections"). So the parent is a candidate,
    as it is for a GAIL fine-tune: both are scored on the selection episodes (never the
    evaluation's) and the job keeps the better, saying so in `metrics["selection"]`. The
    parent must frame (or complete) more to be kept: a tie goes to the retrained policy.
    Only a parent of the same network (a BC or GAIL policy of BC's shape) can stand in."""
    from worker.algorithms.selection import BestPolicySelection

    if train.selection.every is None or parent.algo not in ("bc", "gail"):
        return
    candidate = load_sb3_policy(registry, parent.id, parent.algo)
    shapes = {name: tuple(value.shape) for name, value in candidate.state_dict().items()}
    if shapes != {name: tuple(value.shape) for name, value in learner.policy.state_dict().items()}:
        ctx.log(f"policy {parent.id}'s network differs in shape from BC's: not a candidate")
        return
    ctx.phase(JobPhaseName.choosing)
    # Framed, then completed: no return tiebreak. The guard is against a retrained policy
    # that frames less; one that frames as much has learned from the corrections, so it
    # is kept (the retrained policy is considered first, and a tie keeps the first).
    selection = BestPolicySelection(train, keys=("framed_rate", "success_rate"))
    trained_steps = train.bc.n_epochs * (data.corrected_steps + data.base_steps)
    retrained = selection.consider(trained_steps, learner.policy)
    before = selection.consider(0, candidate)
    learner.selection_summary = selection.conclude(trained_steps, learner.policy)
    kept = learner.selection_summary["chosen_steps"] == 0
    ctx.log(
        f"selection: the parent framed {before['framed_rate']:.0%}, the retrained policy "
        f"{retrained['framed_rate']:.0%}: kept {'the parent' if kept else 'the retrained policy'}"
    )


def _parent_network(
    registry: PolicyRegistry, policy_id: int, algo: str, train: TrainConfig, ctx: JobContext
) -> tuple[dict[str, Any], TrainConfig]:
    """The parent's network weights, and `train` with the generator shaped as that network
    (its job's config said so already, unless the job is gone and the parent's shape is
    not the default)."""
    policy = load_sb3_policy(registry, policy_id, algo)
    arch = policy.net_arch
    if isinstance(arch, dict):  # SB3's {"pi": [...], "vf": [...]}: ours are the same for both
        if list(arch.get("pi", [])) != list(arch.get("vf", [])):
            raise ValueError(f"policy {policy_id}'s actor and critic differ in shape ({arch}); GAIL cannot continue it")
        arch = arch["pi"]
    shape = tuple(int(units) for units in arch)
    if shape != train.ppo.net_arch:
        ctx.log(f"the generator takes the parent's network shape {list(shape)}")
        train = replace(train, ppo=replace(train.ppo, net_arch=shape))
    return policy.state_dict(), train
