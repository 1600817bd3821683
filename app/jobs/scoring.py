"""How a policy is scored: the evaluation every kind of job ends with (`EvalConfig`: an
eval job's, a train job's, an improve job's) and the choice of the best policy a run
passes through (`SelectionConfig`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pydantic import Field

from app.jobs.fields import STRICT, Seed, Steps


@dataclass(frozen=True)
class EvalConfig:
    __pydantic_config__ = STRICT

    episodes: Annotated[int, Field(ge=1, le=100_000)] = 100
    """Evaluation episodes: 20 each from left, centre and right, the rest from random starts."""
    per_canonical_start: Annotated[int, Field(ge=0, le=100_000)] = 20
    seed: Seed = 10_000
    """Evaluation episodes use their own seeds, never the training's."""


@dataclass(frozen=True)
class SelectionConfig:
    """Which of the policies a run passes through it ends with (worker.algorithms.selection):
    every `every` steps the policy is scored on episodes of its own, and the best is kept.
    GAIL, PPO and TD3 alike; BC, which steps no env, ends with its last epoch."""

    __pydantic_config__ = STRICT

    every: Steps | None = 50_000
    """Steps between scorings (the last policy is always scored); None: the run ends with
    its last policy. 50k: about a second of evaluation per 50k steps, 2% of GAIL's time."""
    episodes: Annotated[int, Field(ge=5, le=10_000)] = 50
    """Selection episodes, in the evaluation's mix: a fifth each from left, centre and
    right, the rest from random starts."""
    seed: Seed = 20_000
    """Their seeds start here: not the evaluation's (`eval.seed`), so the reported
    evaluation is of shots the choice never saw."""
