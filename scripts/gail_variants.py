"""GAIL variants side by side: how each config change does per seed, with checkpoints
evaluated along the way. The measurements behind GAIL's defaults (docs/training.md).

    python scripts/gail_variants.py --task full --steps 300000 --seeds 0,1,2 \\
        --variant default='{}' \\
        --variant warm10='{"gail": {"bc_warm_start_epochs": 10}}' \\
        --eval-every 100000 --workers 2 --out /tmp/variants/full.jsonl

Each run is the learner a training job runs (`make_learner` with a `TrainConfig` of the
defaults plus the variant's fields), on the 25 high-diversity scripted-expert demos that
`dolly experiment paper` records (the same seed), evaluated as a job is (100 episodes,
deterministic): at every `--eval-every` steps and at the end, and for a variant with a
BC warm start, the warm start alone (the ablation). One JSON line per run goes to
`--out`; a table of framed rate / completed rate / return per seed is printed at the end.
"""

from __future__ import annotations

import argparse
import json
import pickle
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any


def record_demos(task: str, count: int, path: Path) -> None:
    from app.core.config import Settings
    from app.jobs.experiment import DIVERSITY_LEVELS
    from app.library.seeding import seed_demos
    from app.studio import Studio
    from worker.experiments import level_seed

    with tempfile.TemporaryDirectory(prefix="dolly-variants-") as folder:
        studio = Studio(Settings(data_dir=Path(folder) / "data"))
        try:
            demos = seed_demos(studio.library, task, count, "high", seed=level_seed(DIVERSITY_LEVELS.index("high")))
            trajectories = [studio.library.load(d).to_imitation() for d in demos]
        finally:
            studio.close()
    path.write_bytes(pickle.dumps(trajectories))


def headline(metrics: dict[str, Any]) -> dict[str, float]:
    overall = metrics["overall"]
    keys = (
        "framed_rate",
        "success_rate",
        "mean_return",
        "mean_final_second_framing_error",
        "mean_length",
        "mean_final_x_error",
        "mean_final_y_error",
    )
    return {k: round(float(overall[k]), 4) for k in keys if k in overall}


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    import torch

    from app.jobs.train import TrainConfig
    from worker.algorithms import make_learner
    from worker.context import JobContext
    from worker.evaluation import evaluate, sb3_policy_callable

    torch.set_num_threads(1)
    demos = pickle.loads(Path(job["demos"]).read_bytes())
    values = {
        "algo": job["algo"],
        "task": job["task"],
        "seed": job["seed"],
        "total_timesteps": job["steps"],
        "dataset_version": 1 if job["algo"] in ("gail", "bc") else None,
        **job["overrides"],
    }
    config = TrainConfig.from_json(values)
    checkpoints: list[dict[str, Any]] = []
    learner_box: list[Any] = []

    class EvaluatingContext(JobContext):
        """A job context that evaluates the policy each time training passes a checkpoint step."""

        next_eval = job["eval_every"] or 10**18

        def report(self, timesteps: int, progress: float, **values: float) -> None:
            if learner_box and timesteps >= self.next_eval and timesteps < config.total_timesteps:
                self.next_eval += job["eval_every"]
                metrics = evaluate(lambda: sb3_policy_callable(learner_box[0].policy), config.task, config.eval)
                checkpoints.append(
                    {"steps": timesteps, **headline(metrics), "train_success": values.get("success_rate")}
                )

    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="dolly-variant-run-") as folder:
        ctx = EvaluatingContext(job_id=0, workdir=Path(folder), queue=None)
        learner = make_learner(config, ctx, demos)
        learner_box.append(learner)
        learner.train()
        train_s = time.monotonic() - started
        final = evaluate(lambda: sb3_policy_callable(learner.policy), config.task, config.eval)
    return {
        "variant": job["variant"],
        "algo": job["algo"],
        "task": job["task"],
        "seed": job["seed"],
        "steps": job["steps"],
        "overrides": job["overrides"],
        "train_s": round(train_s, 1),
        "final": headline(final),
        "warm_start": getattr(learner, "warm_start_metrics", None),
        "checkpoints": checkpoints,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=("base", "full"), required=True)
    parser.add_argument("--algo", choices=("gail", "ppo", "bc", "td3"), default="gail")
    parser.add_argument("--steps", type=int, default=300_000)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--variant", action="append", default=[], help="NAME=JSON of TrainConfig fields")
    parser.add_argument("--eval-every", type=int, default=0, help="evaluate at every N steps too (0: at the end)")
    parser.add_argument("--demos", type=int, default=25)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()

    variants = dict(v.split("=", 1) for v in args.variant) or {"default": "{}"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    demos = args.out.parent / f"demos_{args.task}_{args.demos}.pkl"
    if not demos.exists():
        record_demos(args.task, args.demos, demos)
    jobs = [
        {
            "variant": name,
            "algo": args.algo,
            "task": args.task,
            "seed": int(seed),
            "steps": args.steps,
            "overrides": json.loads(overrides),
            "eval_every": args.eval_every,
            "demos": str(demos),
        }
        for seed in args.seeds.split(",")
        for name, overrides in variants.items()
    ]
    rows = []
    with ProcessPoolExecutor(args.workers) as pool, args.out.open("a") as out:
        for row in pool.map(run_one, jobs):
            out.write(json.dumps(row) + "\n")
            out.flush()
            rows.append(row)
            final = row["final"]
            print(
                f"{row['variant']:>24} seed {row['seed']}: framed {final['framed_rate']:.0%} completed "
                f"{final['success_rate']:.0%} return {final['mean_return']:.2f} ({row['train_s']:.0f} s)"
                + (f"  warm start alone: framed {row['warm_start']['framed_rate']:.0%}" if row["warm_start"] else ""),
                flush=True,
            )


if __name__ == "__main__":
    main()
