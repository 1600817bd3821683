"""TD3 on the handcrafted reward: the predecessor paper's method (Lorimer et al., IROS 2024)."""

from __future__ import annotations

import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnv

from worker.algorithms.base import SB3Learner


class TD3Learner(SB3Learner):
    algo = "td3"

    def _make(self, venv: VecEnv) -> TD3:
        config, td3 = self.config, self.config.td3
        size = int(np.prod(venv.action_space.shape or (1,)))
        return TD3(
            "MlpPolicy",
            venv,
            learning_rate=td3.learning_rate,
            buffer_size=td3.buffer_size,
            learning_starts=td3.learning_starts,
            batch_size=td3.batch_size,
            tau=td3.tau,
            gamma=td3.gamma,
            train_freq=td3.train_freq,
            gradient_steps=td3.gradient_steps,
            action_noise=NormalActionNoise(np.zeros(size), td3.action_noise_std * np.ones(size)),
            policy_kwargs={"net_arch": list(td3.net_arch)},
            seed=config.seed,
            device="cpu",
            verbose=0,
        )

    def _load(self, venv: VecEnv) -> TD3:
        folder = self.ctx.checkpoint_dir
        model = TD3.load(str(folder / "model.zip"), env=venv, device="cpu")
        if (folder / "replay_buffer.pkl").exists():
            model.load_replay_buffer(str(folder / "replay_buffer.pkl"))
        return model

    def _checkpoint(self) -> None:
        """The model, then its replay buffer (TD3 learns off-policy from it), then the state."""
        folder = self.ctx.checkpoint_dir
        self._save_zip_atomically(self.model, folder / "model.zip")
        tmp = folder / "replay_buffer.partial.pkl"
        self.model.save_replay_buffer(str(tmp))
        tmp.replace(folder / "replay_buffer.pkl")
        self.ctx.commit_checkpoint(self._checkpoint_state())
