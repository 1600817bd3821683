"""Rollouts of a registered policy in the simulator, run from its ONNX file.

The studio server draws them in the 3D view; onnxruntime runs the policy, as the robot
agent will, so no training stack (torch) is loaded into the server.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from robot.evaluation import EpisodeResult, EpisodeTrace, run_episode


class OnnxPolicy:
    """An exported policy as imitation's policy callable: observations in, actions out."""

    def __init__(self, path: Path) -> None:
        import onnxruntime

        self.session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])

    def __call__(self, obs: np.ndarray, state: Any, starts: Any) -> tuple[np.ndarray, Any]:
        actions = self.session.run(["action"], {"obs": np.asarray(obs, dtype=np.float32)})[0]
        return actions, None


def roll_out(onnx_path: Path, task: str, starts: list[str], seed: int = 0) -> list[tuple[EpisodeResult, EpisodeTrace]]:
    """One episode from each start (left / centre / right / P1..P5 / random)."""
    from robot.envs.dolly_in import DollyInEnv

    policy = OnnxPolicy(onnx_path)
    env = DollyInEnv(task=task)
    try:
        return [run_episode(env, policy, seed=seed + i, start=start) for i, start in enumerate(starts)]
    finally:
        env.close()
