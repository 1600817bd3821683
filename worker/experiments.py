"""The paper's experiments: Table I and the learning curves with three diversity levels.

`dolly experiment paper --task T [--shot S] --steps N --seeds K --out DIR` builds its own
library in `DIR/data` (25 scripted-expert demos of the shot per diversity level, as the
paper's 25 joystick demos of its dolly-in), queues one training job per (algorithm or diversity level, seed) plus an
evaluation of the expert, runs them on `--workers` worker processes, and writes:

- `DIR/results.md`: Table I (GAIL with high diversity vs PPO vs BC vs TD3 vs the expert,
  mean +- std of the return over every evaluation episode of every seed) and the
  framing errors, with the command, the budget and the wall time;
- `DIR/learning_curves_<task>.png`: mean episodic (handcrafted) return vs steps, +-1 std
  over seeds, for GAIL at low / moderate / high diversity and PPO, with the expert's
  mean as a dashed line and its range as a band;
- `DIR/results_<task>.json`: everything behind them.

This module runs the experiment and collects its results; `worker.experiment_report`
writes the report from them.

(Another shot than dolly-in names them `<shot>_<task>`: `results_arc_full.md`.)

With `--ray ADDRESS` the runs are Ray tasks instead (`worker.ray_sweep`), on a cluster
that needs no shared filesystem; the report is the same.

The same runs as an `experiment` job: its worker queues the child jobs and works on
them itself (other workers may help), then writes the report into the job's folder.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.jobs.experiment import DIVERSITY_LEVELS, ExperimentConfig
from app.jobs.queue import JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.library.datasets import DatasetCreate
from app.library.filters import DemoFilter
from app.library.policies import PolicyRegistry
from app.models import FINISHED_STATUSES, Job, JobKind, JobStatus, ShotName
from app.studio import Studio
from worker.experiment_report import write_report
from worker.jobs import run_job

if TYPE_CHECKING:
    from worker.ray_sweep import RaySweepConfig


@dataclass
class Run:
    label: str
    """gail-high, gail-low, ppo, bc, td3, ..."""
    algo: str
    diversity: str | None
    seed: int
    job_id: int


def level_seed(index: int) -> int:
    """The scripted expert's first seed for the demos of the `index`-th diversity level."""
    return 100_000 * (index + 1)


def prepare_library(studio: Studio, config: ExperimentConfig) -> dict[str, int]:
    """Seed the demos of each diversity level once; their dataset version ids by level."""
    from app.library.seeding import seed_demos

    versions: dict[str, int] = {}
    for index, level in enumerate(DIVERSITY_LEVELS):
        name = f"paper-{config.name}-{level}"
        existing = [d for d in studio.datasets.page(limit=500)[0] if d.name == name]
        if existing:
            versions[level] = existing[0].version_id
            continue
        tag = f"paper-{config.name}-{level}"
        demos = seed_demos(
            studio.library,
            config.task,
            config.demos_per_level,
            diversity=level,
            seed=level_seed(index),
            shot=config.shot,
        )
        studio.library.bulk_tag([d.id for d in demos if d.id is not None], [tag], [])
        shot_filter = DemoFilter(task=config.task, tag=[tag], shot=ShotName(config.shot))
        _, version = studio.datasets.create(DatasetCreate(name=name, filter=shot_filter))
        assert version.id is not None
        versions[level] = version.id
    return versions


def queue_runs(studio: Studio, config: ExperimentConfig, versions: dict[str, int]) -> tuple[list[Run], int]:
    """One training job per (algorithm or GAIL diversity level, seed), and the expert's evaluation."""
    evaluation: dict[str, Any] = {"eval": {"episodes": config.eval_episodes}}
    runs: list[Run] = []
    plan: list[tuple[str, str, str | None]] = []
    for algo in config.algos:
        if algo == "gail":
            plan += [(f"gail-{level}", "gail", level) for level in config.diversity]
            if "high" not in config.diversity:
                plan.append(("gail-high", "gail", "high"))
        else:
            plan.append((algo, algo, "high" if algo == "bc" else None))
    for seed in range(config.seeds):
        for label, algo, level in plan:
            own = dict(config.algo_overrides.get(algo, {}))
            budget: dict[str, Any] = {"total_timesteps": own.pop("total_timesteps", config.total_timesteps)}
            if config.preset and budget["total_timesteps"] == config.total_timesteps:
                budget = {"preset": config.preset}  # the Train page's one-click job, exactly
            request = JobRequest.model_validate(
                {
                    "algo": algo,
                    "task": config.task,
                    "seed": seed,
                    **budget,
                    "dataset_version": versions[level] if level else None,
                    "config": {**config.train_overrides, **own, **evaluation, "shot": config.shot},
                }
            )
            job = submit_job(studio, request)
            assert job.id is not None
            runs.append(Run(label, algo, level, seed, job.id))
    expert_config = {**evaluation, "shot": config.shot}
    expert = submit_job(
        studio, JobRequest.model_validate({"kind": "eval", "task": config.task, "config": expert_config})
    )
    assert expert.id is not None
    return runs, expert.id


def wait_for(queue: JobQueue, job_ids: list[int], poll_s: float = 2.0) -> list[Job]:
    while True:
        jobs = [queue.get(i) for i in job_ids]
        if all(job.status in FINISHED_STATUSES for job in jobs):
            return jobs
        time.sleep(poll_s)


