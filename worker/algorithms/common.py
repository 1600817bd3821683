"""What the learners share: the training envs, the progress callback, checkpoints."""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecMonitor

from app.jobs.train import TrainConfig
from worker.algorithms.selection import BestPolicySelection
from worker.context import CHECKPOINT_STATE, JobContext


def _env_factory(config: TrainConfig, wrap: Callable[[Any], Any] | None) -> Callable[[], Any]:
    def make() -> Any:
        from robot.envs.dolly_in import DollyInEnv

        # Minimal infos: the vectorised envs deep-copy every info every step.
        env: Any = DollyInEnv(
            task=config.task, dynamics=config.dynamics, start=config.start, info="minimal", shot=config.shot
        )
        if wrap is not None:
            env = wrap(env)
        # Monitor records the handcrafted return of every episode: the learning curve of
        # every algorithm, GAIL included (which never trains on it).
        return Monitor(env, info_keywords=("is_success",))

    return make


def make_venv(config: TrainConfig, seed: int, shot_ends: str = "terminate") -> VecEnv:
    """`n_envs` training envs of `config.env_kind`, each episode's handcrafted return
    recorded (the learning curve of every algorithm, GAIL included, which never trains
    on it). `shot_ends` is how an episode's end reaches the learner: "terminate" (as the
    env says), "truncate" (every end) or "truncate_success" (worker.algorithms.horizon)."""
    from worker.algorithms.horizon import ShotEndIsTruncationVec, TruncationWrapping

    if shot_ends not in ("terminate", "truncate", "truncate_success"):
        raise ValueError(f"unknown shot_ends {shot_ends!r}")
    as_truncation = shot_ends != "terminate"
    failures_too = shot_ends == "truncate"
    venv: VecEnv
    if config.env_kind == "batched":
        from robot.envs.vec_env import BatchedDollyInVecEnv

        venv = BatchedDollyInVecEnv(
            config.n_envs, task=config.task, start=config.start, info="minimal", config=config.task_config
        )
        venv = VecMonitor(venv, info_keywords=("is_success",))
        if as_truncation:
            venv = ShotEndIsTruncationVec(venv, failures_too)
    else:
        wrap = TruncationWrapping(failures_too) if as_truncation else None
        factories = [_env_factory(config, wrap) for _ in range(config.n_envs)]
        venv = SubprocVecEnv(factories) if config.env_kind == "subproc" else DummyVecEnv(factories)
    venv.seed(seed)
    return venv


class ProgressCallback(BaseCallback):
    """Reports progress and the learning curve, honours cancellation, scores the policy
    for `selection` when it is due, writes checkpoints (`checkpoint` is called every
    `checkpoint_every` steps, after the scoring, so that the checkpoint holds it)."""

    def __init__(
        self,
        ctx: JobContext,
        config: TrainConfig,
        total_timesteps: int,
        checkpoint: Callable[[], None] | None = None,
        extra_values: Callable[[], dict[str, float]] | None = None,
        selection: BestPolicySelection | None = None,
    ) -> None:
        super().__init__()
        self.ctx, self.config, self.total = ctx, config, total_timesteps
        self.checkpoint = checkpoint
        self.selection = selection
        self.extra_values = extra_values
        self.successes: deque[float] = deque(maxlen=100)
        self._last_report = 0
        self._last_checkpoint = 0
        self._started = time.monotonic()
        self._started_steps = 0

    def _on_training_start(self) -> None:
        self._last_report = self._last_checkpoint = self._started_steps = self.model.num_timesteps
        self._started = time.monotonic()

    def _on_step(self) -> bool:
        for info, done in zip(self.locals.get("infos", []), self.locals.get("dones", []), strict=False):
            if done and "is_success" in info:
                self.successes.append(float(info["is_success"]))
        steps = self.model.num_timesteps
        if steps - self._last_report >= self.config.report_every:
            self.report()
        if self.selection is not None and self.selection.due(steps):
            point = self.selection.consider(steps, self.model.policy)
            self.ctx.log(
                f"selection at {steps} steps: framed {point['framed_rate']:.0%}, return {point['mean_return']:.2f}"
            )
        if self.checkpoint is not None and steps - self._last_checkpoint >= self.config.checkpoint_every:
            self._last_checkpoint = steps
            self.checkpoint()
        return not self.ctx.should_stop()

    def report(self) -> None:
        """Report the learning curve's point at the model's step count; nothing when the
        callback has not seen a step of training yet (SB3 gives it the model only then)."""
        if getattr(self, "model", None) is None:
            return
        steps = self.model.num_timesteps
        if steps == self._last_report and steps > self._started_steps:
            return  # this point is reported already
        self._last_report = steps
        episodes = list(self.model.ep_info_buffer or [])
        elapsed = max(1e-9, time.monotonic() - self._started)
        values: dict[str, float] = {
            "fps": (steps - self._started_steps) / elapsed,
            "episodes_seen": float(len(episodes)),
        }
        if episodes:
            values["mean_return"] = float(np.mean([e["r"] for e in episodes]))
            values["mean_length"] = float(np.mean([e["l"] for e in episodes]))
        if self.successes:
            values["success_rate"] = float(np.mean(self.successes))
        if self.extra_values is not None:
            values.update(self.extra_values())
        self.ctx.report(steps, steps / self.total, **values)


def read_state(folder: Path) -> dict[str, Any]:
    """The state of the checkpoint in `folder` (`JobContext.commit_checkpoint` writes it), or {}."""
    path = folder / CHECKPOINT_STATE
    return json.loads(path.read_text()) if path.exists() else {}
