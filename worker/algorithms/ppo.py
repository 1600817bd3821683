"""PPO on the handcrafted reward (the paper's RL baseline), and the generator that GAIL trains."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import PPO
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv

from worker.algorithms.base import Learner
from worker.algorithms.common import ProgressCallback, make_venv, read_state, write_state
from worker.config import PPOConfig


def make_ppo(venv: VecEnv, ppo: PPOConfig, seed: int) -> PPO:
    return PPO(
        "MlpPolicy",
        venv,
        learning_rate=ppo.learning_rate,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size,
        n_epochs=ppo.n_epochs,
        gamma=ppo.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        policy_kwargs={"net_arch": list(ppo.net_arch)},
        seed=seed,
        device="cpu",
        verbose=0,
    )


class PPOLearner(Learner):
    algo = "ppo"
    model: PPO

    def train(self) -> None:
        config, ctx = self.config, self.ctx
        venv = make_venv(config, config.seed)
        state = read_state(ctx.checkpoint_dir)
        if state:
            self.model = PPO.load(str(ctx.checkpoint_dir / "model.zip"), env=venv, device="cpu")
            ctx.log(f"resumed from the checkpoint at {self.model.num_timesteps} steps")
        else:
            self.model = make_ppo(venv, config.ppo, config.seed)
        callback = ProgressCallback(ctx, config, config.total_timesteps, checkpoint=self._checkpoint)
        remaining = config.total_timesteps - self.model.num_timesteps
        if remaining > 0:
            self.model.learn(remaining, callback=callback, reset_num_timesteps=False)
        callback.report()
        venv.close()
        ctx.raise_if_cancelled()

    def _checkpoint(self) -> None:
        self._save_zip_atomically(self.model, self.ctx.checkpoint_dir / "model.zip")
        write_state(self.ctx.checkpoint_dir, {"timesteps": self.model.num_timesteps})

    @property
    def policy(self) -> BasePolicy:
        return self.model.policy

    def save(self, path: Path) -> Path:
        self._save_zip_atomically(self.model, path)
        return path