def run_with_workers(data_dir: Path, workers: int) -> None:
    """Work the queue with `workers` worker processes until it is empty."""
    processes = [
        subprocess.Popen(
            [sys.executable, "-m", "dolly", "worker", "--exit-when-idle", "--name", f"experiment-{i}"],
            env={**_env(), "DOLLY_DATA_DIR": str(data_dir)},
        )
        for i in range(workers)
    ]
    for process in processes:
        process.wait()


def _env() -> dict[str, str]:
    import os

    return dict(os.environ)


# -- results ---------------------------------------------------------------------------


def collect(studio: Studio, runs: list[Run], expert_job: int) -> dict[str, Any]:
    """Per label: the evaluation of every seed and the learning curve points; the expert's evaluation."""
    queue, registry = JobQueue(studio.db), studio.policies
    results: dict[str, Any] = {"runs": {}, "failed": []}
    for run in runs:
        job = queue.get(run.job_id)
        entry = results["runs"].setdefault(run.label, {"algo": run.algo, "diversity": run.diversity, "seeds": []})
        if job.status != JobStatus.succeeded.value or job.policy_id is None:
            results["failed"].append({"label": run.label, "seed": run.seed, "status": job.status, "error": job.error})
            continue
        policy = registry.get(job.policy_id)
        curve = [(m.timesteps, m.values.get("mean_return")) for m in queue.metrics(run.job_id)]
        entry["seeds"].append(
            {
                "seed": run.seed,
                "job_id": run.job_id,
                "config": job.config,  # the whole TrainConfig the job ran
                "policy_id": policy.id,
                "metrics": policy.metrics,
                "curve": [(t, r) for t, r in curve if r is not None],
                "wall_s": (job.finished_at - job.started_at).total_seconds()
                if job.finished_at and job.started_at
                else None,
            }
        )
    expert = queue.get(expert_job)
    results["expert"] = expert.artifacts.get("metrics")
    return results


# -- entry points ----------------------------------------------------------------------


def run_paper_experiment(
    config: ExperimentConfig,
    out: Path,
    workers: int = 2,
    command: str = "",
    ray: RaySweepConfig | None = None,
) -> Path:
    """`dolly experiment paper`: its own library in `out/data`, worker processes (or Ray
    tasks, with `ray`), the report."""
    from app.core.config import Settings

    started = time.monotonic()
    owns_ray = False
    if ray is not None:
        from worker.ray_sweep import connect

        owns_ray = connect(ray)  # before any work: Ray missing or out of reach fails at once
        if "torch_threads" not in config.train_overrides:
            # One torch thread per CPU the trial holds, so trials sharing a node do not
            # fight over its cores (the stored job config says so).
            config = replace(config, train_overrides={**config.train_overrides, "torch_threads": ray.cpus_per_trial})
    settings = Settings(data_dir=out / "data")
    studio = Studio(settings)
    try:
        versions = prepare_library(studio, config)
        runs, expert_job = queue_runs(studio, config, versions)
        if ray is None:
            print(f"queued {len(runs)} training runs and the expert's evaluation; {workers} workers", flush=True)
            run_with_workers(settings.data_dir, workers)
        else:
            from worker.ray_sweep import run_with_ray

            print(f"queued {len(runs)} training runs and the expert's evaluation; Ray at {ray.address}", flush=True)
            run_with_ray(studio, ray)
        wait_for(JobQueue(studio.db), [r.job_id for r in runs] + [expert_job])
        results = collect(studio, runs, expert_job)
        return write_report(out, config, results, command, time.monotonic() - started)
    finally:
        studio.close()
        if owns_ray:
            from worker.ray_sweep import disconnect

            disconnect()


def run_any_job(job: Job, ctx: Any, studio: Studio, registry: PolicyRegistry) -> dict[str, Any]:
    """What `dolly worker` runs: an experiment job here, a train or eval job as
    `worker.jobs.run_job` does."""
    if job.kind == JobKind.experiment.value:
        return run_experiment_job(job, ctx, studio, registry)  # {"report": ..., "folder": ...}
    return run_job(job, ctx, studio, registry)


def run_experiment_job(job: Job, ctx: Any, studio: Studio, registry: PolicyRegistry) -> dict[str, Any]:
    """An `experiment` job: queue the children, work on them here, then write the report."""
    from worker.runner import Worker

    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in job.config.items()}
    config = ExperimentConfig(**values)
    started = time.monotonic()
    versions = prepare_library(studio, config)
    runs, expert_job = queue_runs(studio, config, versions)
    ctx.log(f"queued {len(runs)} runs and the expert's evaluation")
    helper = Worker(studio.settings, worker_id=f"{ctx.queue.get(ctx.job_id).worker_id}/experiment")
    children = [r.job_id for r in runs] + [expert_job]
    queue = JobQueue(studio.db)
    while True:
        ctx.raise_if_cancelled()
        jobs = [queue.get(i) for i in children]
        done = sum(j.status in FINISHED_STATUSES for j in jobs)
        ctx.report(done, done / len(children))
        if done == len(children):
            break
        child = queue.claim(helper.worker_id, kinds=[JobKind.train.value, JobKind.eval.value])
        if child is None:
            time.sleep(2.0)  # the others run elsewhere
        else:
            helper.run_job(child)
    helper.close()
    out = studio.settings.data_dir / "experiments" / f"job-{job.id:06d}"
    report = write_report(
        out, config, collect(studio, runs, expert_job), f"experiment job {job.id}", time.monotonic() - started
    )
    return {"report": str(report), "folder": str(out)}
