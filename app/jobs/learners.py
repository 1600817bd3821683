"""The learners' hyperparameters (PPO, GAIL's discriminator, BC, TD3): frozen dataclasses,
one docstring per field, the parts of a train job's config that an improve job (BC's, and
a GAIL fine-tune's) and an experiment's runs reuse.

Defaults follow the paper where it gives them (GAIL learning rate 1e-4, batch 64) and
measurements on this machine elsewhere (docs/training.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from pydantic import Field

from app.jobs.fields import (
    MAX_TIMESTEPS,
    STRICT,
    BufferSize,
    Coefficient,
    Count,
    Fraction,
    LearningRate,
    NetArch,
    one_of,
)

ROLLOUT_TRANSITIONS = 2048
"""Transitions per PPO update when `ppo.n_steps` is None (the paper's 8 envs x 256)."""


@dataclass(frozen=True)
class PPOConfig:
    """The PPO learner: the baseline on the handcrafted reward, and GAIL's generator."""

    __pydantic_config__ = STRICT

    learning_rate: LearningRate = 1e-4
    """The paper's (for GAIL; the PPO baseline uses the same, as the paper compares them)."""
    n_steps: Count | None = None
    """Steps per env per rollout. None: a rollout of 2,048 transitions per update whatever
    the envs (2048 / n_envs steps each: 256 on the default 8 envs, 32 on 64)."""
    batch_size: Count = 64
    """The paper's minibatch size."""
    n_epochs: Count = 5
    gamma: Fraction = 0.99
    gae_lambda: Fraction = 0.95
    clip_range: Coefficient = 0.2
    ent_coef: Coefficient = 0.0
    vf_coef: Coefficient = 0.5
    max_grad_norm: Coefficient = 0.5
    target_kl: Annotated[float, Field(gt=0, le=100, allow_inf_nan=False)] | None = None
    """Stop a round's epochs early once the policy's KL from the rollout's passes 1.5x
    this (SB3's `target_kl`); None: every epoch runs."""
    net_arch: NetArch = (64, 64)
    """Hidden layers of the policy and value networks."""


def rollout_steps(ppo: PPOConfig, num_envs: int) -> int:
    """Steps per env per rollout: `ppo.n_steps`, or a share of ROLLOUT_TRANSITIONS."""
    return ppo.n_steps if ppo.n_steps is not None else max(1, ROLLOUT_TRANSITIONS // num_envs)


@dataclass(frozen=True)
class GAILConfig:
    """The discriminator side of GAIL (imitation's `GAIL` with a `BasicRewardNet`), and
    what the generator trains on. The defaults are the measured ones of docs/training.md
    ("GAIL's defaults"): every one of them is needed for Full control on every seed."""

    __pydantic_config__ = STRICT

    demo_batch_size: Count = 512
    """Expert transitions per discriminator update."""
    n_disc_updates_per_round: Count = 16
    """Discriminator updates after each round of 2,048 generator steps. With 4 (and the
    paper's 1e-4) it stayed near chance for 100k steps, and its noise wrecked a warm start."""
    gen_replay_buffer_capacity: BufferSize = 4096
    """Generator transitions the discriminator samples from (two rounds' worth)."""
    disc_learning_rate: LearningRate = 1e-3
    """Adam's default (imitation's too); the paper's 1e-4 is the generator's."""
    reward_net_arch: NetArch = (32, 32)
    disc_inputs: Annotated[str, one_of("obs_action", "obs", "scene")] = "obs_action"
    """What the discriminator sees: "obs_action" (imitation's default), "obs" (no action) or
    "scene" (the observation without the previous action, no action). See
    worker.algorithms.discriminator."""
    generator_reward: Annotated[str, one_of("logit", "softplus")] = "logit"
    """What the generator is paid: "logit" (log D - log(1 - D)) or "softplus" (imitation's
    -log(1 - D)). See worker.algorithms.gail.LogitRewardGAIL."""
    episode_ends: Annotated[str, one_of("truncate", "truncate_success", "terminate")] = "truncate_success"
    """How an episode's end reaches the generator: "truncate" (every end; PPO bootstraps the
    final state's value), "truncate_success" (only a completed shot) or "terminate"
    (imitation's usual). See worker.algorithms.horizon."""
    failures: Annotated[str, one_of("as_ended", "absorbing")] = "absorbing"
    """What a failed shot costs the generator: "as_ended" (what `episode_ends` makes of
    it) or "absorbing" (its last reward, at most 0, for ever after:
    worker.algorithms.horizon.FailureIsAbsorbingVec). Absorbing needs failures to end as
    terminations (`episode_ends` "truncate_success" or "terminate")."""
    bc_warm_start_epochs: Annotated[int, Field(ge=0, le=100_000)] = 10
    """Epochs of BC on the demos into the generator's policy before GAIL starts (0: none);
    the job also evaluates the warm start alone (`metrics["warm_start"]`, the ablation)."""
    actuator_offset: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.05
    """Each generator episode's actions get a constant offset drawn in [-this, this] per
    channel (worker.algorithms.perturbation), so the policy learns to correct drift; 0:
    none. The evaluation is never perturbed."""

    def __post_init__(self) -> None:
        if self.failures == "absorbing" and self.episode_ends == "truncate":
            raise ValueError(
                'gail.failures "absorbing" needs failures to end as terminations: set gail.episode_ends to '
                '"truncate_success" or "terminate", or gail.failures to "as_ended"'
            )


@dataclass(frozen=True)
class BCConfig:
    __pydantic_config__ = STRICT

    n_epochs: Count = 30
    """Passes over the demos. BC's progress counts epochs, not env steps."""
    batch_size: Count = 64
    learning_rate: LearningRate = 1e-3
    ent_weight: Coefficient = 1e-3
    l2_weight: Coefficient = 0.0
    net_arch: NetArch = (64, 64)


@dataclass(frozen=True)
class TD3Config:
    """TD3 on the handcrafted reward: the predecessor paper's method."""

    __pydantic_config__ = STRICT

    learning_rate: LearningRate = 1e-3
    buffer_size: BufferSize = 200_000
    learning_starts: Annotated[int, Field(ge=0, le=MAX_TIMESTEPS)] = 5_000
    batch_size: Count = 256
    tau: Fraction = 0.005
    gamma: Fraction = 0.99
    train_freq: Count = 4
    """Env steps per env between gradient updates."""
    gradient_steps: Annotated[int, Field(ge=-1, le=1_000_000)] = -1
    """Updates after each collection: -1 is one per env step collected (SB3's ratio); a
    positive number caps them, trading sample efficiency for wall time (TD3's updates,
    not the env, are its cost on a CPU: see docs/benchmarks.md)."""
    action_noise_std: Coefficient = 0.2
    net_arch: NetArch = (256, 256)
