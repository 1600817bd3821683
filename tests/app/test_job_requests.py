"""A job request's fields are typed strictly, whatever its kind: `"1"` is no id, `true` no
seed, `4096.0` no step count (an integer is still a number). Refused requests answer 422
naming the field, and nothing is queued. Checked through the API, and in-process, where
`dolly train` and the experiments build their requests."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from app.jobs.submit import JobRequest

PPO = {"kind": "train", "algo": "ppo", "task": "base", "total_timesteps": 4096}

WRONGLY_TYPED = [
    ({**PPO, "seed": "1"}, ("seed",)),
    ({**PPO, "seed": True}, ("seed",)),
    ({**PPO, "total_timesteps": "4096"}, ("total_timesteps",)),
    ({**PPO, "total_timesteps": 4096.0}, ("total_timesteps",)),
    ({**PPO, "dataset_version": True}, ("dataset_version",)),
    ({**PPO, "config": {"n_envs": True}}, ("config", "n_envs")),
    ({**PPO, "config": {"ppo": {"n_epochs": "5"}}}, ("config", "ppo", "n_epochs")),
    ({"kind": "eval", "policy_id": "1"}, ("policy_id",)),
    ({"kind": "eval", "policy_id": True}, ("policy_id",)),
    ({"kind": "eval", "task": "base", "config": {"eval": {"seed": False}}}, ("config", "eval", "seed")),
    ({"kind": "experiment", "config": {"seeds": True}}, ("config", "seeds")),
    ({"kind": "improve", "policy_id": "1", "dataset_version": 1}, ("policy_id",)),
    ({"kind": "improve", "policy_id": True, "dataset_version": 1}, ("policy_id",)),
    ({"kind": "improve", "policy_id": 1, "dataset_version": "1"}, ("dataset_version",)),
    ({"kind": "improve", "policy_id": 1, "dataset_version": 1, "seed": False}, ("seed",)),
]


@pytest.mark.parametrize(("body", "loc"), WRONGLY_TYPED)
def test_a_wrongly_typed_field_is_no_request(body, loc):
    with pytest.raises(ValidationError) as refused:
        JobRequest.model_validate(body)
    assert loc in [error["loc"] for error in refused.value.errors()]


def test_a_wrongly_typed_field_answers_422_naming_it_and_queues_nothing(client):
    for body, loc in WRONGLY_TYPED:
        response = client.post("/api/jobs", json=body)
        assert response.status_code == 422, (body, response.text)
        assert ["body", *loc] in [error["loc"] for error in response.json()["detail"]], (body, response.text)
    assert client.get("/api/jobs").json()["total"] == 0


GIVEN_TWICE = [
    ({**PPO, "config": {"algo": None}}, ("config", "algo")),
    ({**PPO, "config": {"seed": 3}}, ("config", "seed")),
    ({**PPO, "config": {"total_timesteps": 2048}}, ("config", "total_timesteps")),
    ({"kind": "experiment", "config": {"train_overrides": {"seed": 1}}}, ("config", "train_overrides", "seed")),
]


@pytest.mark.parametrize(("body", "loc"), GIVEN_TWICE)
def test_a_field_given_beside_config_is_not_given_in_it_too(body, loc):
    # The request's own field wins: one in `config` too would be dropped unread.
    with pytest.raises(ValidationError) as refused:
        JobRequest.model_validate(body)
    assert loc in [error["loc"] for error in refused.value.errors()]


def test_a_budget_in_config_stands_when_none_is_given_beside(client):
    body = {"algo": "ppo", "task": "base", "preset": "quick", "config": {"total_timesteps": 4096}}
    response = client.post("/api/jobs", json=body)
    assert response.status_code == 201, response.text
    assert response.json()["config"]["total_timesteps"] == 4096


def test_an_integer_where_a_number_is_expected_is_a_number(client):
    body = {**PPO, "config": {"ppo": {"learning_rate": 1, "ent_coef": 0, "gamma": 1}}}
    assert JobRequest.model_validate(body).config == body["config"]
    response = client.post("/api/jobs", json=body)
    assert response.status_code == 201, response.text
    assert response.json()["config"]["ppo"]["learning_rate"] == 1
    assert client.get("/api/jobs").json()["total"] == 1


def test_an_experiment_request_takes_every_field_of_the_job_but_the_command_line_s():
    from dataclasses import fields

    from app.jobs.experiment import ExperimentConfig, ExperimentJobConfig

    stored = {f.name for f in fields(ExperimentConfig)}
    assert set(ExperimentJobConfig.model_fields) == stored - {"algo_overrides", "preset"}
