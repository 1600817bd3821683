"""GAIL, the method: imitation's `GAIL` with a PPO generator and a `BasicRewardNet` with
`RunningNorm`, composed as imitation's own examples do.

The generator trains on the discriminator's reward only. The handcrafted reward still
flows underneath (each env is wrapped in a Monitor), so the learning curve reports it,
but it never reaches the learner.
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
from imitation.rewards.reward_nets import BasicRewardNet, RewardNet
from imitation.util import logger as imitation_logger
from imitation.util.networks import RunningNorm
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.policies import BasePolicy

from worker.algorithms.base import Learner
from worker.algorithms.bc import make_bc
from worker.algorithms.common import ProgressCallback, make_venv, read_state
from worker.algorithms.ppo import make_ppo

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

    def __init__(self, *, reward_net: BasicRewardNet, **kwargs: Any) -> None:
        self._logit_reward = DiscriminatorLogit(reward_net)
        super().__init__(reward_net=reward_net, **kwargs)

    @property
    def reward_train(self) -> RewardNet:
        return self._logit_reward

    @property
    def reward_test(self) -> RewardNet:
        return self._logit_reward


class DiscriminatorLogit(RewardNet):
    """The discriminator's logit as the generator's reward, computed lean.

    The vectorised env asks for rewards every step (8 transitions at a time), and
    imitation's generic `predict` (SB3 preprocessing, switching every submodule to eval
    and back) cost about as much as the rest of GAIL's additions together. This does the
    same sums: the discriminator in eval mode (its running normalisers frozen), no
    gradients, float32 in and out.
    """

    def __init__(self, base: BasicRewardNet) -> None:
        super().__init__(base.observation_space, base.action_space, normalize_images=base.normalize_images)
        self.base = base

    def forward(
        self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        return self.base(state, action, next_state, done)

    def predict_processed(self, state: Any, action: Any, next_state: Any, done: Any, **kwargs: Any) -> Any:
        was_training = self.base.training
        if was_training:
            self.base.eval()
        try:
            with torch.no_grad():
                logits = self.base(
                    torch.as_tensor(state, dtype=torch.float32),
                    torch.as_tensor(action, dtype=torch.float32),
                    torch.as_tensor(next_state, dtype=torch.float32),
                    torch.as_tensor(done, dtype=torch.float32),
                )
        finally:
            if was_training:
                self.base.train()
        return logits.numpy().reshape(-1)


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

    def train(self) -> None:
        config, ctx, settings = self.config, self.ctx, self.config.gail
        torch.manual_seed(config.seed)
        # A completed shot is a truncation for the generator (worker.algorithms.horizon):
        # otherwise GAIL's positive reward pays it to never finish the shot.
        venv = make_venv(config, config.seed, shot_ends=settings.episode_ends)
        state = read_state(ctx.checkpoint_dir)
        if state:
            self.gen_algo = PPO.load(str(ctx.checkpoint_dir / "generator.zip"), env=venv, device="cpu")
            ctx.log(f"resumed from the checkpoint at {self.gen_algo.num_timesteps} steps")
        else:
            self.gen_algo = make_ppo(venv, config.ppo, config.seed)
            if settings.bc_warm_start_epochs > 0:
                ctx.log(f"warm start: {settings.bc_warm_start_epochs} epochs of BC on the demos")
                warm = make_bc(self.gen_algo.policy, self.demonstrations, config.bc, config.seed)
                warm.train(n_epochs=settings.bc_warm_start_epochs, progress_bar=False, log_interval=10**9)
        self.reward_net = BasicRewardNet(
            observation_space=venv.observation_space,
            action_space=venv.action_space,
            normalize_input_layer=RunningNorm,
            hid_sizes=settings.reward_net_arch,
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
        disc: dict[str, float] = {}
        progress = ProgressCallback(ctx, config, config.total_timesteps, extra_values=lambda: dict(disc))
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

    def _checkpoint(self) -> None:
        folder = self.ctx.checkpoint_dir
        self._save_zip_atomically(self.gen_algo, folder / "generator.zip")
        tmp = folder / "reward_net.partial.pt"
        torch.save(self.reward_net.state_dict(), tmp)
        tmp.replace(folder / "reward_net.pt")
        self.ctx.commit_checkpoint({"timesteps": self.gen_algo.num_timesteps})

    @property
    def policy(self) -> BasePolicy:
        return self.gen_algo.policy

    def save(self, path: Path) -> Path:
        self._save_zip_atomically(self.gen_algo, path)
        return path
