"""The learners' building blocks: the fixed horizon for GAIL, the export, learning itself."""

from __future__ import annotations

import numpy as np
import pytest

from robot.envs.dolly_in import DollyInEnv
from worker.algorithms.horizon import ShotEndIsTruncation


def drive_until_the_end(env, action) -> tuple[bool, bool, dict]:
    env.reset(seed=0)
    for _ in range(400):
        _, _, terminated, truncated, info = env.step(np.array(action))
        if terminated or truncated:
            return terminated, truncated, info
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("failures_too", [True, False])
def test_episode_ends_reach_gails_generator_as_truncations(failures_too):
    env = ShotEndIsTruncation(DollyInEnv(task="base", start="P3"), failures_too=failures_too)
    terminated, truncated, info = drive_until_the_end(env, [1.0, 0.0])  # straight in: the shot completes
    assert info["outcome"] == "success" and truncated and not terminated
    terminated, truncated, info = drive_until_the_end(env, [0.0, 1.0])  # spin: the subject is lost
    assert info["outcome"] == "subject_lost"
    assert (truncated, terminated) == ((True, False) if failures_too else (False, True))


@pytest.mark.parametrize("algo", ["ppo", "td3", "bc"])
def test_the_onnx_export_matches_sb3_predict(algo, tmp_path):
    from stable_baselines3 import PPO, TD3
    from stable_baselines3.common.policies import ActorCriticPolicy

    from worker.export import export_onnx, parity_holds, parity_observations, parity_report

    env = DollyInEnv(task="full")
    if algo == "ppo":
        policy = PPO("MlpPolicy", env, device="cpu").policy
    elif algo == "td3":
        policy = TD3("MlpPolicy", env, device="cpu").policy
    else:
        policy = ActorCriticPolicy(env.observation_space, env.action_space, lambda _: 1e-3)
    path = export_onnx(policy, tmp_path / "policy.onnx")
    observations = parity_observations("full", 1000)
    report = parity_report(policy, path, observations)
    assert report["onnx_vs_sb3"] <= 1e-5
    assert report["onnx_vs_exact"] <= 1e-5 and parity_holds(report)


def test_parity_tells_float32_rounding_from_a_wrong_export():
    from worker.export import parity_holds

    # Within 1e-5 of SB3: fine. Further, but the graph is the exact function and SB3's own
    # float32 rounding is the difference (TD3's wide nets): fine. Further from the exact
    # function than SB3 is, or far from it: a wrong export.
    assert parity_holds({"onnx_vs_sb3": 8e-6, "onnx_vs_exact": 9e-6, "sb3_vs_exact": 1e-6})
    assert parity_holds({"onnx_vs_sb3": 1.1e-5, "onnx_vs_exact": 4e-6, "sb3_vs_exact": 7e-6})
    assert not parity_holds({"onnx_vs_sb3": 1.1e-5, "onnx_vs_exact": 8e-6, "sb3_vs_exact": 3e-6})
    assert not parity_holds({"onnx_vs_sb3": 0.2, "onnx_vs_exact": 0.2, "sb3_vs_exact": 1e-6})


@pytest.mark.slow
def test_bc_from_expert_demos_beats_a_random_policy_by_a_clear_margin(demo_library, tmp_path):
    """Learning really happens: BC's default 30 epochs on 6 expert demos, scored on the handcrafted reward.

    Measured on torch seeds 0-4 (docs/training.md): 20 epochs is bimodal (two seeds of five
    never finish a shot), 30 completes every shot on all five; the seed is pinned so the
    policy's initial weights do not depend on what ran before in the suite.
    """
    import torch

    from app.jobs.learners import BCConfig
    from app.jobs.scoring import EvalConfig
    from app.studio import Studio
    from worker.algorithms.bc import make_bc, make_policy
    from worker.evaluation import evaluate, sb3_policy_callable

    studio = Studio(demo_library.settings)
    version = studio.datasets.version(demo_library.versions["base"])
    demos = [studio.library.load(d).to_imitation() for d in studio.datasets.demos_of(version)]
    studio.close()
    env = DollyInEnv(task="base")
    torch.manual_seed(0)
    policy = make_policy(env.observation_space, env.action_space, (64, 64), 1e-3)
    config = BCConfig()
    trainer = make_bc(policy, demos, config, seed=0, log_dir=tmp_path / "bc")
    trainer.train(n_epochs=config.n_epochs, progress_bar=False, log_interval=10**9)
    plan = EvalConfig(episodes=20, per_canonical_start=4)
    learned = evaluate(lambda: sb3_policy_callable(policy), "base", plan)["overall"]
    rng = np.random.default_rng(0)
    random = evaluate(lambda: lambda obs, s, e: (rng.uniform(-1, 1, (len(obs), 2)), None), "base", plan)["overall"]
    # Measured (docs/training.md): BC 12.3 to 14.4 with every shot complete, random about -76 and none.
    assert learned["mean_return"] > random["mean_return"] + 40
    assert learned["success_rate"] >= 0.7 > random["success_rate"]


