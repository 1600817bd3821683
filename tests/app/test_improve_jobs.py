"""Improve jobs through the API: what is checked before one is queued (nothing is on bad
input), what the Policies page is offered to improve a policy with, and the lineage an
improved policy shows."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.library.datasets import DatasetCreate


@pytest.fixture
def versions(studio, add_demo, expert_takes) -> dict[str, int]:
    """Dataset versions: base takes, full takes, one corrected base rollout of policy 1
    (10 steps driven by the person), one base rollout of policy 1 never taken over."""
    made = {}
    for name, task in (("base", "base"), ("full", "full")):
        ids = [add_demo(task, i).id for i in range(2)]
        made[name] = studio.datasets.create(DatasetCreate(name=name, demo_ids=ids))[1].id
    take = expert_takes["base"][0]
    for name, driven in (("corrections", 10), ("untouched", 0)):
        flags = np.zeros(len(take), dtype=bool)
        flags[:driven] = True
        rollout = studio.library.add(replace(take, meta={**take.meta, "policy_id": 1}, intervention=flags), "base")
        made[name] = studio.datasets.create(DatasetCreate(name=name, demo_ids=[rollout.id]))[1].id
    return made


@pytest.fixture
def parents(studio, versions) -> dict[str, int]:
    return {
        algo: studio.policies.create(algo=algo, task="base", dataset_version_id=versions["base"]).id
        for algo in ("bc", "ppo")
    }


def improve(policy_id, dataset_version, **config) -> dict:
    return {"kind": "improve", "policy_id": policy_id, "dataset_version": dataset_version, "config": config}


def test_an_improve_job_is_queued_with_its_whole_config(client, versions, parents):
    response = client.post("/api/jobs", json=improve(parents["bc"], versions["corrections"], bc={"n_epochs": 2}))
    assert response.status_code == 201, response.text
    job = response.json()
    assert (job["kind"], job["status"]) == ("improve", "queued")
    assert job["config"]["parent_policy_id"] == parents["bc"]
    assert job["config"]["dataset_version_id"] == versions["corrections"]
    assert (job["config"]["method"], job["config"]["bc"]["n_epochs"]) == ("bc", 2)


def test_a_bad_improve_job_answers_4xx_saying_why_and_queues_nothing(client, versions, parents):
    bc, ppo, corrections, full = parents["bc"], parents["ppo"], versions["corrections"], versions["full"]
    cases = [
        (improve(999, corrections), 404, "no policy 999"),
        (improve(bc, 999), 404, "no dataset version 999"),
        (improve(bc, corrections, base_dataset_version_id=999), 404, "no dataset version 999"),
        # Another task's demos: a conflict with the dataset, as for a train job.
        (improve(bc, full), 409, "holds full demos, not base"),
        (improve(bc, corrections, base_dataset_version_id=full), 409, "holds full demos, not base"),
        (improve(ppo, corrections, method="gail"), 422, "GAIL continues only a GAIL or BC policy"),
        (improve(bc, versions["untouched"]), 422, "holds no correction"),
        (improve(bc, corrections, method="gail", gail_timesteps=100), 422, "config.gail_timesteps: GAIL needs"),
    ]
    for body, status, says in cases:
        response = client.post("/api/jobs", json=body)
        assert (response.status_code, says in response.json()["detail"]) == (status, True), (body, response.text)
    assert client.get("/api/jobs").json()["total"] == 0


def test_corrections_without_a_takeover_answer_422_and_queue_nothing(client, versions, parents):
    # The base version holds takes a person drove alone: no intervention data, nothing corrected.
    response = client.post("/api/jobs", json=improve(parents["bc"], versions["base"]))
    assert response.status_code == 422, response.text
    assert response.json()["detail"] == (
        f"dataset version {versions['base']} holds no correction: no rollout of a policy that a person took over "
        "(takes a person drove alone can be the base: config.base_dataset_version_id)"
    )
    assert client.get("/api/jobs").json()["total"] == 0
    # As the base, beside real corrections, the same takes are welcome.
    body = improve(parents["bc"], versions["corrections"], base_dataset_version_id=versions["base"])
    assert client.post("/api/jobs", json=body).status_code == 201


def test_a_wrongly_typed_improve_field_answers_422_naming_it_and_queues_nothing(client, versions, parents):
    good = improve(parents["bc"], versions["corrections"])
    cases = [
        ({"policy_id": str(parents["bc"])}, ["body", "policy_id"]),
        ({"policy_id": True}, ["body", "policy_id"]),
        ({"dataset_version": str(versions["corrections"])}, ["body", "dataset_version"]),
        ({"dataset_version": float(versions["corrections"])}, ["body", "dataset_version"]),
        ({"seed": True}, ["body", "seed"]),
        ({"seed": "0"}, ["body", "seed"]),
        ({"config": {"bc": {"n_epochs": True}}}, ["body", "config", "bc", "n_epochs"]),
        ({"config": {"torch_threads": "1"}}, ["body", "config", "torch_threads"]),
        ({"config": {"base_dataset_version_id": True}}, ["body", "config", "base_dataset_version_id"]),
        ({"config": {"method": "gail", "gail_timesteps": 4096.0}}, ["body", "config", "gail_timesteps"]),
    ]
    for change, loc in cases:
        response = client.post("/api/jobs", json={**good, **change})
        assert response.status_code == 422, (change, response.text)
        assert loc in [error["loc"] for error in response.json()["detail"]], (change, response.text)
    assert client.get("/api/jobs").json()["total"] == 0
    # An integer where a number is expected is a number, as in JSON.
    response = client.post("/api/jobs", json={**good, "config": {"bc": {"learning_rate": 1, "ent_weight": 0}}})
    assert response.status_code == 201, response.text
    assert response.json()["config"]["bc"]["learning_rate"] == 1


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        ({"kind": "improve", "dataset_version": 1}, ["body", "policy_id"]),
        ({"kind": "improve", "policy_id": 1}, ["body", "dataset_version"]),
        ({**improve(1, 1), "algo": "bc"}, ["body", "algo"]),
        (improve(1, 1, method="dagger"), ["body", "config", "method"]),
        (improve(1, 1, seed=3), ["body", "config", "seed"]),
        (improve(1, 1, bc={"n_epochs": 0}), ["body", "config", "bc", "n_epochs"]),
        (improve(1, 1, gail_timesteps="8"), ["body", "config", "gail_timesteps"]),
    ],
)
def test_a_bad_improve_request_answers_422_naming_the_field(client, body, loc):
    response = client.post("/api/jobs", json=body)
    assert response.status_code == 422, response.text
    assert loc in [error["loc"] for error in response.json()["detail"]]


def test_the_datasets_to_improve_a_policy_with_say_what_they_hold_of_corrections(client, versions, parents):
    items = client.get(f"/api/policies/{parents['bc']}/correction-datasets").json()["items"]
    by_name = {item["name"]: item for item in items}
    assert [item["name"] for item in items] == ["untouched", "corrections", "base"]  # newest first; no full
    assert (by_name["corrections"]["corrected_demos"], by_name["corrections"]["corrected_steps"]) == (1, 10)
    assert by_name["corrections"]["corrected_demos_of_policy"] == int(parents["bc"] == 1)
    assert by_name["untouched"]["corrected_demos"] == 0 and by_name["base"]["corrected_demos"] == 0
    assert client.get("/api/policies/999/correction-datasets").status_code == 404


def test_an_improved_policy_shows_its_parent_and_lineage(client, studio, versions, parents):
    lineage = {
        "parent_policy_id": parents["bc"],
        "dataset_version_ids": [versions["base"], versions["corrections"]],
        "method": "bc",
        "corrected_steps": 10,
        "base_steps": 600,
    }
    child = studio.policies.create(algo="bc", task="base", parent_policy_id=parents["bc"], lineage=lineage)
    shown = client.get(f"/api/policies/{child.id}").json()
    assert (shown["parent_policy_id"], shown["lineage"]) == (parents["bc"], lineage)
    listed = {p["id"]: p for p in client.get("/api/policies").json()["items"]}
    assert listed[child.id]["lineage"] == lineage
    assert (listed[parents["bc"]]["parent_policy_id"], listed[parents["bc"]]["lineage"]) == (None, None)


def test_improving_an_improved_policy_keeps_every_earlier_rounds_data(studio, versions, parents, expert_takes):
    from app.jobs.improve import ImproveConfig, plan_improve

    earlier = {"parent_policy_id": parents["bc"], "method": "bc", "corrected_steps": 0, "base_steps": 0}
    earlier["dataset_version_ids"] = [versions["base"], versions["untouched"]]
    child = studio.policies.create(algo="bc", task="base", dataset_version_id=versions["untouched"], lineage=earlier)
    plan = plan_improve(studio, ImproveConfig(parent_policy_id=child.id, dataset_version_id=versions["corrections"]))
    assert plan.base_version_ids == [versions["base"], versions["untouched"]]
    # The base takes whole; the rollout nobody took over gives nothing; the new corrections their 10 steps.
    assert (plan.corrected_steps, plan.base_steps) == (10, sum(len(take) for take in expert_takes["base"][:2]))
