"""The scripted expert: it completes the shot, it plugs into imitation, and its operator
model makes demonstrations that look like a person's."""

from __future__ import annotations

import numpy as np
import pytest
from imitation.data import rollout
from stable_baselines3.common.vec_env import DummyVecEnv

from robot.envs.dolly_in import DollyInEnv
from robot.evaluation import run_episode, summarize
from robot.expert import DEFAULT_OPERATOR, OPERATORS, ScriptedExpert
from robot.starts import START_POSITIONS

EPISODES = {"kinematic": (20, 100), "bullet": (5, 30)}
"""(episodes per start P1..P5, random-start episodes) per dynamics. The bullet model steps
physics at 240 Hz, ten times the kinematic model's cost: it gets fewer episodes here, and
`dolly sim --dynamics bullet --episodes 100` measures its full rates (docs/task.md)."""


@pytest.mark.slow
@pytest.mark.parametrize("task", ("base", "full"))
@pytest.mark.parametrize("dynamics", ("kinematic", "bullet"))
def test_expert_completes_the_shot_from_every_start(make_env, task, dynamics):
    """>= 95% from each of P1..P5, >= 90% of the random starts."""
    per_start, random_starts = EPISODES[dynamics]
    env = make_env(task=task, dynamics=dynamics)
    for start in START_POSITIONS:
        expert = ScriptedExpert(task, DEFAULT_OPERATOR, seed=11)
        results = [run_episode(env, expert, seed=100 + i, start=start)[0] for i in range(per_start)]
        assert summarize(results)["success_rate"] >= 0.95, (start, summarize(results)["outcomes"])
    expert = ScriptedExpert(task, DEFAULT_OPERATOR, seed=12)
    results = [run_episode(env, expert, seed=1000 + i, start="random")[0] for i in range(random_starts)]
    summary = summarize(results)
    assert summary["success_rate"] >= 0.90, summary["outcomes"]
    # A completed dolly-in ends on the framing targets, not just somewhere big enough.
    assert summary["mean_final_area_error"] < 0.5
    assert summary["mean_final_x_error"] < 6.0


@pytest.mark.parametrize("operator", tuple(OPERATORS))
def test_every_operator_completes_the_shot(make_env, operator):
    env = make_env(task="full")
    expert = ScriptedExpert("full", operator, seed=3)
    results = [run_episode(env, expert, seed=s, start="random")[0] for s in range(10)]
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


def test_approach_speed_style_changes_the_pace(make_env):
    env = make_env(task="base", start="P3")
    lengths = {}
    for operator in ("eager", "cautious"):
        results = [run_episode(env, ScriptedExpert("base", operator, seed=s), seed=s)[0] for s in range(3)]
        lengths[operator] = np.mean([r.length for r in results])
    assert lengths["eager"] < 0.8 * lengths["cautious"]


def test_unknown_operator_is_refused():
    with pytest.raises(ValueError, match="operator"):
        ScriptedExpert("base", "stuntman")
