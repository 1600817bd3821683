"""The batched dolly-in env as a stable-baselines3 `VecEnv`: N robots in one set of
numpy arrays (robot.envs.batch), a drop-in for a `DummyVecEnv` of N `DollyInEnv`s with
the kinematic dynamics and the analytic sensor.

It keeps SB3's conventions, so that SB3, imitation and our learners cannot tell the
two apart: `seed(s)` seeds env i with s + i at the next `reset()`, `set_options` passes
a start (`{"start": "P1"}`) to the next reset, an env whose episode ends is reset at
once with its final observation in `infos[i]["terminal_observation"]` and
`infos[i]["TimeLimit.truncated"]` set for a timeout, and `reset_infos` holds each env's
reset info. Infos are new dicts each step, never copies.

`get_attr`, `set_attr` and `env_method` reach one env at a time through a small view
(`BatchedEnvView`): its task, config and spaces, its `start_spec` (settable), its
`start_pose`, `framing` and `np_random`, and its `reset`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from robot.config import RewardCoefficients, TaskConfig
from robot.envs.batch import OUTCOMES, DollyInBatch
from robot.framing import Framing
from robot.starts import StartPose, validate_start_spec


class BatchedEnvView:
    """One env of a `BatchedDollyInVecEnv`, for `get_attr`, `set_attr` and `env_method`."""

    __slots__ = ("_index", "_venv")  # setting anything but `start_spec` is refused

    def __init__(self, venv: BatchedDollyInVecEnv, index: int) -> None:
        self._venv, self._index = venv, index

    task = property(lambda self: self._venv.batch.task)
    config = property(lambda self: self._venv.batch.config)
    max_steps = property(lambda self: self._venv.batch.max_steps)
    observation_space = property(lambda self: self._venv.observation_space)
    action_space = property(lambda self: self._venv.action_space)
    render_mode = property(lambda self: None)

    @property
    def start_spec(self) -> str:
        return self._venv.start_specs[self._index]

    @start_spec.setter
    def start_spec(self, spec: str) -> None:
        self._venv.start_specs[self._index] = validate_start_spec(spec)

    @property
    def start_pose(self) -> StartPose | None:
        return self._venv.batch.start_poses[self._index]

    @property
    def framing(self) -> Framing:
        return self._venv.batch.framing(self._index)

    @property
    def np_random(self) -> np.random.Generator | None:
        return self._venv.batch.rngs[self._index]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset this env alone (the VecEnv's next `step` continues from here)."""
        return self._venv.reset_env(self._index, seed=seed, options=options)


class BatchedDollyInVecEnv(VecEnv):
    """`num_envs` dolly-in envs stepped as one batch; see the module's docstring.

    Args as `DollyInEnv`'s (the kinematic dynamics and the analytic sensor only), and
    `info`: "minimal" (default: outcome and success, all a learner reads) or "full" (the
    single env's whole info: framing, pose, turret, reward terms, start, step).
    """

    def __init__(
        self,
        num_envs: int,
        task: str = "base",
        start: str = "random",
        reward: RewardCoefficients | Mapping[str, float] | None = None,
        max_steps: int | None = None,
        vary_lighting: bool = True,
        info: str = "minimal",
        config: TaskConfig | None = None,
    ) -> None:
        if info not in ("full", "minimal"):
            raise ValueError(f"info must be 'full' or 'minimal', got {info!r}")
        self.batch = DollyInBatch(num_envs, task, start, reward, max_steps, vary_lighting, config)
        self.full_info = info == "full"
        self.start_specs = [self.batch.start_spec] * num_envs
        self._views = [BatchedEnvView(self, i) for i in range(num_envs)]
        self._actions: np.ndarray | None = None
        self._observations: np.ndarray | None = None
        super().__init__(num_envs, self.batch.observation_space, self.batch.action_space)
        self.metadata = {"render_modes": []}  # a batch renders nothing

    # -- VecEnv API -------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        for index in range(self.num_envs):
            self._reset_one(index, self._seeds[index], self._options[index])
        self._reset_seeds()
        self._reset_options()
        self._observations = self.batch.observations()
        return self._observations.copy()

    def reset_env(
        self, index: int, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset env `index` alone, as `DollyInEnv.reset(seed=..., options=...)`."""
        self._reset_one(index, seed, options or {})
        observation = self.batch.observations()[index]
        if self._observations is not None:
            self._observations[index] = observation
        return observation, self.reset_infos[index]

    def _reset_one(self, index: int, seed: int | None, options: dict[str, Any]) -> None:
        unknown = set(options) - {"start"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; the only one is 'start'")
        self.batch.reset_one(index, seed, options.get("start", self.start_specs[index]))
        self.reset_infos[index] = self.batch.info(index, self.full_info)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._observations is None:
            raise RuntimeError("call reset() before step()")
        batch = self.batch
        result = batch.step(self._actions)
        dones = result.terminated | result.truncated
        observations = result.observations
        truncated = result.truncated.tolist()
        # "TimeLimit.truncated" on every info, as DummyVecEnv sets it.
        if self.full_info:
            infos = [batch.info(index) for index in range(self.num_envs)]
            for info, truncation in zip(infos, truncated, strict=True):
                info["TimeLimit.truncated"] = truncation
        else:  # what a learner reads, built straight from the outcome codes
            outcomes = [OUTCOMES[code] for code in result.outcome.tolist()]
            infos = [
                {"outcome": outcome, "is_success": outcome == "success", "TimeLimit.truncated": truncation}
                for outcome, truncation in zip(outcomes, truncated, strict=True)
            ]
        for index in np.flatnonzero(dones):
            infos[index]["terminal_observation"] = observations[index].copy()
            self._reset_one(int(index), None, {})
        if dones.any():
            observations = batch.observations()
        self._observations = observations
        return observations.copy(), result.rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self._observations = None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self._views[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self._views[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        return [getattr(self._views[i], method_name)(*method_args, **method_kwargs) for i in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # no gymnasium wrappers inside

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs  # a batch renders nothing: render one DollyInEnv
