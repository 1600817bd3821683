"""How an episode's end reaches GAIL's generator: as a truncation, not a death.

GAIL pays the generator a reward that the discriminator defines at every step, so the
episode's end decides what the learner prefers, not the shot. Measured here (Base task,
25 demos, 300k steps, docs/training.md):

- imitation's reward -log(1 - D) >= 0 with episodes that end as the shot completes: the
  learner is paid to never finish. Success rose to 88% by 90k steps, then fell to 16%
  as episodes stretched to the 1,500-step limit; a BC warm start delayed it, no more.
- a fixed horizon with an absorbing final frame (imitation's docs, DAC): the
  discriminator told the learner's actions in the frozen frame from the operator's
  resting sticks at once (accuracy 1.0); no shot completed by 300k steps.
- the logit reward log D - log(1 - D) with ends as terminations: the opposite bias:
  stretches of quitting at once (subject lost in 2 s) whenever the discriminator was
  sure, before recovering.
- the logit reward with every end a truncation (PPO bootstraps the value of the final
  state, as if the episode went on): success 100% from 60k steps on and the expert's
  return (14.9 vs 14.4) at 300k in Base. In Full control, where the turret can lose the
  subject at will, the bootstrapped value of a failed shot's last state (a state never
  visited again, so an extrapolation) made quitting pay: the subject lost within 2 s.

So a completed shot reaches the generator as a truncation (it neither pays nor costs
by itself), and a failed one as a termination into an absorbing state that costs what
the discriminator says of its last step, for ever after (`FailureIsAbsorbingVec`, issue
14; docs/training.md). The discriminator, its training and the evaluation (on the
handcrafted reward) are untouched.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from robot.shot import FAILURES


class ShotEndIsTruncation(gym.Wrapper):
    """Every end of an episode (or only a completed shot) reaches the learner as a truncation."""

    def __init__(self, env: gym.Env, failures_too: bool = True) -> None:
        super().__init__(env)
        self.failures_too = failures_too

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and (self.failures_too or info.get("outcome") == "success"):
            terminated, truncated = False, True
        return obs, float(reward), terminated, truncated, info


class TruncationWrapping:
    """A picklable wrapper factory (subproc envs need one)."""

    def __init__(self, failures_too: bool) -> None:
        self.failures_too = failures_too

    def __call__(self, env: gym.Env) -> ShotEndIsTruncation:
        return ShotEndIsTruncation(env, self.failures_too)


class ShotEndIsTruncationVec(VecEnvWrapper):
    """`ShotEndIsTruncation` for a vectorised env that steps its envs itself (the batched
    env): SB3's VecEnv reports an end as `done`, and a truncation as `done` with
    `infos[i]["TimeLimit.truncated"]`, so that flag is what changes."""

    def __init__(self, venv: VecEnv, failures_too: bool = True) -> None:
        super().__init__(venv)
        self.failures_too = failures_too

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for index in np.flatnonzero(dones):
            info = infos[index]
            if not info.get("TimeLimit.truncated") and (self.failures_too or info.get("outcome") == "success"):
                info["TimeLimit.truncated"] = True
        return obs, rewards, dones, infos


class FailureIsAbsorbingVec(VecEnvWrapper):
    """A failed shot (subject lost, too close, out of the arena) ends in an absorbing state
    that the generator then never leaves: the failing step is paid the discriminator's
    reward for it once more for every step after, discounted (gamma / (1 - gamma) times),
    and at most 0: the demos never fail, so a failure is never expert-like.

    Without it, with the logit reward, a learner the discriminator sees through earns less
    by going on than by ending the shot, and learns to lose the subject at once (Full
    control: in under 2 s, docs/training.md). Put it above imitation's reward wrapper (it
    adjusts the discriminator's rewards) with failures reaching it as terminations
    (`episode_ends="truncate_success"`): a truncated end bootstraps a value instead.
    """

    def __init__(self, venv: VecEnv, gamma: float) -> None:
        super().__init__(venv)
        if not 0 <= gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {gamma}")
        self.forever = gamma / (1.0 - gamma)

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for index in np.flatnonzero(dones):
            info = infos[index]
            if info.get("outcome") in FAILURES and not info.get("TimeLimit.truncated"):
                rewards[index] += self.forever * min(0.0, float(rewards[index]))
        return obs, rewards, dones, infos
