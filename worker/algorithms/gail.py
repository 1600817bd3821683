"""GAIL, the method: imitation's `GAIL` with a PPO generator and a `BasicRewardNet` with
`RunningNorm`, composed as imitation's own examples do.

The generator trains on the discriminator's reward only. The handcrafted reward still
flows underneath (each env is wrapped in a Monitor), so the learning curve reports it,
but it never reaches the learner. Around imitation's loop, the defaults add
(docs/training.md, "GAIL's defaults"): a BC warm start, evaluated alone as the ablation;
failed shots as absorbing states (worker.algorithms.horizon); and actuator offsets in
the generator's episodes (worker.algorithms.perturbation).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from imitation.algorithms.adversarial.gail import GAIL
from imitation.data import rollout
from imitation.data.types import TransitionMapping
from imitation.rewards.reward_nets import RewardNet
from imitation.util import logger as imitation_logger
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.policies import BasePolicy

from app.jobs.train import TrainConfig
from worker.algorithms.base import Learner
from worker.algorithms.bc import make_bc
from worker.algorithms.common import ProgressCallback, make_venv, read_state
from worker.algorithms.discriminator import DiscriminatorLogit, make_discriminator
from worker.algorithms.horizon import FailureIsAbsorbingVec
from worker.algorithms.perturbation import ActuatorOffsetVec
from worker.algorithms.ppo import make_ppo
from worker.algorithms.selection import BestPolicySelection
from worker.context import JobContext, JobPhaseName

DISC_STATS = ("disc_loss", "disc_acc", "disc_acc_expert", "disc_acc_gen", "disc_entropy")


class LogitRewardGAIL(GAIL):
    """GAIL whose generator is paid the discriminator's logit, log D - log(1 - D).

    imitation pays -log(1 - D), which is never negative: a step the discriminator sees
    through costs nothing, so lingering near the mark (which demos never do) is free, and
    every extra step of a shot is a gain. The logit is negative where the learner looks
    unlike the demos, so dawdling costs. With every episode end a truncation
    (worker.algorithms.horizon) this learned the shot stably where the others did not
    (docs/training.md). The discriminator is trained exactly as imitation's:
    `reward_train` only changes what the generator is paid.
    """

    def __init__(self, *, reward_net: RewardNet, **kwargs: Any) -> None:
        self._logit_reward = DiscriminatorLogit(reward_net)
        super().__init__(reward_net=reward_net, **kwargs)

    @property
    def reward_train(self) -> RewardNet:
        return self._logit_reward

    @property
    def reward_test(self) -> RewardNet:
        return self._logit_reward


class ShuffledDemoBatches:
    """The demos' transitions in shuffled batches of `batch_size`, one pass per iteration
    (what imitation's torch DataLoader gives, with drop_last), sliced from arrays.

    imitation collates a DataLoader batch transition by transition (a dict per sample):
    8 ms a batch of 512, a tenth of GAIL's time once the env costs next to nothing.
    """

    def __init__(self, demonstrations: list[Any], batch_size: int, seed: int) -> None:
        transitions = rollout.flatten_trajectories(demonstrations)
        if len(transitions) < batch_size:
            raise ValueError(f"the demos have {len(transitions)} transitions, fewer than a batch of {batch_size}")
        self.arrays = {
            "obs": np.asarray(transitions.obs, dtype=np.float32),
            "acts": np.asarray(transitions.acts, dtype=np.float32),
            "next_obs": np.asarray(transitions.next_obs, dtype=np.float32),
            "dones": np.asarray(transitions.dones, dtype=bool),
        }
        self.batch_size = batch_size
        self.rng = np.random.default_rng(seed)

    def __iter__(self) -> Iterator[TransitionMapping]:
        order = self.rng.permutation(len(self.arrays["obs"]))
        for first in range(0, len(order) - self.batch_size + 1, self.batch_size):
            pick = order[first : first + self.batch_size]
            arrays = self.arrays
            yield TransitionMapping(
                obs=arrays["obs"][pick],
                acts=arrays["acts"][pick],
                next_obs=arrays["next_obs"][pick],
                dones=arrays["dones"][pick],
            )


class GAILLearner(Learner):
    algo = "gail"
    gen_algo: PPO
    selection: BestPolicySelection
    warm_start_metrics: dict[str, float] | None = None
    """The evaluation of the BC warm start alone (its headline figures), when there is one."""

    def __init__(
        self,
        config: TrainConfig,
        ctx: JobContext,
        demonstrations: list[Any] | None = None,
        start_from: dict[str, torch.Tensor] | None = None,
    ) -> None:
        super().__init__(config, ctx, demonstrations)
        self.start_from = start_from
        """A trained policy's weights (an `ActorCriticPolicy`'s state dict, of the shape
        `config.ppo.net_arch` makes) for the generator to start from instead of a fresh
        network or a warm start: an improve job's fine-tune of its parent."""

    def train(self) -> None:
        config, ctx, settings = self.config, self.ctx, self.config.gail
        torch.manual_seed(config.seed)
        # How a shot's end reaches the generator (worker.algorithms.horizon): a completed
        # shot as a truncation, else GAIL's positive reward pays it never to finish it.
        venv = make_venv(config, config.seed, shot_ends=settings.episode_ends)
        if settings.actuator_offset > 0:
            venv = ActuatorOffsetVec(venv, settings.actuator_offset, seed=config.seed)
        state = read_state(ctx.checkpoint_dir)
        self.warm_start_metrics = state.get("warm_start")
        self.selection = BestPolicySelection(config)
        self.selection.restore(ctx.checkpoint_dir, state.get("selection", {}))
        if state:
            self.gen_algo = PPO.load(str(ctx.checkpoint_dir / "generator.zip"), env=venv, device="cpu")
            ctx.log(f"resumed from the checkpoint at {self.gen_algo.num_timesteps} steps")
        else:
            self.gen_algo = make_ppo(venv, config.ppo, config.seed)
            if self.start_from is not None:
                self.gen_algo.policy.load_state_dict(self.start_from)
                ctx.log("the generator starts from the trained policy's network")
            elif settings.bc_warm_start_epochs > 0:
                self._warm_start()
        self.reward_net = make_discriminator(
            venv.observation_space, venv.action_space, config.task, settings.disc_inputs, settings.reward_net_arch
        )
        if state:
            self.reward_net.load_state_dict(torch.load(ctx.checkpoint_dir / "reward_net.pt", weights_only=True))
        trainer_class = LogitRewardGAIL if settings.generator_reward == "logit" else GAIL
        trainer = trainer_class(
            demonstrations=ShuffledDemoBatches(self.demonstrations, settings.demo_batch_size, config.seed),
            demo_batch_size=settings.demo_batch_size,
            gen_replay_buffer_capacity=settings.gen_replay_buffer_capacity,
            n_disc_updates_per_round=settings.n_disc_updates_per_round,
            venv=venv,
            gen_algo=self.gen_algo,
            reward_net=self.reward_net,
            disc_opt_kwargs={"lr": settings.disc_learning_rate, "fused": True},
            allow_variable_horizon=True,  # shots end when the framing is reached (or lost)
            custom_logger=imitation_logger.configure(str(ctx.workdir / "imitation"), format_strs=[]),
        )
        if settings.failures == "absorbing":
            trainer.venv_train = FailureIsAbsorbingVec(trainer.venv_train, config.ppo.gamma)
            self.gen_algo.set_env(trainer.venv_train)
        if self.start_from is not None and not state and self.selection.enabled:
            # The policy it starts from is a candidate too: a fine-tune that only loses the
            # shot (a fresh discriminator and critic can, early on) ends with what it began with.
            point = self.selection.consider(0, self.gen_algo.policy)
            ctx.log(f"selection at the start: framed {point['framed_rate']:.0%}, return {point['mean_return']:.2f}")
        disc: dict[str, float] = {}
        progress = ProgressCallback(
            ctx, config, config.total_timesteps, extra_values=lambda: dict(disc), selection=self.selection
        )
        trainer.gen_callback = CallbackList([c for c in (trainer.gen_callback, progress) if c is not None])  # type: ignore[assignment]
        round_steps = trainer.gen_train_timesteps
        last_checkpoint = self.gen_algo.num_timesteps
        while self.gen_algo.num_timesteps + round_steps <= config.total_timesteps:
            trainer.train_gen(round_steps)
            ctx.raise_if_cancelled()
            for _ in range(settings.n_disc_updates_per_round):
                stats = trainer.train_disc()
            disc.update({name: float(stats[name]) for name in DISC_STATS if name in stats})
            if self.gen_algo.num_timesteps - last_checkpoint >= config.checkpoint_every:
                last_checkpoint = self.gen_algo.num_timesteps
                self._checkpoint()
        progress.report()
        venv.close()
        ctx.raise_if_cancelled()
        if self.selection.enabled:
            ctx.phase(JobPhaseName.choosing)
        self.selection_summary = self.selection.finish(self.gen_algo.num_timesteps, self.gen_algo.policy)

    def _warm_start(self) -> None:
        """BC on the demos into the generator's policy, then the ablation: the evaluation of
        the warm-started policy alone, before any GAIL step (what GAIL must improve on)."""
        from worker.evaluation import evaluate, headline, sb3_policy_callable

        config, epochs = self.config, self.config.gail.bc_warm_start_epochs
        self.ctx.phase(JobPhaseName.warm_start)
        self.ctx.log(f"warm start: {epochs} epochs of BC on the demos")
        warm = make_bc(self.gen_algo.policy, self.demonstrations, config.bc, config.seed, self.ctx.workdir / "bc")
        warm.train(n_epochs=epochs, progress_bar=False, log_interval=10**9)
        metrics = evaluate(
            lambda: sb3_policy_callable(self.gen_algo.policy), config.task, config.eval, task_config=config.task_config
        )
        self.warm_start_metrics = {"epochs": epochs, **headline(metrics["overall"])}
        self.ctx.log(
            f"the warm start alone: framed {self.warm_start_metrics['framed_rate']:.0%}, "
            f"completed {self.warm_start_metrics['success_rate']:.0%}, "
            f"return {self.warm_start_metrics['mean_return']:.2f}"
        )
        self.ctx.phase(JobPhaseName.training)

    def _checkpoint(self) -> None:
        folder = self.ctx.checkpoint_dir
        self._save_zip_atomically(self.gen_algo, folder / "generator.zip")
        tmp = folder / "reward_net.partial.pt"
        torch.save(self.reward_net.state_dict(), tmp)
        tmp.replace(folder / "reward_net.pt")
        state: dict[str, Any] = {
            "timesteps": self.gen_algo.num_timesteps,
            "selection": self.selection.save(folder),
        }
        if self.warm_start_metrics is not None:
            state["warm_start"] = self.warm_start_metrics  # a resumed job still reports it
        self.ctx.commit_checkpoint(state)

    @property
    def policy(self) -> BasePolicy:
        return self.gen_algo.policy

    def save(self, path: Path) -> Path:
        self._save_zip_atomically(self.gen_algo, path)
        return path
