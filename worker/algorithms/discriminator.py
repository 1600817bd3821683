"""GAIL's discriminator: imitation's `BasicRewardNet` (with `RunningNorm`) over the inputs
`gail.disc_inputs` names, and its logit as the generator's reward.

What the discriminator may look at decides what GAIL imitates. Given the action and the
previous action (part of every observation), it tells a stochastic learner from the
operator by the sticks' jitter alone, which the learner's exploration noise always
shows; "scene" keeps it to what the camera sees and how the robot and turret move, so
the learner is paid for shots that look like the operator's (docs/training.md).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from imitation.rewards.reward_nets import BasicRewardNet, RewardNet
from imitation.util.networks import RunningNorm

from robot.spaces import OBSERVATION_FIELDS

DISC_INPUTS = ("obs_action", "obs", "scene")
"""obs_action: the observation and the action (imitation's default); obs: the observation
alone; scene: the observation without the previous action's fields, no action."""


def scene_fields(task: str) -> list[int]:
    """The observation's columns that describe the shot and the robot's motion."""
    return [i for i, name in enumerate(OBSERVATION_FIELDS[task]) if not name.startswith("prev_")]


class SelectedFeaturesRewardNet(RewardNet):
    """A `BasicRewardNet` over some of the observation's columns (and maybe the action).

    Its spaces are the env's, so imitation feeds it whole transitions; the columns are
    picked inside `forward`."""

    def __init__(
        self,
        observation_space: gym.spaces.Box,
        action_space: gym.Space,
        columns: list[int],
        use_action: bool,
        hid_sizes: tuple[int, ...],
    ) -> None:
        super().__init__(observation_space, action_space)
        self.columns = torch.as_tensor(columns, dtype=torch.long)  # derived from the task: not saved
        selected = gym.spaces.Box(observation_space.low[columns], observation_space.high[columns], dtype=np.float32)
        self.inner = BasicRewardNet(
            selected, action_space, use_action=use_action, normalize_input_layer=RunningNorm, hid_sizes=hid_sizes
        )

    def forward(
        self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        columns = self.columns
        return self.inner(state[:, columns], action, next_state[:, columns], done)


def make_discriminator(
    observation_space: gym.Space, action_space: gym.Space, task: str, inputs: str, hid_sizes: tuple[int, ...]
) -> RewardNet:
    if not isinstance(observation_space, gym.spaces.Box):
        raise TypeError(f"the discriminator needs a Box observation space, got {observation_space}")
    if inputs not in DISC_INPUTS:
        raise ValueError(f"unknown disc_inputs {inputs!r}; choose one of {', '.join(DISC_INPUTS)}")
    if inputs == "obs_action":
        return BasicRewardNet(observation_space, action_space, normalize_input_layer=RunningNorm, hid_sizes=hid_sizes)
    columns = list(range(observation_space.shape[0])) if inputs == "obs" else scene_fields(task)
    return SelectedFeaturesRewardNet(observation_space, action_space, columns, use_action=False, hid_sizes=hid_sizes)


class DiscriminatorLogit(RewardNet):
    """The discriminator's logit as the generator's reward, computed lean.

    The vectorised env asks for rewards every step (8 transitions at a time), and
    imitation's generic `predict` (SB3 preprocessing, switching every submodule to eval
    and back) cost about as much as the rest of GAIL's additions together. This does the
    same sums: the discriminator in eval mode (its running normalisers frozen), no
    gradients, float32 in and out.
    """

    def __init__(self, base: RewardNet) -> None:
        super().__init__(base.observation_space, base.action_space, normalize_images=base.normalize_images)
        self.base = base

    def forward(
        self, state: torch.Tensor, action: torch.Tensor, next_state: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        return self.base(state, action, next_state, done)

    def predict_processed(self, state: Any, action: Any, next_state: Any, done: Any, **kwargs: Any) -> Any:
        was_training = self.base.training
        if was_training:
            self.base.eval()
        try:
            with torch.no_grad():
                logits = self.base(
                    torch.as_tensor(state, dtype=torch.float32),
                    torch.as_tensor(action, dtype=torch.float32),
                    torch.as_tensor(next_state, dtype=torch.float32),
                    torch.as_tensor(done, dtype=torch.float32),
                )
        finally:
            if was_training:
                self.base.train()
        return logits.numpy().reshape(-1)
