"""Jobs with an S3 storage: checkpoints go to the store as they are written, so a worker on
another machine (its own data folder, the same database and bucket) resumes the job."""

# ruff: noqa: F811 (the S3 fixtures imported from tests.s3 are redefined as parameters)

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from app.core.config import Settings
from app.core.s3_storage import S3Storage
from app.core.storage import LocalStorage
from app.models import JobKind, JobStatus
from tests.s3 import s3_bucket, s3_client, s3_endpoint  # noqa: F401 (fixtures, taken as parameters below)
from worker.algorithms.common import read_state
from worker.context import JobContext
from worker.runner import Worker


def test_a_checkpoint_travels_through_s3_to_another_workdir(tmp_path: Path, s3_endpoint: str, s3_bucket: str) -> None:
    storage = S3Storage(s3_bucket, "studio", endpoint_url=s3_endpoint)
    here = JobContext(job_id=3, workdir=tmp_path / "machine-a" / "job-000003", queue=None, storage=storage)
    here.checkpoint_dir.mkdir(parents=True)
    (here.checkpoint_dir / "model.zip").write_bytes(b"weights" * 1000)
    here.commit_checkpoint({"timesteps": 256})
    assert storage.list("jobs/") == ["jobs/job-000003/checkpoint.zip"]

    there = JobContext(job_id=3, workdir=tmp_path / "machine-b" / "job-000003", queue=None, storage=storage)
    assert there.restore_checkpoint()
    assert read_state(there.checkpoint_dir) == {"timesteps": 256}
    assert (there.checkpoint_dir / "model.zip").read_bytes() == b"weights" * 1000
    assert not JobContext(job_id=4, workdir=tmp_path / "job-4", queue=None, storage=storage).restore_checkpoint()


def test_with_the_data_folder_a_checkpoint_stays_in_the_workdir(tmp_path: Path) -> None:
    storage = LocalStorage(tmp_path / "data")
    ctx = JobContext(job_id=3, workdir=tmp_path / "data" / "jobs" / "job-000003", queue=None, storage=storage)
    ctx.checkpoint_dir.mkdir(parents=True)
    ctx.commit_checkpoint({"epochs": 2})
    assert read_state(ctx.checkpoint_dir) == {"epochs": 2}
    assert storage.list("jobs/") == ["jobs/job-000003/checkpoint/state.json"]  # no second copy
    assert not ctx.restore_checkpoint()


TINY_PPO = {
    "algo": "ppo",
    "task": "base",
    "total_timesteps": 512,
    "seed": 1,
    "n_envs": 2,
    "report_every": 256,
    "checkpoint_every": 256,
    "ppo": {"n_steps": 128},
    "eval": {"episodes": 2, "per_canonical_start": 0},
}


@pytest.mark.slow
def test_a_job_stopped_on_one_machine_resumes_on_another_from_s3(
    tmp_path: Path,
    s3_endpoint: str,
    s3_bucket: str,
    s3_client: Any,
) -> None:
    storage_url = f"s3://{s3_bucket}/studio"
    first = Settings(data_dir=tmp_path / "a", storage_url=storage_url, s3_endpoint_url=s3_endpoint)
    second = Settings(
        data_dir=tmp_path / "b",
        database_url=first.database_url,  # one database (PostgreSQL across machines), one bucket
        storage_url=storage_url,
        s3_endpoint_url=s3_endpoint,
    )
    machine_a = Worker(first, worker_id="machine-a")
    try:
        job = machine_a.queue.submit(JobKind.train, TINY_PPO)
        assert job.id is not None
        claimed = machine_a.queue.claim("machine-a")
        assert claimed is not None and claimed.id == job.id

        def stop_after_the_first_upload() -> None:
            while not machine_a.studio.storage.exists(f"jobs/job-{job.id:06d}/checkpoint.zip"):
                time.sleep(0.05)
            machine_a.stop()  # as Ctrl-C does: the job goes back to the queue

        watcher = threading.Thread(target=stop_after_the_first_upload, daemon=True)
        watcher.start()
        machine_a.run_job(claimed)
        watcher.join(timeout=5)
        assert machine_a.queue.get(job.id).status == JobStatus.queued.value
    finally:
        machine_a.close()

    machine_b = Worker(second, worker_id="machine-b")
    try:
        assert machine_b.run(max_jobs=1) == 1
        done = machine_b.queue.get(job.id)
        logs = [line.message for line in machine_b.queue.logs(job.id)]
    finally:
        machine_b.close()
    assert done.status == JobStatus.succeeded.value, (done.error, logs[-3:])
    assert any(line.startswith("fetched the job's checkpoint from s3://") for line in logs)
    resumed = [line for line in logs if line.startswith("resumed from the checkpoint at")]
    assert resumed and int(resumed[-1].split()[-2]) >= 256

    keys = [entry["Key"] for entry in s3_client.list_objects_v2(Bucket=s3_bucket)["Contents"]]
    folder = f"studio/policies/policy-{done.policy_id:06d}/"
    assert {folder + name for name in ("model.zip", "policy.onnx", "contract.json")} <= set(keys)
    assert not (tmp_path / "a" / "policies").exists() and not (tmp_path / "b" / "policies").exists()
