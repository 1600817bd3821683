"""Gymnasium envs of the filming robot."""

from robot.envs.dolly_in import DollyInEnv

__all__ = ["DollyInEnv"]
