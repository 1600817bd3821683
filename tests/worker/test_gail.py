"""GAIL's parts: what the discriminator sees, the warm-up rounds, the warm start's ablation,
and a short run that learns (the runs that frame every shot are in docs/training.md)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robot.envs.vec_env import BatchedDollyInVecEnv
from robot.spaces import OBSERVATION_FIELDS
from worker.algorithms.discriminator import DiscriminatorLogit, make_discriminator, scene_fields


def _transitions(task: str, count: int = 64, seed: int = 0) -> tuple[torch.Tensor, ...]:
    rng = np.random.default_rng(seed)
    width = len(OBSERVATION_FIELDS[task])
    state = torch.as_tensor(rng.uniform(-1, 1, (count, width)), dtype=torch.float32)
    action = torch.as_tensor(rng.uniform(-1, 1, (count, 4 if task == "full" else 2)), dtype=torch.float32)
    return state, action, state.clone(), torch.zeros(count)


@pytest.mark.parametrize("task", ["base", "full"])
def test_the_scene_discriminator_ignores_the_sticks_and_sees_the_shot(task):
    env = BatchedDollyInVecEnv(1, task=task)
    net = make_discriminator(env.observation_space, env.action_space, task, "scene", (16, 16))
    net.eval()
    state, action, next_state, done = _transitions(task)
    before = net(state, action, next_state, done)

    sticks = state.clone()
    prev = [i for i, name in enumerate(OBSERVATION_FIELDS[task]) if name.startswith("prev_")]
    sticks[:, prev] = -sticks[:, prev]
    assert torch.equal(net(sticks, -action, sticks, done), before)  # other sticks, same scene

    framing = state.clone()
    framing[:, OBSERVATION_FIELDS[task].index("x_error")] += 0.5
    assert not torch.allclose(net(framing, action, framing, done), before)
    assert len(scene_fields(task)) == len(OBSERVATION_FIELDS[task]) - len(prev)


def test_imitations_discriminator_sees_the_action_and_the_obs_one_does_not():
    env = BatchedDollyInVecEnv(1, task="full")
    state, action, next_state, done = _transitions("full")
    with_action = make_discriminator(env.observation_space, env.action_space, "full", "obs_action", (16, 16)).eval()
    assert not torch.allclose(
        with_action(state, -action, next_state, done), with_action(state, action, next_state, done)
    )
    without = make_discriminator(env.observation_space, env.action_space, "full", "obs", (16, 16)).eval()
    assert torch.equal(without(state, -action, next_state, done), without(state, action, next_state, done))
    with pytest.raises(ValueError, match="disc_inputs"):
        make_discriminator(env.observation_space, env.action_space, "full", "pixels", (16, 16))


def test_the_generators_reward_is_the_discriminators_logit_without_touching_its_normaliser():
    env = BatchedDollyInVecEnv(1, task="full")
    net = make_discriminator(env.observation_space, env.action_space, "full", "scene", (16, 16))
    net.train()
    state, action, next_state, done = _transitions("full")
    reward = DiscriminatorLogit(net)
    normaliser = {k: v.clone() for k, v in net.state_dict().items()}
    paid = reward.predict_processed(state.numpy(), action.numpy(), next_state.numpy(), done.numpy())
    assert net.training  # back in training mode
    for key, value in net.state_dict().items():
        assert torch.equal(value, normaliser[key]), key  # the running mean did not move
    net.eval()
    np.testing.assert_allclose(paid, net(state, action, next_state, done).detach().numpy(), rtol=1e-6)


def _venv_paying(reward: float, task: str = "full", num_envs: int = 4):
    from imitation.rewards.reward_wrapper import RewardVecEnvWrapper

    from app.jobs.train import TrainConfig
    from worker.algorithms.common import make_venv

    config = TrainConfig(algo="ppo", task=task, n_envs=num_envs)
    venv = make_venv(config, 0, shot_ends="truncate_success")
    return RewardVecEnvWrapper(venv, lambda obs, acts, next_obs, dones: np.full(len(obs), reward))


@pytest.mark.parametrize(("paid", "at_failure"), [(-0.5, -0.5 - 0.5 * 99), (0.5, 0.5)])
def test_a_failed_shot_costs_its_last_reward_for_ever_after_and_never_pays(paid, at_failure):
    from worker.algorithms.horizon import FailureIsAbsorbingVec

    venv = FailureIsAbsorbingVec(_venv_paying(paid), gamma=0.99)
    venv.reset()
    spin = np.tile(np.float32([0.0, 1.0, 1.0, 0.0]), (4, 1))  # turn away: the subject is lost
    ends = []
    for _ in range(200):
        _, rewards, dones, infos = venv.step(spin)
        ends += [(infos[i]["outcome"], infos[i]["TimeLimit.truncated"], rewards[i]) for i in np.flatnonzero(dones)]
        assert np.all(rewards[~dones] == paid)  # only the failing step changes
    assert ends and all(outcome == "subject_lost" and not truncated for outcome, truncated, _ in ends)
    np.testing.assert_allclose([r for *_, r in ends], at_failure, rtol=1e-9)


def test_a_completed_shot_is_paid_as_it_is():
    from robot.expert import ScriptedExpert
    from worker.algorithms.horizon import FailureIsAbsorbingVec

    venv = FailureIsAbsorbingVec(_venv_paying(-0.5, task="base", num_envs=2), gamma=0.99)
    obs = venv.reset()
    expert = ScriptedExpert("base", seed=0)
    state = None
    for _ in range(1500):
        actions, state = expert(obs, state, None)
        obs, rewards, dones, infos = venv.step(np.asarray(actions, dtype=np.float32))
        assert np.all(rewards == -0.5)
        if any(infos[i]["outcome"] == "success" for i in np.flatnonzero(dones)):
            break
    else:
        pytest.fail("the expert completed no shot")


def test_each_training_episode_meets_its_own_actuator_offset():
    from worker.algorithms.perturbation import ActuatorOffsetVec

    venv = ActuatorOffsetVec(BatchedDollyInVecEnv(4, task="full", info="full"), magnitude=0.05, seed=1)
    venv.reset()
    first = venv.offsets.copy()
    assert first.shape == (4, 4) and np.all(np.abs(first) <= 0.05) and len(np.unique(first)) == 16
    stick = np.full((4, 4), 0.5, dtype=np.float32)
    obs, _, _, _ = venv.step(stick)
    prev = [i for i, name in enumerate(OBSERVATION_FIELDS["full"]) if name.startswith("prev_")]
    np.testing.assert_allclose(obs[:, prev], stick + first, atol=1e-6)  # what the robot was sent
    offsets_before_end = venv.offsets.copy()
    spin = np.tile(np.float32([0.0, 1.0, 1.0, 0.0]), (4, 1))
    for _ in range(200):
        _, _, dones, _ = venv.step(spin)
        if dones.any():
            break
    ended = np.flatnonzero(dones)
    assert ended.size and np.all(venv.offsets[ended] != offsets_before_end[ended])  # a new episode, a new offset
    kept = np.setdiff1d(np.arange(4), ended)
    np.testing.assert_array_equal(venv.offsets[kept], offsets_before_end[kept])
    with pytest.raises(ValueError, match="magnitude"):
        ActuatorOffsetVec(BatchedDollyInVecEnv(1, task="full"), magnitude=float("nan"))


@pytest.mark.slow
def test_gails_rounds_take_its_warm_start_to_the_experts_return(paper_demos, tmp_path):
    """GAIL's defaults, the learner a job runs, Base control, a pinned seed, 12 rounds.

    In Base the BC warm start completes every shot but slowly (return 4.8 to 8.9 on seeds
    0-2, the expert's 14.59); a dozen GAIL rounds reach the expert's return, so the
    discriminator's reward is what the policy learns from (a GAIL that did not learn
    would end with its warm start). Measured with this test's config (24,576 steps,
    docs/training.md, "The suite's learning tests"): seeds 0, 1, 2 from 4.78, 8.91, 5.28
    to 14.59, 14.67, 14.88, every shot completed. Framing every shot takes longer, in
    both tasks: from 51k steps on every seed (docs/training.md, "GAIL's defaults",
    measured with `scripts/gail_variants.py`: experiment-sized runs, not tests), and at
    the presets' budgets in docs/results.md."""
    from app.jobs.train import TrainConfig
    from robot.expert import ScriptedExpert
    from worker.algorithms import make_learner
    from worker.context import JobContext
    from worker.evaluation import evaluate, sb3_policy_callable

    config = TrainConfig(
        algo="gail", task="base", total_timesteps=24_576, seed=1, dataset_version=1, checkpoint_every=10**9
    )
    learner = make_learner(config, JobContext(job_id=0, workdir=tmp_path, queue=None), paper_demos["base"])
    learner.train()
    warm = learner.warm_start_metrics
    assert warm is not None and warm["epochs"] == 10
    learned = evaluate(lambda: sb3_policy_callable(learner.policy), "base", config.eval)["overall"]
    assert learned["success_rate"] >= 0.95, learned
    assert learned["mean_return"] >= warm["mean_return"] + 3, (warm, learned)
    expert = evaluate(lambda: ScriptedExpert("base", "steady", seed=0), "base", config.eval)["overall"]
    assert learned["mean_return"] >= 0.9 * expert["mean_return"]


