"""Many workers on one queue, and the faults a team's deployment meets: a worker killed
mid-job, the PostgreSQL server restarted mid-job. Real `dolly worker` processes, a real
database server on loopback (tests/postgres.py).

The faults meet a tiny PPO run right after one of its checkpoints (RESUMABLE: one every
rollout), the worker frozen while the server goes down, so the outage lands mid-job
whatever the machine's speed; the database comes back once the worker has said it
noticed, not after a fixed time."""

from __future__ import annotations

import re
import signal
import time
from collections import Counter

import pytest

from tests.test_graceful_stop import Output
from tests.worker.conftest import RESUMABLE, finished, frozen, wait_for_checkpoint, wait_for_job
from tests.worker.test_jobs import request

TINY_EVAL = {"episodes": 1, "per_canonical_start": 1}
"""One episode of the scripted expert: a job of a fraction of a second."""
STEPS = 2048
"""A PPO job of four rollouts (RESUMABLE): the faults land after its first checkpoints,
with the rest of the run still ahead."""


@pytest.mark.slow
@pytest.mark.both_databases
def test_four_workers_run_forty_jobs_each_exactly_once(api, start_worker):
    ids = [
        api.post("/api/jobs", json={"kind": "eval", "task": "base", "config": {"eval": TINY_EVAL}}).json()["id"]
        for _ in range(40)
    ]
    workers = [start_worker("--name", f"w{i}", "--exit-when-idle") for i in range(4)]
    outputs = [worker.communicate(timeout=600)[0] for worker in workers]
    assert [worker.returncode for worker in workers] == [0, 0, 0, 0], outputs

    jobs = [api.get(f"/api/jobs/{job_id}").json() for job_id in ids]
    assert all(job["status"] == "succeeded" and job["attempts"] == 1 for job in jobs), jobs
    # Every job started once, by one worker: in the workers' own output and in the job logs.
    started = Counter(int(m) for out in outputs for m in re.findall(r"\] job (\d+): eval", out))
    assert started == Counter(ids)
    for job_id in ids:
        claims = [line for line in api.get(f"/api/jobs/{job_id}/logs").json() if "claimed by" in line["message"]]
        assert len(claims) == 1, claims
    by_worker = Counter(job["worker_id"] for job in jobs)
    assert len(by_worker) >= 2, by_worker  # the queue was shared, not drained by whoever came first


@pytest.mark.slow
@pytest.mark.both_databases
def test_a_job_whose_worker_is_killed_resumes_on_another_worker(api, library, start_worker):
    job = api.post("/api/jobs", json=request("ppo", library.versions, steps=STEPS, **RESUMABLE)).json()
    first = start_worker("--name", "first")
    killed_after = wait_for_checkpoint(library, job["id"], 1024)  # two checkpoints written
    first.send_signal(signal.SIGKILL)  # the machine dies mid-run
    first.wait(timeout=30)
    assert api.get(f"/api/jobs/{job['id']}").json()["status"] == "running"  # nobody knows yet

    start_worker("--name", "second", "--exit-when-idle", DOLLY_WORKER_STALE_AFTER_S="2")
    done = wait_for_job(api, job["id"], finished)
    assert done["status"] == "succeeded" and done["attempts"] == 2 and done["worker_id"] == "second"
    logs = [line["message"] for line in api.get(f"/api/jobs/{job['id']}/logs").json()]
    assert any("stopped heartbeating: queued again" in line for line in logs)
    resumed = [line for line in logs if "resumed from the checkpoint" in line]
    assert resumed and int(resumed[0].split(" at ")[1].split()[0]) >= killed_after  # the newest one
    steps = [p["timesteps"] for p in api.get(f"/api/jobs/{job['id']}/metrics").json()["points"]]
    assert steps[-1] >= STEPS


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)
def test_the_worker_rides_out_a_postgresql_restart_mid_job(api, library, start_worker, postgres_server):
    demos_before = api.get("/api/demos").json()["total"]
    job = api.post("/api/jobs", json=request("ppo", library.versions, steps=STEPS, **RESUMABLE)).json()
    worker = start_worker("--name", "steady", "--exit-when-idle")
    output = Output(worker)
    wait_for_checkpoint(library, job["id"], 512)
    with frozen(worker):
        before = api.get(f"/api/jobs/{job['id']}/metrics").json()["points"]
        postgres_server.stop()  # every connection drops
    restarted = time.monotonic()
    try:
        output.wait_for("database unreachable, retrying")  # it noticed, and waits
    finally:
        postgres_server.start()

    done = wait_for_job(api, job["id"], finished)  # the API's pool reconnects on its own
    worker.wait(timeout=300)
    assert worker.returncode == 0, output.text
    assert done["status"] == "succeeded", (done["error"], output.text)
    assert done["attempts"] == 1 and done["finished_at"] is not None  # it went on
    assert time.monotonic() - restarted < 120
    after = api.get(f"/api/jobs/{job['id']}/metrics").json()["points"]
    assert after[: len(before)] == before  # every point from before the restart is still there
    steps = [point["timesteps"] for point in after]
    assert steps == sorted(steps) and steps[-1] >= STEPS
    policy = api.get(f"/api/policies/{done['policy_id']}").json()
    assert policy["job_id"] == job["id"]
    assert api.get("/api/demos").json()["total"] == demos_before


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)
def test_an_outage_longer_than_the_retries_leaves_the_job_to_resume(api, library, start_worker, postgres_server):
    """The database stays away past the worker's retries (1 s here): the job's outcome
    cannot even be written, so it is left running; once the database is back its stale
    heartbeat gets it queued again and it resumes from its checkpoint."""
    demos_before = api.get("/api/demos").json()["total"]
    job = api.post("/api/jobs", json=request("ppo", library.versions, steps=STEPS, **RESUMABLE)).json()
    worker = start_worker(
        "--name", "patient", "--exit-when-idle", DOLLY_DATABASE_RECONNECT_S="1", DOLLY_WORKER_STALE_AFTER_S="2"
    )
    output = Output(worker)
    wait_for_checkpoint(library, job["id"], 512)
    with frozen(worker):
        before = api.get(f"/api/jobs/{job['id']}/metrics").json()["points"]
        postgres_server.stop()
    try:  # down until the worker has given the job up: longer than its retries
        output.wait_for(f"job {job['id']}: database unreachable, left for the queue")
    finally:
        postgres_server.start()

    done = wait_for_job(api, job["id"], finished)
    worker.wait(timeout=300)
    assert worker.returncode == 0, output.text  # the worker outlived the outage
    assert done["status"] == "succeeded" and done["attempts"] == 2, (done["error"], output.text)
    logs = [line["message"] for line in api.get(f"/api/jobs/{job['id']}/logs").json()]
    assert any("stopped heartbeating: queued again" in line for line in logs), logs
    assert any("resumed from the checkpoint" in line for line in logs), logs
    after = api.get(f"/api/jobs/{job['id']}/metrics").json()["points"]
    assert after[: len(before)] == before
    policies = api.get("/api/policies").json()["items"]
    assert [p["id"] for p in policies if p["job_id"] == job["id"]] == [done["policy_id"]]
    assert api.get("/api/demos").json()["total"] == demos_before