def test_gails_demo_batches_cover_every_transition_once_per_pass():
    from imitation.data import rollout
    from imitation.data.types import Trajectory

    from robot.expert import ScriptedExpert
    from worker.algorithms.gail import ShuffledDemoBatches

    env = DollyInEnv(task="base", start="P3")
    expert, trajectories = ScriptedExpert("base", "none"), []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        observations, actions = [obs], []
        expert.reset()
        while True:
            action = expert.act(obs)
            obs, _, terminated, truncated, _ = env.step(action)
            observations.append(obs)
            actions.append(action)
            if terminated or truncated:
                break
        trajectories.append(Trajectory(np.array(observations), np.array(actions), None, terminal=True))
    transitions = rollout.flatten_trajectories(trajectories)
    batches = ShuffledDemoBatches(trajectories, batch_size=100, seed=0)
    first, second = list(batches), list(batches)
    assert len(first) == len(transitions) // 100 and all(len(batch["obs"]) == 100 for batch in first)
    seen = np.concatenate([batch["obs"] for batch in first])
    assert len(np.unique(seen, axis=0)) == len(seen)  # no transition twice in a pass
    assert not np.array_equal(first[0]["obs"], second[0]["obs"])  # a new order each pass
    for batch in first[:2]:  # each row is one transition: its action and next observation belong to it
        for obs, act, next_obs in zip(batch["obs"], batch["acts"], batch["next_obs"], strict=True):
            row = np.flatnonzero((transitions.obs == obs).all(axis=1))[0]
            np.testing.assert_array_equal(transitions.acts[row], act)
            np.testing.assert_array_equal(transitions.next_obs[row], next_obs)
    with pytest.raises(ValueError, match="fewer than a batch"):
        ShuffledDemoBatches(trajectories, batch_size=10**6, seed=0)


@pytest.mark.slow
def test_a_shot_beyond_the_dolly_in_is_learnt_from_demos_of_it(tmp_path):
    """The dolly-out, learnt by the learner a BC job runs from 25 scripted demos of it
    (P1..P5, as `dolly experiment paper --shot dolly_out` records them), scored on the
    dolly-out's own end (the subject down to 3%) and framing. Ten epochs (GAIL's warm
    start; BC's default is 30) keep it short. Measured on torch seeds 0-4 (40 shots each):
    framed 100, 88, 100, 100 and 85%; the seed is pinned. GAIL, the method, is measured
    per shot in docs/results.md ("Shots beyond dolly-in")."""
    from imitation.data.types import TrajectoryWithRew

    from app.jobs.learners import BCConfig
    from app.jobs.scoring import EvalConfig
    from app.jobs.train import TrainConfig
    from robot.evaluation import run_episode
    from robot.expert import ScriptedExpert, make_expert
    from worker.algorithms import make_learner
    from worker.context import JobContext
    from worker.evaluation import evaluate, sb3_policy_callable

    env = DollyInEnv(task="full", shot="dolly_out")
    demos = []
    for index in range(25):
        expert = make_expert("full", seed=7 + index, shot="dolly_out")
        _, trace = run_episode(env, expert, seed=7 + index, start=("P1", "P2", "P3", "P4", "P5")[index % 5])
        demos.append(
            TrajectoryWithRew(
                obs=np.array(trace.observations),
                acts=np.array(trace.actions),
                infos=None,
                terminal=True,
                rews=np.array(trace.rewards, dtype=float),
            )
        )
    env.close()
    plan = EvalConfig(episodes=40, per_canonical_start=8)
    config = TrainConfig(
        algo="bc",
        task="full",
        shot="dolly_out",
        seed=0,
        dataset_version=1,
        total_timesteps=1,
        bc=BCConfig(n_epochs=10),
        eval=plan,
    )
    learner = make_learner(config, JobContext(job_id=0, workdir=tmp_path / "job", queue=None), demos)
    learner.train()
    learned = evaluate(lambda: sb3_policy_callable(learner.policy), "full", config.eval, task_config=config.task_config)
    assert learned["overall"]["framed_rate"] >= 0.9, learned["overall"]["outcomes"]
    assert learned["overall"]["mean_final_area"] <= 3.0  # it backed away to the dolly-out's mark
    expert_figures = evaluate(
        lambda: ScriptedExpert("full", "steady", seed=0, shot="dolly_out"),
        "full",
        config.eval,
        task_config=config.task_config,
    )
    assert learned["overall"]["mean_return"] >= 0.9 * expert_figures["overall"]["mean_return"]