def test_a_resumed_gail_job_keeps_its_warm_start_and_its_ablation(paper_demos, tmp_path):
    """Killed after a checkpoint, the job resumes from it: no second warm start, the same
    ablation figures, the actuator offsets and absorbing failures still in place."""
    from app.jobs.train import TrainConfig
    from worker.algorithms import make_learner
    from worker.algorithms.horizon import FailureIsAbsorbingVec
    from worker.context import JobContext

    tiny = {
        "algo": "gail",
        "task": "base",
        "seed": 3,
        "dataset_version": 1,
        "n_envs": 4,
        "checkpoint_every": 1024,
        "ppo": {"n_steps": 128},
        "gail": {"demo_batch_size": 128, "gen_replay_buffer_capacity": 512},
        "eval": {"episodes": 6, "per_canonical_start": 1},
    }
    first = make_learner(
        TrainConfig.from_json({**tiny, "total_timesteps": 2048}),
        JobContext(job_id=0, workdir=tmp_path, queue=None),
        paper_demos["base"],
    )
    first.train()
    assert first.warm_start_metrics is not None

    class Recording(JobContext):
        messages: list[str] = []

        def log(self, message: str, level: str = "info") -> None:
            self.messages.append(message)

    context = Recording(job_id=0, workdir=tmp_path, queue=None)
    again = make_learner(TrainConfig.from_json({**tiny, "total_timesteps": 4096}), context, paper_demos["base"])
    before = {name: p.detach().clone() for name, p in first.gen_algo.policy.named_parameters()}
    again.train()
    assert "resumed from the checkpoint at 2048 steps" in context.messages
    assert not any(m.startswith("warm start") for m in context.messages)  # no second warm start
    assert again.warm_start_metrics == first.warm_start_metrics  # read back from the checkpoint
    assert again.gen_algo.num_timesteps == 4096
    assert isinstance(again.gen_algo.get_env(), FailureIsAbsorbingVec)
    moved = any(not torch.equal(p, before[n]) for n, p in again.gen_algo.policy.named_parameters())
    assert moved  # it trained on from the checkpoint
