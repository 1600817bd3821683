"""The learner interface: train to the config's budget (resuming if a checkpoint exists)."""

from __future__ import annotations

import abc
from pathlib import Path
from typing import Any

from stable_baselines3.common.policies import BasePolicy

from worker.config import TrainConfig
from worker.context import JobContext


class Learner(abc.ABC):
    algo: str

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

    def _save_zip_atomically(self, model: Any, path: Path) -> None:
        """SB3's save, to a temporary name first: a kill mid-save leaves the old checkpoint."""
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.stem + ".partial.zip")
        model.save(str(tmp))
        tmp.replace(path)
