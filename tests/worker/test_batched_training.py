"""The learners train on the batched env, and evaluations run every episode at once:
the same results as one env after another, in a fraction of the time."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from app.jobs.scoring import EvalConfig
from app.jobs.train import TrainConfig, validate_train_config
from robot.envs.dolly_in import DollyInEnv
from robot.envs.vec_env import BatchedDollyInVecEnv
from robot.evaluation import run_episode, run_episodes
from robot.expert import ScriptedExpert
from worker.algorithms.common import make_venv
from worker.algorithms.horizon import ShotEndIsTruncation, ShotEndIsTruncationVec
from worker.evaluation import evaluate, evaluation_plan, sb3_policy_callable


def test_the_learners_build_the_batched_env_for_the_kinematic_dynamics():
    config = TrainConfig(algo="ppo", task="full", n_envs=6)
    assert config.vec_env == "auto" and config.env_kind == "batched"
    venv = make_venv(config, seed=0)
    assert isinstance(venv, VecMonitor) and isinstance(venv.venv, BatchedDollyInVecEnv)
    assert venv.num_envs == 6 and venv.observation_space.shape == (12,)
    assert TrainConfig(algo="ppo", task="base", dynamics="bullet").env_kind == "dummy"
    from worker.algorithms.ppo import make_ppo

    # A rollout is 2,048 transitions however many envs share it.
    for count, steps in ((8, 256), (64, 32)):
        wide = TrainConfig(algo="ppo", task="base", n_envs=count)
        assert make_ppo(make_venv(wide, seed=0), wide.ppo, seed=0).n_steps == steps
    assert isinstance(make_venv(TrainConfig(algo="ppo", task="base", vec_env="dummy", n_envs=2), seed=0), DummyVecEnv)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"vec_env": "batched", "dynamics": "bullet"}, "kinematic dynamics only"),
        ({"vec_env": "dummy", "n_envs": 65}, "at most 64"),
        ({"dynamics": "bullet", "n_envs": 100}, "at most 64"),
        ({"vec_env": "threads"}, "not one of"),
        ({"n_envs": 1025}, "less than or equal to 1024"),
    ],
)
def test_env_choices_that_cannot_work_are_refused(changes, message):
    with pytest.raises(ValidationError, match=message):
        validate_train_config({"algo": "ppo", "task": "base", **changes})


def test_up_to_a_thousand_batched_envs_are_accepted():
    assert validate_train_config({"algo": "ppo", "task": "base", "n_envs": 1024}).env_kind == "batched"


@pytest.mark.parametrize("failures_too", [True, False])
def test_gails_shot_ends_are_truncations_on_the_batched_env_as_on_single_envs(failures_too):
    """The same rule as `ShotEndIsTruncation`: a completed shot (and, by default, a
    failure) reaches the generator as a truncation, so PPO bootstraps its value."""
    straight, spin = np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])
    for action, outcome in ((straight, "success"), (spin, "subject_lost")):
        single = DummyVecEnv([lambda: ShotEndIsTruncation(DollyInEnv(task="base", start="P3"), failures_too)])
        batched = ShotEndIsTruncationVec(BatchedDollyInVecEnv(1, task="base", start="P3"), failures_too)
        for venv in (single, batched):
            venv.seed(0)
            venv.reset()
            for _ in range(400):
                _, _, dones, infos = venv.step(action.astype(np.float32))
                if dones[0]:
                    break
            assert infos[0]["outcome"] == outcome
            assert infos[0]["TimeLimit.truncated"] is (failures_too or outcome == "success")


@pytest.mark.parametrize("task", ["base", "full"])
def test_a_batched_evaluation_is_the_episode_by_episode_one(task):
    """The expert without an operator model acts on what it sees alone, so the two
    evaluations meet the same starts and must give the same episodes."""
    plan = evaluation_plan(EvalConfig(episodes=24, per_canonical_start=4))
    env = DollyInEnv(task=task)
    one_by_one = [run_episode(env, ScriptedExpert(task, "none"), seed=seed, start=start)[0] for start, seed in plan]
    at_once = run_episodes(ScriptedExpert(task, "none"), task, plan)
    for expected, actual in zip(one_by_one, at_once, strict=True):
        assert (actual.start, actual.outcome, actual.length) == (expected.start, expected.outcome, expected.length)
        for name in ("episode_return", "final_area", "final_x", "final_y", "jerk"):
            assert getattr(actual, name) == pytest.approx(getattr(expected, name), abs=1e-9), name
        assert actual.reward_terms == pytest.approx(expected.reward_terms, abs=1e-9)


def test_a_batched_evaluation_of_an_sb3_policy_matches_and_reports_progress():
    """An SB3 network on 6 observations at once rounds its float32 sums differently
    from one at a time (1e-7), so episodes agree to that, not to the bit. The untrained
    network's episodes all run to the time limit (1,500 steps), so 6 of them (one from
    each canonical start, three random) keep the one-by-one side short."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    env = DollyInEnv(task="base")
    torch.manual_seed(0)
    policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 1e-3, net_arch=[64, 64])
    plan = evaluation_plan(EvalConfig(episodes=6, per_canonical_start=1))
    one_by_one = [run_episode(env, sb3_policy_callable(policy), seed=seed, start=start)[0] for start, seed in plan]
    seen: list[tuple[int, int]] = []
    at_once = run_episodes(
        sb3_policy_callable(policy), "base", plan, progress=lambda done, total: seen.append((done, total))
    )
    assert [r.outcome for r in at_once] == [r.outcome for r in one_by_one]
    np.testing.assert_allclose([r.episode_return for r in at_once], [r.episode_return for r in one_by_one], atol=1e-4)
    assert seen[-1] == (6, 6) and [done for done, _ in seen] == sorted(done for done, _ in seen)


