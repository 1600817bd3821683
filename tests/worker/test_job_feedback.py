"""What a person reads of a job: a budget too small is refused with its minimum, a failed
job says one sentence (its traceback only in the log, at debug level), a job says its phase."""

from __future__ import annotations

import pytest

from app.jobs.queue import JobQueue
from app.models import JobKind
from app.studio import Studio
from tests.worker.conftest import TINY, finished, wait_for_job
from tests.worker.test_jobs import request


def test_budgets_too_small_to_train_are_refused_with_their_minimum(api, library_copy):
    _, versions = library_copy
    refused = [
        (request("gail", versions, steps=100, **{"n_envs": 8, "ppo": {}}), "GAIL needs at least 2,048 steps"),
        (request("gail", versions, steps=511), "GAIL needs at least 512 steps"),  # TINY: 4 envs x 128
        (request("ppo", versions, steps=1000, **{"n_envs": 8, "ppo": {}}), "PPO needs at least 2,048 steps"),
        (request("td3", versions, steps=5000, **{"n_envs": 8}), "TD3 needs at least 5,032 steps"),
    ]
    for body, minimum in refused:
        response = api.post("/api/jobs", json=body)
        assert response.status_code == 422, response.text
        messages = [item["msg"] for item in response.json()["detail"]]
        assert any(minimum in message for message in messages), messages
    assert api.get("/api/jobs").json()["total"] == 0
    # One rollout is enough; BC counts epochs, so its steps are no budget at all.
    assert api.post("/api/jobs", json=request("gail", versions, steps=512)).status_code == 201
    assert api.post("/api/jobs", json=request("bc", versions, steps=1)).status_code == 201


def test_a_failure_is_one_sentence_whatever_the_exception():
    from pydantic import ValidationError

    from app.jobs.queue import failure_sentence
    from app.jobs.train import validate_train_config

    with pytest.raises(ValidationError) as refused:
        validate_train_config({"algo": "ppo", "task": "base", "total_timesteps": 100})
    assert failure_sentence(refused.value) == (
        "the job failed: PPO needs at least 2,048 steps: it learns from whole rollouts (8 envs x 256 steps)"
    )
    assert failure_sentence(RuntimeError("the export is wrong\n  at line 3")) == "the job failed: the export is wrong"
    assert failure_sentence(RuntimeError()) == "the job failed: RuntimeError"
    assert len(failure_sentence(ValueError("x" * 5000))) == 400


def test_progress_reports_nothing_before_training_has_a_model(tmp_path):
    from app.jobs.train import TrainConfig
    from worker.algorithms.common import ProgressCallback
    from worker.context import JobContext

    config = TrainConfig(algo="ppo", task="base")
    ProgressCallback(JobContext(job_id=0, workdir=tmp_path, queue=None), config, config.total_timesteps).report()


@pytest.mark.slow
def test_a_job_too_small_fails_in_one_sentence_and_one_of_the_minimum_trains(api, library, start_worker):
    """A job queued behind the API's checks (by a script, or before they existed) fails in
    one sentence that says the minimum; a job of exactly the minimum trains, and says its
    phases on the way (the last one stays on the row)."""
    studio = Studio(library.settings)
    try:
        config = {**TINY, "algo": "gail", "task": "base", "dataset_version": library.versions["base"]}
        small = JobQueue(studio.db).submit(JobKind.train, {**config, "total_timesteps": 100})
    finally:
        studio.close()
    smallest = api.post("/api/jobs", json=request("gail", library.versions, steps=512)).json()
    start_worker("--exit-when-idle")

    failed = wait_for_job(api, small.id, finished)
    assert failed["status"] == "failed"
    assert failed["error"] == (
        "the job failed: GAIL needs at least 512 steps: it trains in rounds of one PPO rollout (4 envs x 128 steps)"
    )
    logs = api.get(f"/api/jobs/{small.id}/logs").json()
    assert [line["level"] for line in logs if "Traceback" in line["message"]] == ["debug"]
    assert not any("Traceback" in line["message"] for line in logs if line["level"] != "debug")

    trained = wait_for_job(api, smallest["id"], finished)
    assert trained["status"] == "succeeded", trained["error"]
    assert trained["timesteps_done"] == 512 and trained["policy_id"]
    assert trained["phase"]["name"] == "evaluating"
    assert trained["phase"]["done"] == trained["phase"]["total"] == TINY["eval"]["episodes"]
