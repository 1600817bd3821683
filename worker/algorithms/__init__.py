"""The learners, one module each, built by name (`make_learner`)."""

from __future__ import annotations

from typing import Any

from app.jobs.train import TrainConfig
from worker.algorithms.base import Learner
from worker.context import JobContext


def make_learner(config: TrainConfig, ctx: JobContext, demonstrations: list[Any] | None = None) -> Learner:
    """The learner of `config.algo`; imports only that algorithm's stack."""
    if config.algo == "ppo":
        from worker.algorithms.ppo import PPOLearner

        return PPOLearner(config, ctx, demonstrations)
    if config.algo == "td3":
        from worker.algorithms.td3 import TD3Learner

        return TD3Learner(config, ctx, demonstrations)
    if config.algo == "bc":
        from worker.algorithms.bc import BCLearner

        return BCLearner(config, ctx, demonstrations)
    if config.algo == "gail":
        from worker.algorithms.gail import GAILLearner

        return GAILLearner(config, ctx, demonstrations)
    raise ValueError(f"unknown algo {config.algo!r}")


__all__ = ["Learner", "make_learner"]
