"""Actuator offsets: each training episode's sticks pushed by a small constant of its own.

A policy cloned from demos, or one GAIL has just moved, can hold a shot only while its
mean action is exactly right: measured on a BC policy of Full control (25 demos, 10
epochs), a steering offset of 0.03 (1.5% of the stick's range) loses the subject in
every evaluation episode, where the scripted operator it imitates steers back. A
learner that meets a different offset in every episode (a motor that pulls, a turret
that creeps, as a real robot's do) must learn to correct from what it sees instead.
Only the training envs are perturbed; the evaluation never is.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn


class ActuatorOffsetVec(VecEnvWrapper):
    """Adds `offsets[i]` to env i's actions (clipped to the action space), drawn uniformly
    in [-magnitude, magnitude] per action channel at every reset of that env."""

    def __init__(self, venv: VecEnv, magnitude: float, seed: int = 0) -> None:
        super().__init__(venv)
        if not np.isfinite(magnitude) or magnitude < 0:
            raise ValueError(f"the offset magnitude must be finite and non-negative, got {magnitude}")
        self.magnitude = float(magnitude)
        space = venv.action_space
        if not isinstance(space, gym.spaces.Box):
            raise TypeError(f"actuator offsets need a Box action space, got {space}")
        self.rng = np.random.default_rng(seed)
        self.low = np.asarray(space.low, dtype=np.float32)
        self.high = np.asarray(space.high, dtype=np.float32)
        self.offsets = self._draw(venv.num_envs)

    def _draw(self, count: int) -> np.ndarray:
        shape = (count, self.low.shape[0])
        return self.rng.uniform(-self.magnitude, self.magnitude, shape).astype(np.float32)

    def reset(self) -> VecEnvObs:
        self.offsets = self._draw(self.num_envs)
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float32)
        self.venv.step_async(np.clip(actions + self.offsets, self.low, self.high))

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = np.flatnonzero(dones)
        if ended.size:  # those envs reset themselves: their next episode gets a new offset
            self.offsets[ended] = self._draw(ended.size)
        return obs, rewards, dones, infos
