"""`dolly experiment paper --ray`: the trials as Ray tasks on a local instance, next to the
same tiny sweep on local worker processes."""

from __future__ import annotations

import hashlib
import json
import shutil
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from app.core.config import Settings
from app.jobs.experiment import ExperimentConfig
from app.jobs.queue import JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.library.policies import PolicyRegistry
from app.studio import Studio
from tests.test_cli import dolly
from tests.worker.conftest import TINY
from worker.experiments import run_paper_experiment
from worker.ray_sweep import RaySweepConfig, run_with_ray

SWEEP = ExperimentConfig(
    task="base",
    total_timesteps=2048,  # three points of PPO's curve at TINY's report_every
    seeds=2,
    demos_per_level=2,
    algos=("bc", "ppo"),  # one learner from demos (they travel to the task), one from the reward
    diversity=("high",),
    eval_episodes=3,
    # Without TINY's torch_threads: the Ray path must give a trial of one CPU one thread itself.
    train_overrides={k: v for k, v in TINY.items() if k not in ("eval", "torch_threads")},
)


@pytest.fixture(scope="module")
def local_ray() -> Iterator[Any]:
    import ray  # the `ray` extra, in `dev`: a missing Ray fails here rather than skipping

    # A short folder of its own: Ray's socket paths must fit in 107 bytes.
    temp = tempfile.mkdtemp(prefix="ray-", dir="/tmp")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp, log_to_driver=False)
    yield ray
    ray.shutdown()
    shutil.rmtree(temp, ignore_errors=True)


def report_of(out: Path) -> dict[str, Any]:
    return json.loads((out / "results_base.json").read_text())


@pytest.mark.slow
def test_a_tiny_sweep_on_ray_gives_the_local_table_figure_and_policies(local_ray, tmp_path):
    run_paper_experiment(SWEEP, tmp_path / "ray", command="ray", ray=RaySweepConfig(address="local"))
    # The local path with the torch threads a Ray trial of one CPU gets, so the numbers can match.
    local_config = replace(SWEEP, train_overrides={**SWEEP.train_overrides, "torch_threads": 1})
    run_paper_experiment(local_config, tmp_path / "local", workers=2, command="local")

    on_ray, local = report_of(tmp_path / "ray"), report_of(tmp_path / "local")
    methods = [row["method"] for row in on_ray["table"]]
    assert methods == [
        "PPO (handcrafted reward)",
        f"BC ({SWEEP.demos_per_level} demos)",
        "Expert (scripted, steady operator)",
    ]
    assert [(row["seeds"], row["episodes"]) for row in on_ray["table"]] == [(2, 6), (2, 6), (1, 3)]
    assert on_ray["table"] == local["table"]  # same seeds, same code, one thread: the same numbers
    assert on_ray.keys() == local.keys() and on_ray["curves"].keys() == local["curves"].keys() == {"ppo"}
    assert on_ray["config"]["train_overrides"]["torch_threads"] == 1  # one CPU per trial
    assert not on_ray["results"]["failed"]
    assert f"| BC ({SWEEP.demos_per_level} demos) | 14." in (tmp_path / "ray" / "results_base.md").read_text()
    assert (tmp_path / "ray" / "learning_curves_base.png").stat().st_size > 10_000

    studio = Studio(Settings(data_dir=tmp_path / "ray" / "data"))
    try:
        registry = PolicyRegistry(studio.db)
        policies, total = registry.page(task="base")
        assert total == 4 and sorted(p.algo for p in policies) == ["bc", "bc", "ppo", "ppo"]
        for policy in policies:
            assert policy.id is not None and policy.artifacts.keys() == {"model", "onnx", "contract"}
            for name, entry in policy.artifacts.items():
                assert hashlib.sha256(registry.read_artifact(policy.id, name)).hexdigest() == entry["sha256"]
            assert json.loads(registry.read_artifact(policy.id, "contract"))["policy_id"] == policy.id
            job = JobQueue(studio.db).get(policy.job_id)
            assert job.status == "succeeded" and job.worker_id == "ray:local" and job.policy_id == policy.id
    finally:
        studio.close()


def test_a_failing_trial_is_reported_and_the_sweep_goes_on(local_ray, tmp_path):
    # A batch of 1 passes the studio's ranges (a count, at least 1) but not SB3's PPO, which
    # normalises advantages per minibatch: the trial fails on Ray, not the submission.
    config = replace(SWEEP, algos=("ppo",), seeds=1, demos_per_level=1, train_overrides={"ppo": {"batch_size": 1}})
    report = run_paper_experiment(config, tmp_path, command="failing", ray=RaySweepConfig(address="local"))
    assert "Runs that did not finish: ppo seed 0 (failed)" in report.read_text()
    failed = report_of(tmp_path)["results"]["failed"]
    assert failed[0]["error"].startswith("the job failed: `batch_size` must be greater than 1")  # one sentence
    assert [row["method"] for row in report_of(tmp_path)["table"]] == ["Expert (scripted, steady operator)"]


def test_a_cancel_through_the_api_ends_its_trial_on_ray(local_ray, tmp_path):
    studio = Studio(Settings(data_dir=tmp_path / "data"))
    queue = JobQueue(studio.db)
    request = JobRequest(algo="ppo", task="base", total_timesteps=10_000_000, config=SWEEP.train_overrides)
    job_id = submit_job(studio, request).id
    assert job_id is not None
    sweep = threading.Thread(target=run_with_ray, args=(studio, RaySweepConfig(address="local"), 0.2))
    sweep.start()
    try:
        deadline = time.monotonic() + 300  # a busy machine starts Ray's workers slowly
        while queue.get(job_id).status == "queued":  # until its task is on Ray
            assert sweep.is_alive() and time.monotonic() < deadline, queue.get(job_id)
            time.sleep(0.1)
        queue.cancel(job_id)
        sweep.join(timeout=300)
        assert not sweep.is_alive() and queue.get(job_id).status == "cancelled"
    finally:
        if queue.get(job_id).status not in ("cancelled", "failed", "succeeded"):
            queue.cancel(job_id)  # a failed test must not leave a trial of 10M steps on the CPUs
        sweep.join(timeout=300)
        studio.close()


def test_an_unreachable_address_fails_at_once_with_what_to_do(tmp_path):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    result = dolly("experiment", "paper", "--task", "base", "--out", str(tmp_path), "--ray", f"127.0.0.1:{port}")
    assert result.returncode == 2
    assert f"no Ray cluster answers at 127.0.0.1:{port}" in result.stderr and "--ray local" in result.stderr
    assert not (tmp_path / "data").exists()  # nothing was built


def test_without_ray_installed_the_error_says_how_to_get_it(monkeypatch, tmp_path, capsys):
    from dolly.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    assert main(["experiment", "paper", "--task", "base", "--out", str(tmp_path), "--ray", "local"]) == 2
    assert "pip install 'dolly-studio[ray]'" in capsys.readouterr().err
