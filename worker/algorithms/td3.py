"""TD3 on the handcrafted reward: the predecessor paper's method (Lorimer et al., IROS 2024)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.policies import BasePolicy

from worker.algorithms.base import Learner
from worker.algorithms.common import ProgressCallback, make_venv, read_state, write_state


class TD3Learner(Learner):
    algo = "td3"
    model: TD3

    def train(self) -> None:
        config, ctx, td3 = self.config, self.ctx, self.config.td3
        venv = make_venv(config, config.seed)
        state = read_state(ctx.checkpoint_dir)
        if state:
            self.model = TD3.load(str(ctx.checkpoint_dir / "model.zip"), env=venv, device="cpu")
            buffer = ctx.checkpoint_dir / "replay_buffer.pkl"
            if buffer.exists():
                self.model.load_replay_buffer(str(buffer))
            ctx.log(f"resumed from the checkpoint at {self.model.num_timesteps} steps")
        else:
            size = int(np.prod(venv.action_space.shape or (1,)))
            self.model = TD3(
                "MlpPolicy",
                venv,
                learning_rate=td3.learning_rate,
                buffer_size=td3.buffer_size,
                learning_starts=td3.learning_starts,
                batch_size=td3.batch_size,
                tau=td3.tau,
                gamma=td3.gamma,
                train_freq=td3.train_freq,
                gradient_steps=-1,  # as many updates as env steps collected
                action_noise=NormalActionNoise(np.zeros(size), td3.action_noise_std * np.ones(size)),
                policy_kwargs={"net_arch": list(td3.net_arch)},
                seed=config.seed,
                device="cpu",
                verbose=0,
            )
        callback = ProgressCallback(ctx, config, config.total_timesteps, checkpoint=self._checkpoint)
        remaining = config.total_timesteps - self.model.num_timesteps
        if remaining > 0:
            self.model.learn(remaining, callback=callback, reset_num_timesteps=False)
        callback.report()
        venv.close()
        ctx.raise_if_cancelled()

    def _checkpoint(self) -> None:
        folder = self.ctx.checkpoint_dir
        self._save_zip_atomically(self.model, folder / "model.zip")
        tmp = folder / "replay_buffer.partial.pkl"
        self.model.save_replay_buffer(str(tmp))
        tmp.replace(folder / "replay_buffer.pkl")
        write_state(folder, {"timesteps": self.model.num_timesteps})

    @property
    def policy(self) -> BasePolicy:
        return self.model.policy

    def save(self, path: Path) -> Path:
        self._save_zip_atomically(self.model, path)
        return path
