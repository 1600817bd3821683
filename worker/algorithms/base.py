"""The learner interface: train to the config's budget (resuming if a checkpoint exists)."""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Any

from stable_baselines3.common.policies import BasePolicy

from app.jobs.train import TrainConfig
from worker.context import JobContext, JobPhaseName


class Learner(abc.ABC):
    algo: str
    selection_summary: dict[str, Any] | None = None
    """Which policy the run ended with and why (worker.algorithms.selection), when it chose."""

    def __init__(self, config: TrainConfig, ctx: JobContext, demonstrations: list[Any] | None = None) -> None:
        self.config = config
        self.ctx = ctx
        self.demonstrations = demonstrations or []

    @abc.abstractmethod
    def train(self) -> None:
        """Train to `config.total_timesteps`, from the last checkpoint if there is one.

        Raises JobCancelledError when the job is cancelled mid-way.
        """

    @property
    @abc.abstractmethod
    def policy(self) -> BasePolicy:
        """The trained SB3 policy (what is evaluated and exported)."""

    @abc.abstractmethod
    def save(self, path: Path) -> Path:
        """Save the trained model as an SB3 zip at `path`."""

    @staticmethod
    def _save_zip_atomically(model: Any, path: Path) -> None:
        """SB3's save, to a temporary name first: a kill mid-save leaves the old checkpoint."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".partial.zip")
        model.save(str(tmp))
        tmp.replace(path)


class SB3Learner(Learner):
    """An SB3 algorithm trained on the handcrafted reward (PPO, TD3), resumable."""

    model: Any
    selection: Any  # worker.algorithms.selection.BestPolicySelection (imported where it runs)

    @abc.abstractmethod
    def _make(self, venv: Any) -> Any:
        """A fresh model on `venv`."""

    @abc.abstractmethod
    def _load(self, venv: Any) -> Any:
        """The model of the last checkpoint, on `venv`."""

    def train(self) -> None:
        from stable_baselines3.common import logger as sb3_logger

        from worker.algorithms.common import ProgressCallback, make_venv, read_state
        from worker.algorithms.selection import BestPolicySelection

        config, ctx = self.config, self.ctx
        venv = make_venv(config, config.seed)
        self.selection = BestPolicySelection(config)
        state = read_state(ctx.checkpoint_dir)
        if state:
            self.model = self._load(venv)
            self.selection.restore(ctx.checkpoint_dir, state.get("selection", {}))
            ctx.log(f"resumed from the checkpoint at {self.model.num_timesteps} steps")
        else:
            self.model = self._make(venv)
        # Progress goes to the job; an SB3 model left without a logger makes one with a fresh
        # folder under /tmp every `learn`, and a studio trains many.
        self.model.set_logger(sb3_logger.configure(str(ctx.workdir / "sb3"), format_strings=[]))
        callback = ProgressCallback(
            ctx, config, config.total_timesteps, checkpoint=self._checkpoint, selection=self.selection
        )
        remaining = config.total_timesteps - self.model.num_timesteps
        if remaining > 0:  # SB3 counts `learn`'s budget from where the model is
            self.model.learn(remaining, callback=callback, reset_num_timesteps=False)
        callback.report()
        venv.close()
        ctx.raise_if_cancelled()
        if self.selection.enabled:
            ctx.phase(JobPhaseName.choosing)
        self.selection_summary = self.selection.finish(self.model.num_timesteps, self.model.policy)

    def _checkpoint(self) -> None:
        self._save_zip_atomically(self.model, self.ctx.checkpoint_dir / "model.zip")
        self.ctx.commit_checkpoint(self._checkpoint_state())

    def _checkpoint_state(self) -> dict[str, Any]:
        """The checkpoint's state: its step count and the selection so far (whose best
        weights this writes into the checkpoint folder)."""
        folder = self.ctx.checkpoint_dir
        return {"timesteps": self.model.num_timesteps, "selection": self.selection.save(folder)}

    @property
    def policy(self) -> BasePolicy:
        policy: BasePolicy = self.model.policy
        return policy

    def save(self, path: Path) -> Path:
        self._save_zip_atomically(self.model, path)
        return path
