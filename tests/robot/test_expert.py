"""The scripted expert: it completes the shot, it plugs into imitation, and its operator
model makes demonstrations that look like a person's."""

from __future__ import annotations

import numpy as np
import pytest
from imitation.data import rollout
from stable_baselines3.common.vec_env import DummyVecEnv

from robot.envs.dolly_in import DollyInEnv
from robot.evaluation import EpisodeResult, run_episode, run_episodes, summarize
from robot.expert import DEFAULT_OPERATOR, OPERATORS, ScriptedExpert
from robot.starts import START_POSITIONS

EPISODES = {"kinematic": (20, 100), "bullet": (3, 15)}
"""(episodes per start P1..P5, random-start episodes) per dynamics. The kinematic ones run
at once on the batched env (`run_episodes`: the kinematic dynamics and analytic sensor
that tests/robot/test_batched_env.py holds step for step to the single env's), in the
time of the longest. The bullet model has only the single env and steps physics at
240 Hz: it gets a sample here (every start, and the threshold, the same), and docs/task.md
("How well it does") has its full rates, 100% from every start over 20 episodes each and
100 random starts, from `dolly sim --dynamics bullet --start S --episodes 20`."""


def expert_results(make_env, task: str, dynamics: str, plan: list[tuple[str, int]], seed: int) -> list[EpisodeResult]:
    """The steady operator's episodes of `plan` ((start, seed) pairs), one expert for all."""
    expert = ScriptedExpert(task, DEFAULT_OPERATOR, seed=seed)
    if dynamics == "kinematic":
        return run_episodes(expert, task, plan)
    env = make_env(task=task, dynamics=dynamics)
    return [run_episode(env, expert, seed=episode_seed, start=start)[0] for start, episode_seed in plan]


@pytest.mark.slow
@pytest.mark.parametrize("task", ("base", "full"))
@pytest.mark.parametrize("dynamics", ("kinematic", "bullet"))
def test_expert_completes_the_shot_from_every_start(make_env, task, dynamics):
    """>= 95% from each of P1..P5, >= 90% of the random starts."""
    per_start, random_starts = EPISODES[dynamics]
    plan = [(start, 100 + i) for start in START_POSITIONS for i in range(per_start)]
    results = expert_results(make_env, task, dynamics, plan, seed=11)
    for start in START_POSITIONS:
        from_start = summarize(r for r, (s, _) in zip(results, plan, strict=True) if s == start)
        assert from_start["episodes"] == per_start
        assert from_start["success_rate"] >= 0.95, (start, from_start["outcomes"])
    plan = [("random", 1000 + i) for i in range(random_starts)]
    summary = summarize(expert_results(make_env, task, dynamics, plan, seed=12))
    assert summary["episodes"] == random_starts
    assert summary["success_rate"] >= 0.90, summary["outcomes"]
    # A completed dolly-in ends on the framing targets, not just somewhere big enough.
    assert summary["mean_final_area_error"] < 0.5
    assert summary["mean_final_x_error"] < 6.0


@pytest.mark.parametrize("operator", tuple(OPERATORS))
def test_every_operator_completes_the_shot(operator):
    expert = ScriptedExpert("full", operator, seed=3)
    results = run_episodes(expert, "full", [("random", s) for s in range(10)])
    assert summarize(results)["success_rate"] == 1.0


def test_expert_is_an_imitation_policy_callable():
    venv = DummyVecEnv([lambda: DollyInEnv(task="base", start="high")] * 2)
    venv.seed(0)
    expert = ScriptedExpert("base", DEFAULT_OPERATOR, seed=0)
    trajectories = rollout.generate_trajectories(
        expert, venv, rollout.make_sample_until(min_episodes=4), rng=np.random.default_rng(0)
    )
    venv.close()
    assert len(trajectories) >= 4
    for trajectory in trajectories:
        assert trajectory.obs.shape == (len(trajectory.acts) + 1, 8)
        assert trajectory.acts.shape[1] == 2
        assert trajectory.terminal
        assert trajectory.infos[-1]["is_success"]
        assert trajectory.rews.sum() > 0


def test_operator_model_delays_smooths_and_varies_the_sticks(make_env):
    env = make_env(task="full", start="P1")
    _, bare = run_episode(env, ScriptedExpert("full", "none"), seed=4)
    _, human = run_episode(env, ScriptedExpert("full", "steady", seed=4), seed=4)
    _, other_take = run_episode(env, ScriptedExpert("full", "steady", seed=5), seed=4)
    bare_actions, human_actions = np.array(bare.actions), np.array(human.actions)
    # Reaction delay and stick smoothing: the person ramps up instead of jumping.
    assert np.abs(bare_actions[0]).max() > 0.3
    assert np.abs(human_actions[0]).max() < 0.3
    # Smoothed sticks: step-to-step changes stay small, unlike the bare PD's first step.
    assert np.abs(np.diff(human_actions, axis=0)).max() < 0.25
    # Noise: two takes by the same operator differ; the same seed replays exactly.
    assert not np.allclose(human_actions[:50], np.array(other_take.actions)[:50])
    _, replay = run_episode(env, ScriptedExpert("full", "steady", seed=4), seed=4)
    np.testing.assert_array_equal(human_actions, np.array(replay.actions))


def test_approach_speed_style_changes_the_pace():
    lengths = {}
    for operator in ("eager", "cautious"):
        results = run_episodes(ScriptedExpert("base", operator, seed=0), "base", [("P3", s) for s in range(3)])
        lengths[operator] = np.mean([r.length for r in results])
    assert lengths["eager"] < 0.8 * lengths["cautious"]


def test_unknown_operator_is_refused():
    with pytest.raises(ValueError, match="operator"):
        ScriptedExpert("base", "stuntman")
