"""The one-click presets are the tested configurations: the experiments behind
docs/results.md ran exactly the jobs the Train page's buttons queue today."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.jobs.experiment import ExperimentConfig
from app.jobs.submit import JobRequest
from app.jobs.train import TRAIN_PRESETS, TrainConfig, train_config
from worker.experiments import queue_runs

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
PRESET_RESULTS = {"quick": "results_{task}_quick.json", "paper": "results_{task}.json"}
ADDED_SINCE_AS_RUN = {"shot": "dolly_in"}


@pytest.mark.parametrize("task", ["base", "full"])
@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_the_presets_are_the_configs_the_experiments_ran(preset, task):
    report = json.loads((RESULTS / PRESET_RESULTS[preset].format(task=task)).read_text())
    assert report["config"]["preset"] == preset
    ran = report["results"]["runs"]
    for label, algo in (("gail-high", "gail"), ("ppo", "ppo")):
        seeds = ran[label]["seeds"]
        assert sorted(run["seed"] for run in seeds) == [0, 1, 2]
        for run in seeds:
            config = TrainConfig.from_json(run["config"])
            button = JobRequest(
                algo=algo, task=task, preset=preset, seed=run["seed"], dataset_version=config.dataset_version
            )
            # Changed a default since? Rerun the experiment (docs/results.md has the commands).
            assert config == train_config(button), f"{label} seed {run['seed']} ran another config"
            # Field for field, so that a field added since (which from_json would default) fails too.
            queued = json.loads(json.dumps(train_config(button).to_json()))
            # Fields added since whose default is what the run did: every run before the
            # shot vocabulary (issue 18) was a dolly-in.
            for name, ran_as in ADDED_SINCE_AS_RUN.items():
                if name not in run["config"]:
                    assert queued.pop(name) == ran_as, f"{label} seed {run['seed']} would run another {name}"
            assert run["config"] == queued, f"{label} seed {run['seed']} predates a config field"
            assert config.total_timesteps == TRAIN_PRESETS[preset]["total_timesteps"]


def test_an_experiment_with_a_preset_queues_the_buttons_jobs(tmp_path):
    from app.core.config import Settings
    from app.studio import Studio

    studio = Studio(Settings(data_dir=tmp_path / "data"))
    try:
        config = ExperimentConfig(
            task="base",
            preset="quick",
            seeds=1,
            demos_per_level=1,
            algos=("gail", "td3"),
            diversity=("high",),
            algo_overrides={"td3": {"total_timesteps": 8192}},
        )
        from worker.experiments import prepare_library

        versions = prepare_library(studio, config)
        runs, _ = queue_runs(studio, config, versions)
        from app.jobs.queue import JobQueue

        queue = JobQueue(studio.db)
        by_label = {run.label: TrainConfig.from_json(queue.get(run.job_id).config) for run in runs}
    finally:
        studio.close()
    gail = JobRequest(algo="gail", task="base", preset="quick", seed=0, dataset_version=versions["high"])
    assert by_label["gail-high"] == train_config(gail)
    assert by_label["td3"].total_timesteps == 8192  # its own budget, the rest as the button's
    assert by_label["td3"] == train_config(JobRequest(algo="td3", task="base", total_timesteps=8192))
    assert config.total_timesteps == TRAIN_PRESETS["quick"]["total_timesteps"]
