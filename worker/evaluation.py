"""Evaluation as in the paper: 100 episodes, canonical left / centre / right and random starts.

The policy acts deterministically; every method (and the scripted expert, for reference)
is scored on the handcrafted reward with the metrics of DESIGN.md ("Evaluation"). The
episodes have their own seeds, so two policies meet the same starts and light.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.jobs.scoring import EvalConfig
from robot.config import TaskConfig
from robot.evaluation import EpisodeResult, PolicyCallable, run_episode, run_episodes, summarize
from robot.starts import CANONICAL_STARTS


def sb3_policy_callable(policy: Any) -> PolicyCallable:
    """An SB3 policy as imitation's policy callable, acting deterministically."""

    def act(obs: np.ndarray, state: Any, starts: Any) -> tuple[np.ndarray, Any]:
        actions, _ = policy.predict(obs, deterministic=True)
        return actions, None

    return act


def evaluation_plan(config: EvalConfig) -> list[tuple[str, int]]:
    """(start, seed) of every episode: the canonical starts first, then random ones."""
    plan = []
    for index, (label, _) in enumerate(CANONICAL_STARTS.items()):
        plan += [(label, config.seed + 1000 * index + i) for i in range(config.per_canonical_start)]
    remaining = max(0, config.episodes - len(plan))
    plan += [("random", config.seed + 5000 + i) for i in range(remaining)]
    return plan[: config.episodes]


def evaluate(
    make_policy: Callable[[], PolicyCallable],
    task: str,
    config: EvalConfig | None = None,
    dynamics: str = "kinematic",
    progress: Callable[[int, int], None] | None = None,
    task_config: TaskConfig | None = None,
) -> dict[str, Any]:
    """The evaluation metrics: overall and per start group (left, centre, right, random).

    On the kinematic dynamics every episode runs at once on the batched env
    (`robot.evaluation.run_episodes`, one policy for them all: 100 episodes in about a
    second); on bullet they run one by one, each with a policy of its own. `task_config`
    replaces the task's configuration (other starts, for the robustness evaluations)."""
    config = config or EvalConfig()
    plan = evaluation_plan(config)
    if dynamics == "kinematic":
        results = run_episodes(make_policy(), task, plan, progress=progress, config=task_config)
    else:
        results = _run_one_by_one(make_policy, task, plan, dynamics, progress, task_config)
    groups: dict[str, list[EpisodeResult]] = {}
    for (start, _), result in zip(plan, results, strict=True):
        groups.setdefault(start, []).append(result)
    every = [r for results in groups.values() for r in results]
    metrics: dict[str, Any] = {
        "overall": _summary(every),
        "episodes": len(every),
        "dynamics": dynamics,
        "eval_seed": config.seed,
    }
    metrics["by_start"] = {start: _summary(results) for start, results in groups.items()}
    return metrics


def _run_one_by_one(
    make_policy: Callable[[], PolicyCallable],
    task: str,
    plan: list[tuple[str, int]],
    dynamics: str,
    progress: Callable[[int, int], None] | None,
    task_config: TaskConfig | None = None,
) -> list[EpisodeResult]:
    from robot.envs.dolly_in import DollyInEnv

    env = DollyInEnv(task=task, dynamics=dynamics, config=task_config)
    results = []
    try:
        for index, (start, seed) in enumerate(plan):
            results.append(run_episode(env, make_policy(), seed=seed, start=start)[0])
            if progress is not None:
                progress(index + 1, len(plan))
    finally:
        env.close()
    return results


def headline(overall: dict[str, Any]) -> dict[str, float]:
    """The figures a summary is judged by: framed and completed rates, return, framing error."""
    keys = ("framed_rate", "success_rate", "mean_return", "mean_final_second_framing_error")
    return {key: float(overall[key]) for key in keys if key in overall}


def _summary(results: list[EpisodeResult]) -> dict[str, Any]:
    """`summarize` plus every episode's return (tables pool them over seeds)."""
    return {**summarize(results), "episode_returns": [r.episode_return for r in results]}
