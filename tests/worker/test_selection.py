"""Best-policy selection: a run that drifts off the mark ends with the policy that framed."""

from __future__ import annotations

import pytest
import torch

from app.jobs.learners import BCConfig, PPOConfig
from app.jobs.scoring import SelectionConfig
from app.jobs.train import TrainConfig
from robot.envs.vec_env import BatchedDollyInVecEnv
from worker.algorithms.bc import make_bc
from worker.algorithms.ppo import make_ppo
from worker.algorithms.selection import BEST_POLICY_FILE, BestPolicySelection
from worker.evaluation import evaluate, sb3_policy_callable


@pytest.fixture(scope="module")
def framing_policy(paper_demos, tmp_path_factory):
    """A policy that frames Full's shots: the GAIL default's BC warm start (10 epochs)."""
    venv = BatchedDollyInVecEnv(2, task="full")
    model = make_ppo(venv, PPOConfig(), seed=0)
    make_bc(model.policy, paper_demos["full"], BCConfig(), seed=0, log_dir=tmp_path_factory.mktemp("bc")).train(
        n_epochs=10, progress_bar=False, log_interval=10**9
    )
    venv.close()
    return model.policy


def _drift(policy) -> None:
    """What a drifted run ends with: the action head zeroed, so the robot never moves."""
    with torch.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()


def test_a_run_that_loses_the_shot_ends_with_the_policy_that_framed_it(framing_policy, tmp_path):
    config = TrainConfig(algo="gail", task="full", dataset_version=1)
    selection = BestPolicySelection(config)
    assert selection.due(50_000) and not selection.due(49_999)
    scored = selection.consider(50_000, framing_policy)
    assert scored["framed_rate"] >= 0.9, scored
    assert not selection.due(99_999)
    kept = {name: value.clone() for name, value in framing_policy.state_dict().items()}

    _drift(framing_policy)
    summary = selection.finish(100_000, framing_policy)

    assert summary is not None and summary["chosen_steps"] == 50_000
    assert [point["steps"] for point in summary["history"]] == [50_000, 100_000]
    assert summary["history"][1]["framed_rate"] == 0.0  # the drifted policy, scored too
    assert summary["last_policy"]["steps"] == 100_000 and summary["last_policy"]["framed_rate"] == 0.0
    for name, value in framing_policy.state_dict().items():
        torch.testing.assert_close(value, kept[name])  # the best weights are back
    reported = evaluate(lambda: sb3_policy_callable(framing_policy), "full", config.eval)["overall"]
    assert reported["framed_rate"] >= 0.9  # on the evaluation's own episodes, never selected on


def test_the_choice_survives_a_checkpoint_and_a_resume(framing_policy, tmp_path):
    config = TrainConfig(algo="ppo", task="full")
    first = BestPolicySelection(config)
    first.consider(50_000, framing_policy)
    state = first.save(tmp_path)
    assert (tmp_path / BEST_POLICY_FILE).exists()

    resumed = BestPolicySelection(config)
    resumed.restore(tmp_path, state)
    assert resumed.best == first.best and resumed.history == first.history
    assert not resumed.due(60_000) and resumed.due(100_000)  # the schedule carries on
    best = {name: value.clone() for name, value in framing_policy.state_dict().items()}
    _drift(framing_policy)
    summary = resumed.finish(100_000, framing_policy)
    assert summary is not None and summary["chosen_steps"] == 50_000
    for name, value in framing_policy.state_dict().items():
        torch.testing.assert_close(value, best[name])


def test_selection_off_ends_with_the_last_policy(framing_policy):
    config = TrainConfig(algo="ppo", task="full", selection=SelectionConfig(every=None))
    selection = BestPolicySelection(config)
    assert not selection.due(10**6)
    assert selection.finish(10**6, framing_policy) is None
