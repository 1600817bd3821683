"""A trained policy and the registry: registering one (export to ONNX, check the export,
evaluate, store the artifacts) and loading one's SB3 policy back.

Train and improve jobs end the same way (`register_policy`); evaluations and fine-tunes
load a registered policy (`load_sb3_policy`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.jobs.train import TrainConfig
from app.library.policies import PolicyRegistry
from app.models import Job
from worker.context import JobContext, JobPhaseName

if TYPE_CHECKING:  # the learners import torch: only once a job runs
    from worker.algorithms.base import Learner


def register_policy(
    job: Job, ctx: JobContext, registry: PolicyRegistry, learner: Learner, config: TrainConfig, **row: Any
) -> int:
    """Register the learner's trained policy: a registry row (`config.policy_fields()`, then
    `row`'s fields over them), the SB3 zip, the ONNX export checked against it, the contract,
    and the evaluation of `config.eval` (the job's `exporting` and `evaluating` phases).
    Returns the policy's id; on any failure nothing of the policy is left."""
    from worker.evaluation import evaluate, sb3_policy_callable
    from worker.export import (
        export_onnx,
        make_contract,
        parity_holds,
        parity_observations,
        parity_report,
        write_contract,
    )

    policy = registry.create(**{"job_id": job.id, **config.policy_fields(), **row})
    assert policy.id is not None
    scratch = tempfile.TemporaryDirectory(prefix=f"dolly-policy-{policy.id}-")
    folder = Path(scratch.name)
    try:
        ctx.phase(JobPhaseName.exporting)
        model = learner.save(folder / "model.zip")
        onnx = export_onnx(learner.policy, folder / "policy.onnx")
        parity = parity_report(learner.policy, onnx, parity_observations(config.task, shot=config.shot))
        if not parity_holds(parity):
            raise RuntimeError(
                f"the ONNX export differs from SB3's predict by {parity['onnx_vs_sb3']:.2e} and from the exact "
                f"(float64) network by {parity['onnx_vs_exact']:.2e}: the export is wrong"
            )
        error = parity["onnx_vs_sb3"]
        contract = write_contract(
            make_contract(config.task, config.algo, policy.id, onnx, shot=config.shot), folder / "contract.json"
        )
        ctx.log(
            f"exported: ONNX parity {error:.1e} with SB3's predict on 1000 observations "
            f"({parity['onnx_vs_exact']:.1e} from the float64 network, SB3 {parity['sb3_vs_exact']:.1e}); "
            f"evaluating on {config.eval.episodes} episodes"
        )
        ctx.phase(JobPhaseName.evaluating, total=config.eval.episodes, unit="episodes")
        metrics = evaluate(
            lambda: sb3_policy_callable(learner.policy),
            config.task,
            config.eval,
            progress=counting_episodes(ctx),
            task_config=config.task_config,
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


def counting_episodes(ctx: JobContext) -> Callable[[int, int], None]:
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
