"""Behavioural cloning (imitation's BC): a baseline, and GAIL's optional warm start."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from imitation.algorithms import bc
from imitation.data import rollout
from imitation.util import logger as imitation_logger
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

from app.jobs.learners import BCConfig
from worker.algorithms.base import Learner
from worker.algorithms.common import read_state

QUICK_EVAL_EPISODES = 3
"""Episodes of the handcrafted reward behind each learning-curve point of BC."""
QUICK_EVAL_EVERY = 5
"""Epochs between those points."""
LOSS_AS_FLOAT_WARNING = "Converting a tensor with requires_grad=True to a scalar"
"""What torch warns each batch when imitation's BC logs its loss tensors as floats
(`float(loss)` on a tensor that still requires grad): harmless, as the value is only logged."""


class QuietBC(bc.BC):
    """imitation's BC, without the warning its logging raises on every batch: left alone it
    reaches the terminal of whoever trains (`dolly experiment takeover` printed it once per
    BC run). Only that message is silenced, and only while BC trains."""

    def train(self, *args: Any, **kwargs: Any) -> None:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=LOSS_AS_FLOAT_WARNING, category=UserWarning)
            super().train(*args, **kwargs)


def make_policy(
    observation_space: Any, action_space: Any, net_arch: tuple[int, ...], learning_rate: float
) -> ActorCriticPolicy:
    """The SB3 policy BC trains: the same class as PPO's, so a BC policy warm-starts GAIL."""
    return ActorCriticPolicy(observation_space, action_space, lambda _: learning_rate, net_arch=list(net_arch))


def make_bc(
    policy: ActorCriticPolicy, demonstrations: list[Any], config: BCConfig, seed: int, log_dir: Path
) -> QuietBC:
    """BC on `demonstrations`; its (silent) logger keeps `log_dir`, in the job's folder: left
    unset, imitation makes a new folder under /tmp for every trainer."""
    transitions = rollout.flatten_trajectories(demonstrations)
    return QuietBC(
        observation_space=policy.observation_space,
        action_space=policy.action_space,
        rng=np.random.default_rng(seed),
        policy=policy,
        demonstrations=transitions,
        batch_size=config.batch_size,
        optimizer_kwargs={"lr": config.learning_rate},
        ent_weight=config.ent_weight,
        l2_weight=config.l2_weight,
        device="cpu",
        custom_logger=imitation_logger.configure(str(log_dir), format_strs=[]),  # progress goes to the job
    )


class BCLearner(Learner):
    algo = "bc"

    def train(self) -> None:
        from robot.envs.dolly_in import DollyInEnv
        from robot.evaluation import run_episodes

        config, ctx, settings = self.config, self.ctx, self.config.bc
        torch.manual_seed(config.seed)
        env = DollyInEnv(task=config.task, start=config.start, shot=config.shot)
        self._policy = make_policy(env.observation_space, env.action_space, settings.net_arch, settings.learning_rate)
        state = read_state(ctx.checkpoint_dir)
        first_epoch = 0
        if state:
            self._policy.load_state_dict(torch.load(ctx.checkpoint_dir / "policy.pt", weights_only=True))
            first_epoch = int(state["epochs"])
            ctx.log(f"resumed from the checkpoint after {first_epoch} epochs")
        trainer = make_bc(self._policy, self.demonstrations, settings, config.seed + first_epoch, ctx.workdir / "bc")
        transitions = rollout.flatten_trajectories(self.demonstrations)
        samples = len(transitions)
        # A fixed sample of the demos scores the fit (negative log-likelihood) each epoch.
        pick = np.random.default_rng(config.seed).choice(samples, size=min(1024, samples), replace=False)
        probe = (np.asarray(transitions.obs)[pick], np.asarray(transitions.acts)[pick])
        for epoch in range(first_epoch, settings.n_epochs):
            ctx.raise_if_cancelled()
            trainer.train(n_epochs=1, progress_bar=False, log_interval=10**9)
            values: dict[str, float] = {"epoch": float(epoch + 1), "bc_neglogp": self._neglogp(*probe)}
            if (epoch + 1) % QUICK_EVAL_EVERY == 0 or epoch + 1 == settings.n_epochs:
                quick = [(config.start, config.seed * 1000 + i) for i in range(QUICK_EVAL_EPISODES)]
                results = run_episodes(self._act, config.task, quick, config=config.task_config)
                returns = [result.episode_return for result in results]
                values["mean_return"] = float(np.mean(returns))
            ctx.report((epoch + 1) * samples, (epoch + 1) / settings.n_epochs, **values)
            self._checkpoint(epoch + 1)
        env.close()

    def _act(self, obs: np.ndarray, state: Any, starts: Any) -> tuple[np.ndarray, Any]:
        actions, _ = self._policy.predict(obs, deterministic=True)
        return actions, None

    def _neglogp(self, obs: np.ndarray, acts: np.ndarray) -> float:
        """Mean negative log-likelihood of demo actions under the policy."""
        with torch.no_grad():
            _, log_prob, _ = self._policy.evaluate_actions(
                torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(acts, dtype=torch.float32)
            )
        return float(-log_prob.mean())

    def _checkpoint(self, epochs: int) -> None:
        folder = self.ctx.checkpoint_dir
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / "policy.partial.pt"
        torch.save(self._policy.state_dict(), tmp)
        tmp.replace(folder / "policy.pt")
        self.ctx.commit_checkpoint({"epochs": epochs})

    @property
    def policy(self) -> BasePolicy:
        return self._policy

    def save(self, path: Path) -> Path:
        """BC's policy as an SB3 policy file (`ActorCriticPolicy.load` reads it)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".partial.zip")
        self._policy.save(str(tmp))
        tmp.replace(path)
        return path
