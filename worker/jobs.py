"""Running one job of each kind: train (then export, check and evaluate), eval, improve
(`worker.improve`); an experiment is `worker.experiments`'.

A policy's artifacts are made in a scratch folder on this machine, then put in the
studio's storage (`worker.policies.register_policy`); a checkpoint the storage holds
(a job resumed on another machine than the one that started it) is fetched first.
"""

from __future__ import annotations

from typing import Any

from app.jobs.fields import DEMO_ALGOS
from app.jobs.scoring import EvalConfig
from app.jobs.train import TrainConfig
from app.library.policies import PolicyRegistry
from app.models import Job, JobKind
from app.studio import Studio
from worker.context import JobContext, JobPhaseName
from worker.policies import counting_episodes, load_sb3_policy, register_policy

__all__ = ["load_demonstrations", "load_sb3_policy", "run_eval", "run_job", "run_train"]


def load_demonstrations(studio: Studio, config: TrainConfig, ctx: JobContext | None = None) -> list[Any]:
    """The dataset version's demos as imitation trajectories, checked against the task
    (counted in `ctx`'s loading phase)."""
    assert config.dataset_version is not None
    version = studio.datasets.version(config.dataset_version)
    demos = studio.datasets.demos_of(version)
    wrong = sorted(d.id for d in demos if d.task != config.task and d.id is not None)
    if wrong:
        raise ValueError(
            f"dataset version {version.id} holds demos of another task ({wrong}); the job is {config.task}"
        )
    if ctx is not None:
        ctx.phase(JobPhaseName.loading_demos, total=len(demos), unit="demos")
    trajectories = []
    for demo in demos:
        trajectories.append(studio.library.load(demo).to_imitation())
        if ctx is not None:
            ctx.advance(len(trajectories))
    return trajectories


def run_train(job: Job, ctx: JobContext, studio: Studio, registry: PolicyRegistry) -> int:
    """Train, register the policy with its artifacts and evaluation; returns its id."""
    import torch

    from worker.algorithms import make_learner

    config = TrainConfig.from_json(job.config)
    torch.set_num_threads(config.torch_threads)
    demos = load_demonstrations(studio, config, ctx) if config.algo in DEMO_ALGOS else None
    if ctx.restore_checkpoint():
        ctx.log(f"fetched the job's checkpoint from {studio.storage.describe()}")
    if demos is not None:
        ctx.log(f"{len(demos)} demonstrations from dataset version {config.dataset_version}")
    ctx.log(f"training {config.algo} on the {config.task} task for {config.total_timesteps} steps (seed {config.seed})")
    learner = make_learner(config, ctx, demos)
    ctx.phase(JobPhaseName.training)
    learner.train()
    return register_policy(job, ctx, registry, learner, config)


def run_eval(job: Job, ctx: JobContext, registry: PolicyRegistry) -> dict[str, Any]:
    """Evaluate a registered policy (its metrics are refreshed) or the scripted expert."""
    from worker.evaluation import evaluate, sb3_policy_callable

    config = job.config
    eval_config = EvalConfig(**config.get("eval", {}))
    ctx.phase(JobPhaseName.evaluating, total=eval_config.episodes, unit="episodes")
    if config.get("policy_id") is not None:
        policy_row = registry.get(int(config["policy_id"]))
        sb3 = load_sb3_policy(registry, policy_row.id, policy_row.algo)  # type: ignore[arg-type]
        from robot.shots import shot_config

        metrics = evaluate(
            lambda: sb3_policy_callable(sb3),
            policy_row.task,
            eval_config,
            dynamics=config.get("dynamics", "kinematic"),
            progress=counting_episodes(ctx),
            task_config=shot_config(policy_row.shot),
        )
        registry.update(policy_row.id, metrics={**policy_row.metrics, **metrics})  # type: ignore[arg-type]
        return metrics
    from robot.expert import ScriptedExpert
    from robot.shots import shot_config

    task, operator, shot = config["task"], config.get("operator", "steady"), config.get("shot", "dolly_in")
    seeds = iter(range(10**6))
    metrics = evaluate(
        lambda: ScriptedExpert(task, operator, seed=next(seeds), shot=shot),
        task,
        eval_config,
        dynamics=config.get("dynamics", "kinematic"),
        progress=counting_episodes(ctx),
        task_config=shot_config(shot),
    )
    if ctx.queue is not None:
        ctx.queue.set_artifacts(ctx.job_id, metrics=metrics)
    return metrics


def run_job(job: Job, ctx: JobContext, studio: Studio, registry: PolicyRegistry) -> dict[str, Any]:
    """Run a `train`, `improve` or `eval` job; returns what the queue records on success:
    `policy_id` and/or artifact entries. An `experiment` job runs workers of its own, so it
    is `worker.experiments.run_any_job`'s (the worker command runs that)."""
    if job.kind == JobKind.train.value:
        return {"policy_id": run_train(job, ctx, studio, registry)}
    if job.kind == JobKind.improve.value:
        from worker.improve import run_improve  # HG-DAgger's aggregation: only when one runs

        return {"policy_id": run_improve(job, ctx, studio, registry)}
    if job.kind == JobKind.eval.value:
        run_eval(job, ctx, registry)
        return {}
    raise ValueError(f"unknown job kind {job.kind!r}")
