"""Training jobs end to end: the REST API queues, a real `dolly worker` process trains."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import onnxruntime
import pytest

from tests.worker.conftest import TINY, finished, wait_for_job


def request(algo: str, versions: dict, task: str = "base", steps: int = 4096, **config) -> dict:
    body = {
        "kind": "train",
        "algo": algo,
        "task": task,
        "total_timesteps": steps,
        "seed": 1,
        "config": {**TINY, **config},
    }
    if algo in ("gail", "bc"):
        body["dataset_version"] = versions[task]
    return body


@pytest.mark.slow
def test_tiny_gail_ppo_and_bc_jobs_train_register_and_export(api, library_copy, start_worker, tmp_path):
    _, versions = library_copy
    jobs = {}
    for algo in ("gail", "ppo", "bc"):
        response = api.post("/api/jobs", json=request(algo, versions))
        assert response.status_code == 201, response.text
        assert response.json()["status"] == "queued"
        jobs[algo] = response.json()["id"]
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    # One worker for the three train jobs and the three evaluations queued after them: it
    # waits for the evaluations (a worker that exits when idle could leave before the last).
    worker = start_worker("--max-jobs", "6", TMPDIR=str(scratch))
    evals = {}
    for algo, job_id in jobs.items():
        job = wait_for_job(api, job_id, finished)
        assert job["status"] == "succeeded", (algo, job["error"], api.get(f"/api/jobs/{job_id}/logs").json()[-3:])
        assert job["attempts"] == 1 and job["progress"] == 1.0 and job["policy_id"]

        policy = api.get(f"/api/policies/{job['policy_id']}").json()
        assert (policy["algo"], policy["task"], policy["job_id"]) == (algo, "base", job_id)
        overall = policy["metrics"]["overall"]
        assert policy["metrics"]["episodes"] == 6 and len(overall["episode_returns"]) == 6
        assert set(policy["metrics"]["by_start"]) == {"left", "centre", "right", "random"}
        assert policy["metrics"]["onnx_parity_max_abs_error"] <= 1e-5

        onnx = api.get(f"/api/policies/{policy['id']}/onnx")
        assert hashlib.sha256(onnx.content).hexdigest() == onnx.headers["x-content-sha256"]
        contract = api.get(f"/api/policies/{policy['id']}/contract").json()
        assert contract["onnx"]["sha256"] == onnx.headers["x-content-sha256"]
        assert contract["observation"]["fields"][:4] == ["x_error", "y_error", "area_error", "visible"]
        assert contract["action"]["fields"] == ["throttle", "steering"] and contract["control_hz"] == 30

        metrics = api.get(f"/api/jobs/{job_id}/metrics").json()["points"]
        assert metrics, "the job reported no learning curve"
        logs = [line["message"] for line in api.get(f"/api/jobs/{job_id}/logs").json()]
        assert any("ONNX parity" in line for line in logs)
        if algo in ("gail", "ppo"):
            # The run kept the best of the policies scored every 2,048 steps, the last included.
            selection = policy["metrics"]["selection"]
            scored = [int(point["steps"]) for point in selection["history"]]
            assert len(scored) >= 2 and scored[-1] >= 4096 and selection["chosen_steps"] in scored
            assert ("last_policy" in selection) == (selection["chosen_steps"] != scored[-1])
        if algo == "gail":
            assert "disc_loss" in metrics[-1]["values"] and "disc_acc" in metrics[-1]["values"]
            # The ablation: the BC warm start alone, evaluated before GAIL's first step.
            warm = policy["metrics"]["warm_start"]
            assert warm["epochs"] == 10 and 0 <= warm["framed_rate"] <= warm["success_rate"] <= 1
            assert any(line.startswith("the warm start alone: framed") for line in logs)

        # Each kind of policy evaluates again from its stored file (BC's is a policy file,
        # which torch's weights-only loading refuses without the types it holds).
        body = {"kind": "eval", "policy_id": policy["id"], "config": {"eval": TINY["eval"]}}
        evals[algo] = api.post("/api/jobs", json=body).json()["id"]
    for algo, job_id in evals.items():
        job = wait_for_job(api, job_id, finished)
        assert job["status"] == "succeeded", (algo, job["error"])
    worker.wait(timeout=60)
    assert worker.returncode == 0
    # The libraries' loggers kept their folders in the jobs' own: a studio trains many jobs,
    # and a folder left in /tmp by each one adds up.
    assert not [p.name for p in scratch.iterdir() if p.name.startswith(("SB3-", "imitation-"))]


@pytest.mark.both_databases
def test_bad_configs_are_refused_and_nothing_is_queued(api, library_copy):
    _, versions = library_copy
    bad = [
        ({"algo": "sac", "task": "base"}, 422),
        ({"algo": "ppo", "task": "tracking"}, 422),
        ({"algo": "gail", "task": "base"}, 422),  # GAIL needs demos
        ({"algo": "gail", "task": "base", "dataset_version": 9999}, 404),
        ({"algo": "bc", "task": "full", "dataset_version": versions["base"]}, 409),  # demos of another task
        ({"algo": "ppo", "task": "base", "total_timesteps": 0}, 422),
        ({"algo": "ppo", "task": "base", "config": {"learning_rat": 0.1}}, 422),
        ({"algo": "ppo", "task": "base", "config": {"ppo": {"batch": 3}}}, 422),
        ({"algo": "ppo", "task": "base", "colour": "red"}, 422),
        ({"kind": "eval", "policy_id": 4242}, 404),
    ]
    for body, status in bad:
        response = api.post("/api/jobs", json=body)
        assert response.status_code == status, (body, response.text)
        assert response.json()["detail"]
    assert api.get("/api/jobs").json()["total"] == 0
    assert api.get("/api/jobs/77").status_code == 404
    assert api.post("/api/jobs/77/cancel").status_code == 404


@pytest.mark.both_databases
def test_cancel_a_queued_and_a_running_job(api, library_copy, start_worker):
    _, versions = library_copy
    queued = api.post("/api/jobs", json=request("ppo", versions, steps=10**6)).json()
    cancelled = api.post(f"/api/jobs/{queued['id']}/cancel").json()
    assert cancelled["status"] == "cancelled"
    assert api.post(f"/api/jobs/{queued['id']}/cancel").status_code == 409  # finished already

    running = api.post("/api/jobs", json=request("ppo", versions, steps=10**6)).json()
    start_worker("--exit-when-idle")
    wait_for_job(api, running["id"], lambda j: j["status"] == "running" and j["timesteps_done"] > 0)
    api.post(f"/api/jobs/{running['id']}/cancel")
    asked = time.monotonic()
    job = wait_for_job(api, running["id"], finished, timeout_s=120)
    assert job["status"] == "cancelled" and time.monotonic() - asked < 60  # at its next check, not at the end
    assert job["policy_id"] is None and api.get("/api/policies").json()["total"] == 0


@pytest.mark.slow
def test_onnx_policy_matches_sb3_predict_on_1000_observations(api, library_copy, start_worker, tmp_path):
    from stable_baselines3 import TD3

    from worker.export import parity_observations

    _, versions = library_copy
    job = api.post(
        "/api/jobs",
        json=request("td3", versions, task="full", steps=1500, td3={"learning_starts": 500, "buffer_size": 5000}),
    ).json()
    start_worker("--exit-when-idle")
    done = wait_for_job(api, job["id"], finished)
    assert done["status"] == "succeeded", done["error"]
    model = tmp_path / "model.zip"
    model.write_bytes(api.get(f"/api/policies/{done['policy_id']}/model").content)
    onnx = api.get(f"/api/policies/{done['policy_id']}/onnx").content
    observations = parity_observations("full", 1000, seed=3)
    session = onnxruntime.InferenceSession(onnx, providers=["CPUExecutionProvider"])
    ours = session.run(["action"], {"obs": observations})[0]
    theirs, _ = TD3.load(str(model), device="cpu").predict(observations, deterministic=True)
    assert ours.shape == (1000, 4)
    assert np.max(np.abs(ours - theirs)) <= 1e-5


def test_the_expert_is_evaluated_the_same_way(api, start_worker):
    job = api.post("/api/jobs", json={"kind": "eval", "task": "base", "config": {"eval": TINY["eval"]}}).json()
    start_worker("--exit-when-idle")
    done = wait_for_job(api, job["id"], finished)
    assert done["status"] == "succeeded", done["error"]
    metrics = done["artifacts"]["metrics"]
    assert metrics["overall"]["success_rate"] == 1.0 and metrics["episodes"] == 6
    json.dumps(metrics)  # stored as plain JSON


@pytest.mark.slow
def test_an_experiment_job_runs_its_runs_and_writes_the_report(api, start_worker):
    config = {
        "total_timesteps": 2048,
        "seeds": 1,
        "demos_per_level": 2,
        "algos": ["ppo"],
        "diversity": [],
        "eval_episodes": 3,
        "train_overrides": {k: v for k, v in TINY.items() if k != "eval"},
    }
    job = api.post("/api/jobs", json={"kind": "experiment", "task": "base", "config": config})
    assert job.status_code == 201, job.text
    start_worker("--exit-when-idle")
    done = wait_for_job(api, job.json()["id"], finished)
    assert done["status"] == "succeeded", done["error"]
    report = done["artifacts"]["report"]
    text = Path(report).read_text()
    assert "PPO (handcrafted reward)" in text and "Expert (scripted, steady operator)" in text
    assert "| framed | completed |" in text  # the framed rate is the headline, completion beside it
    expert_row = next(line for line in text.splitlines() if line.startswith("| Expert"))
    assert expert_row.split(" | ")[2] == "100%"  # the expert frames every shot
    jobs = api.get("/api/jobs").json()["items"]
    assert {j["kind"] for j in jobs} == {"experiment", "train", "eval"}
    assert all(j["status"] == "succeeded" for j in jobs)
    assert api.post("/api/jobs", json={"kind": "experiment", "config": {"colour": 1}}).status_code == 422