def test_evaluate_runs_the_kinematic_episodes_at_once_and_bullet_one_by_one():
    calls = []

    def make_policy():
        calls.append(1)
        return ScriptedExpert("base", "none")

    plan = EvalConfig(episodes=6, per_canonical_start=2)
    kinematic = evaluate(make_policy, "base", plan)
    assert len(calls) == 1 and kinematic["episodes"] == 6 and kinematic["overall"]["success_rate"] == 1.0
    assert set(kinematic["by_start"]) == {"left", "centre", "right"}
    calls.clear()
    bullet = evaluate(make_policy, "base", EvalConfig(episodes=2, per_canonical_start=1), dynamics="bullet")
    assert len(calls) == 2 and bullet["dynamics"] == "bullet"


def test_an_evaluation_of_more_episodes_than_a_batch_runs_in_batches():
    from robot import evaluation

    plan = [("random", seed) for seed in range(evaluation.BATCH_EPISODES + 5)]

    def stand_still(obs, state, starts):
        return np.zeros((len(obs), 2)), None

    results = run_episodes(stand_still, "base", plan, max_steps=20)
    assert len(results) == len(plan) and {r.outcome for r in results} == {"timeout"}
    env = DollyInEnv(task="base", max_steps=20)
    for index in (0, evaluation.BATCH_EPISODES, len(plan) - 1):  # both batches meet their own seeds
        expected = run_episode(env, stand_still, seed=plan[index][1], start="random")[0]
        assert results[index].episode_return == pytest.approx(expected.episode_return, abs=1e-9)
        assert results[index].final_x == pytest.approx(expected.final_x, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(("task", "steps", "seed"), [("base", 40_960, 2)])
def test_ppo_learns_on_the_batched_env(task, steps, seed, tmp_path):
    """A short PPO run through the learner a job uses, on the env it builds by default.

    Measured (docs/training.md, "The suite's learning tests"): this seed completes 95% of
    the shots from 30,720 steps and all of them at 40,960 (return -11.6, a random policy
    -69.2 and none); seed 1 learns as late, seed 0 only after 50k. Longer runs (Base at
    100k steps, return 4.5; Full at 150k, -14.0) are in docs/training.md, the presets'
    budgets in docs/results.md (Table I): runs of that size belong to the experiment.
    The thresholds are BC's (tests/worker/test_training.py). Full control's learning
    test is GAIL's (tests/worker/test_gail.py), which trains on the same env."""
    from worker.algorithms import make_learner
    from worker.context import JobContext

    config = TrainConfig(algo="ppo", task=task, total_timesteps=steps, seed=seed, checkpoint_every=10**9)
    learner = make_learner(config, JobContext(job_id=0, workdir=tmp_path, queue=None))
    learner.train()
    assert isinstance(learner.model.get_env().unwrapped, BatchedDollyInVecEnv)
    plan = EvalConfig(episodes=20, per_canonical_start=4)
    learned = evaluate(lambda: sb3_policy_callable(learner.policy), task, plan)["overall"]
    rng = np.random.default_rng(0)
    size = 2 if task == "base" else 4
    random = evaluate(lambda: lambda obs, s, e: (rng.uniform(-1, 1, (len(obs), size)), None), task, plan)["overall"]
    assert learned["mean_return"] > random["mean_return"] + 40
    assert learned["success_rate"] >= 0.7 > random["success_rate"]
