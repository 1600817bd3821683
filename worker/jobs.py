"""Running one job of each kind: train (then export, check and evaluate), eval, experiment.

A policy's artifacts are made in a scratch folder on this machine, then put in the
studio's storage (`PolicyRegistry.store_artifacts`); a checkpoint the storage holds
(a job resumed on another machine than the one that started it) is fetched first.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.jobs.config import DEMO_ALGOS, EvalConfig, TrainConfig
from app.library.policies import PolicyRegistry
from app.models import Job, JobKind, JobPhaseName
from app.studio import Studio
from worker.context import JobContext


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
    from worker.evaluation import evaluate, sb3_policy_callable
    from worker.export import (
        export_onnx,
        make_contract,
        parity_holds,
        parity_observations,
        parity_report,
        write_contract,
    )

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

    policy = registry.create(job_id=job.id, **config.policy_fields())
    assert policy.id is not None
    scratch = tempfile.TemporaryDirectory(prefix=f"dolly-policy-{policy.id}-")
    folder = Path(scratch.name)
    try:
        ctx.phase(JobPhaseName.exporting)
        model = learner.save(folder / "model.zip")
        onnx = export_onnx(learner.policy, folder / "policy.onnx")
        parity = parity_report(learner.policy, onnx, parity_observations(config.task))
        if not parity_holds(parity):
            raise RuntimeError(
                f"the ONNX export differs from SB3's predict by {parity['onnx_vs_sb3']:.2e} and from the exact "
                f"(float64) network by {parity['onnx_vs_exact']:.2e}: the export is wrong"
            )
        error = parity["onnx_vs_sb3"]
        contract = write_contract(make_contract(config.task, config.algo, policy.id, onnx), folder / "contract.json")
        ctx.log(
            f"exported: ONNX parity {error:.1e} with SB3's predict on 1000 observations "
            f"({parity['onnx_vs_exact']:.1e} from the float64 network, SB3 {parity['sb3_vs_exact']:.1e}); "
            f"evaluating on {config.eval.episodes} episodes"
        )
        ctx.phase(JobPhaseName.evaluating, total=config.eval.episodes, unit="episodes")
        metrics = evaluate(
            lambda: sb3_policy_callable(learner.policy), config.task, config.eval, progress=_counting_episodes(ctx)
        )
        metrics["onnx_parity_max_abs_error"] = error
        warm_start = getattr(learner, "warm_start_metrics", None)
        if warm_start is not None:
            metrics["warm_start"] = warm_start  # the ablation: BC's start alone, before GAIL
        if learner.selection_summary is not None:
            metrics["selection"] = learner.selection_summary  # which policy, and the last one's figures
        metrics["onnx_parity"] = parity
        artifacts = registry.store_artifacts(policy.id, {"model": model, "onnx": onnx, "contract": contract})
        registry.update(policy.id, metrics=metrics, artifacts=artifacts)
    except BaseException:
        registry.delete(policy.id)  # no half-made policy in the registry
        try:
            registry.delete_artifacts(policy.id)
        except Exception as cleanup:  # an unreachable store must not hide why the job failed
            ctx.log(f"could not remove the artifacts of policy {policy.id}: {cleanup}", "warning")
        raise
    finally:
        scratch.cleanup()
    overall = metrics["overall"]
    ctx.log(
        f"policy {policy.id}: framed {overall['framed_rate']:.0%}, completed {overall['success_rate']:.0%}, "
        f"return {overall['mean_return']:.2f}"
    )
    return policy.id


def run_eval(job: Job, ctx: JobContext, registry: PolicyRegistry) -> dict[str, Any]:
    """Evaluate a registered policy (its metrics are refreshed) or the scripted expert."""
    from worker.evaluation import evaluate, sb3_policy_callable

    config = job.config
    eval_config = EvalConfig(**config.get("eval", {}))
    ctx.phase(JobPhaseName.evaluating, total=eval_config.episodes, unit="episodes")
    if config.get("policy_id") is not None:
        policy_row = registry.get(int(config["policy_id"]))
        sb3 = load_sb3_policy(registry, policy_row.id, policy_row.algo)  # type: ignore[arg-type]
        metrics = evaluate(
            lambda: sb3_policy_callable(sb3),
            policy_row.task,
            eval_config,
            dynamics=config.get("dynamics", "kinematic"),
            progress=_counting_episodes(ctx),
        )
        registry.update(policy_row.id, metrics={**policy_row.metrics, **metrics})  # type: ignore[arg-type]
        return metrics
    from robot.expert import ScriptedExpert

    task, operator = config["task"], config.get("operator", "steady")
    seeds = iter(range(10**6))
    metrics = evaluate(
        lambda: ScriptedExpert(task, operator, seed=next(seeds)),
        task,
        eval_config,
        dynamics=config.get("dynamics", "kinematic"),
        progress=_counting_episodes(ctx),
    )
    if ctx.queue is not None:
        ctx.queue.set_artifacts(ctx.job_id, metrics=metrics)
    return metrics


def _counting_episodes(ctx: JobContext) -> Callable[[int, int], None]:
    """An evaluation's progress callback: counts the episodes done in the job's evaluating
    phase, and ends the evaluation after the episodes under way when the job is cancelled
    or its worker is stopping (100 episodes one by one on bullet take minutes)."""

    def progress(done: int, total: int) -> None:
        ctx.advance(done)
        ctx.raise_if_cancelled()

    return progress


def load_sb3_policy(registry: PolicyRegistry, policy_id: int, algo: str) -> Any:
    """A registered policy's SB3 policy, from its stored model file (evaluations of it)."""
    from stable_baselines3 import PPO, TD3
    from stable_baselines3.common.policies import ActorCriticPolicy

    with registry.materialise_artifact(policy_id, "model") as path:  # SB3 loads from a path
        if algo == "bc":
            import torch

            # A policy file (BC's) is a torch pickle of the policy's constructor arguments,
            # which torch's weights-only loading (its default since 2.6) refuses unless
            # their types are allowed: these are exactly the ones BC's file holds.
            with torch.serialization.safe_globals(_policy_file_globals()):
                return ActorCriticPolicy.load(str(path), device="cpu")
        return (TD3 if algo == "td3" else PPO).load(str(path), device="cpu").policy


def _policy_file_globals() -> list[Any]:
    import importlib

    import gymnasium
    import numpy as np
    import torch
    from stable_baselines3.common.policies import BasePolicy
    from stable_baselines3.common.torch_layers import FlattenExtractor

    dtypes = [type(np.dtype(kind)) for kind in (np.bool_, np.float32, np.float64, np.int64)]
    return [
        importlib.import_module("numpy._core.multiarray")._reconstruct,  # how numpy 2 pickles arrays
        np.ndarray,
        np.dtype,
        *dtypes,
        getattr,  # the pickled bound method of the learning-rate schedule
        BasePolicy,
        FlattenExtractor,
        torch.nn.Tanh,
        torch.optim.Adam,
        gymnasium.spaces.Box,
    ]


def run_job(job: Job, ctx: JobContext, studio: Studio, registry: PolicyRegistry) -> dict[str, Any]:
    """Run a `train` or `eval` job; returns what the queue records on success: `policy_id`
    and/or artifact entries. An `experiment` job runs workers of its own, so it is
    `worker.experiments.run_any_job`'s (the worker command runs that)."""
    if job.kind == JobKind.train.value:
        return {"policy_id": run_train(job, ctx, studio, registry)}
    if job.kind == JobKind.eval.value:
        run_eval(job, ctx, registry)
        return {}
    raise ValueError(f"unknown job kind {job.kind!r}")
