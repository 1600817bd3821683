"""`dolly bench train`: training frames per second of PPO and GAIL on the dolly-in tasks,
next to SB3 PPO on Pendulum-v1 with the same settings and the same number of envs in the
same run (the ceiling: the cheapest env there is), at several `n_envs`; the time of a
100-episode evaluation; optionally a full GAIL run that shows it still learns
(`learn_steps`) and TD3's update ratio against wall-clock time (`td3_minutes`).

Same settings: the defaults of `app.jobs.learners` (lr 1e-4, minibatch 64, 5 epochs, one torch
thread) with a rollout of 2,048 transitions per update however many envs share it
(`n_steps` = 2048 / n_envs), so every row does the same gradient work per step and only
the collection differs. GAIL learns from 25 scripted-expert demos per task (high
diversity; `demos`). `bench_td3` evaluates each policy on the paper's 100 episodes
(`eval_episodes`: fewer for a smoke run).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from app.jobs.learners import ROLLOUT_TRANSITIONS

GOALS = {
    "ppo_vs_pendulum_ppo": 1.0,
    "gail_vs_pendulum_ppo": 0.8,
    "gail_1m_steps_minutes": 3.0,
    "eval_100_episodes_s": 5.0,
}


def _pendulum_ppo(steps: int, seed: int, n_envs: int) -> float:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from worker.algorithms.ppo import make_ppo

    config = _config("ppo", "base", steps, seed, n_envs, demos=False)
    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1") for _ in range(config.n_envs)])
    venv.seed(seed)
    model = make_ppo(venv, config.ppo, seed)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def _config(algo: str, task: str, steps: int, seed: int, n_envs: int, demos: bool, **overrides: Any) -> Any:
    from app.jobs.train import TrainConfig

    return TrainConfig(
        algo=algo,
        task=task,
        total_timesteps=steps,
        seed=seed,
        dataset_version=1 if demos else None,
        checkpoint_every=10**12,
        n_envs=n_envs,
        **overrides,
    )


def _train(config: Any, demos: list[Any] | None, workdir: Path) -> tuple[float, Any]:
    """Train `config` in this process; its steps per second and the learner."""
    from worker.algorithms import make_learner
    from worker.context import JobContext

    ctx = JobContext(job_id=0, workdir=workdir, queue=None)
    learner = make_learner(config, ctx, demos)
    start = time.perf_counter()
    learner.train()
    return config.total_timesteps / (time.perf_counter() - start), learner


def _evaluation_seconds(policy: Any, task: str, one_by_one: bool) -> dict[str, float]:
    from app.jobs.scoring import EvalConfig
    from worker.evaluation import evaluate, sb3_policy_callable

    timings: dict[str, float] = {}
    start = time.perf_counter()
    metrics = evaluate(lambda: sb3_policy_callable(policy), task, EvalConfig())
    timings["eval_100_episodes_s"] = time.perf_counter() - start
    timings["eval_mean_length"] = metrics["overall"]["mean_length"]
    if one_by_one:
        from robot.envs.dolly_in import DollyInEnv
        from robot.evaluation import run_episode
        from worker.evaluation import evaluation_plan

        env = DollyInEnv(task=task)
        start = time.perf_counter()
        for episode_start, seed in evaluation_plan(EvalConfig()):
            run_episode(env, sb3_policy_callable(policy), seed=seed, start=episode_start)
        timings["eval_100_episodes_one_by_one_s"] = time.perf_counter() - start
    return timings


def _learning_run(task: str, steps: int, seed: int, n_envs: int, demos: list[Any], workdir: Path) -> dict[str, Any]:
    """A whole GAIL run at `n_envs` and its 100-episode evaluation: learning, not speed alone."""
    from app.jobs.scoring import EvalConfig
    from worker.evaluation import evaluate, sb3_policy_callable

    fps, learner = _train(_config("gail", task, steps, seed, n_envs, demos=True), demos, workdir)
    overall = evaluate(lambda: sb3_policy_callable(learner.policy), task, EvalConfig())["overall"]
    return {
        "task": task,
        "n_envs": n_envs,
        "steps": steps,
        "minutes": round(steps / fps / 60, 2),
        "steps_per_s": round(fps, 1),
        "success_rate": overall["success_rate"],
        "mean_return": round(overall["mean_return"], 2),
        "mean_final_x_error": round(overall["mean_final_x_error"], 2),
        "mean_length": round(overall["mean_length"], 1),
    }


def _td3_row(ratio: float, minutes: float, seed: int, workdir: Path, eval_episodes: int) -> dict[str, Any]:
    """TD3 trained for `minutes` of wall time with `ratio` gradient updates per env step,
    then evaluated on `eval_episodes` episodes in the evaluation's mix of starts."""
    from stable_baselines3.common.callbacks import BaseCallback

    from app.jobs.learners import TD3Config
    from app.jobs.train import TrainConfig
    from worker.algorithms.common import make_venv
    from worker.algorithms.td3 import TD3Learner
    from worker.context import JobContext
    from worker.evaluation import evaluate, sb3_policy_callable

    base = TrainConfig(algo="td3", task="base", seed=seed)
    per_collection = base.td3.train_freq * base.n_envs
    config = base.with_overrides(td3=TD3Config(gradient_steps=max(1, round(ratio * per_collection))))
    learner = TD3Learner(config, JobContext(job_id=0, workdir=workdir, queue=None))
    venv = make_venv(config, seed)
    model = learner._make(venv)
    deadline = time.monotonic() + minutes * 60

    class UntilDeadline(BaseCallback):
        def _on_step(self) -> bool:
            return time.monotonic() < deadline

    start = time.perf_counter()
    model.learn(10**9, callback=UntilDeadline())
    seconds = time.perf_counter() - start
    overall = evaluate(lambda: sb3_policy_callable(model.policy), "base", _eval_config(eval_episodes))["overall"]
    venv.close()
    return {
        "updates_per_env_step": config.td3.gradient_steps / per_collection,
        "gradient_steps": config.td3.gradient_steps,
        "minutes": round(seconds / 60, 2),
        "env_steps": int(model.num_timesteps),
        "steps_per_s": round(model.num_timesteps / seconds, 1),
        "success_rate": overall["success_rate"],
        "mean_return": round(overall["mean_return"], 2),
    }


def _eval_config(episodes: int) -> Any:
    """The evaluation's mix of starts (a fifth each from left, centre and right, the rest
    random) at `episodes` episodes: 100 is `EvalConfig()` itself."""
    from app.jobs.scoring import EvalConfig

    default = EvalConfig()
    if episodes == default.episodes:
        return default
    return EvalConfig(episodes=episodes, per_canonical_start=episodes * default.per_canonical_start // default.episodes)


def bench_td3(
    minutes: float = 3.0,
    ratios: tuple[float, ...] = (1.0, 0.5, 0.25, 0.125),
    seed: int = 0,
    eval_episodes: int = 100,
) -> dict[str, Any]:
    """`dolly bench td3`: TD3 on Base for the same wall time at each update ratio, each
    policy evaluated on `eval_episodes` episodes (the paper's 100): which ratio learns
    most per second."""
    import torch

    from app.jobs.train import TrainConfig

    torch.set_num_threads(TrainConfig(algo="td3", task="base").torch_threads)
    with tempfile.TemporaryDirectory(prefix="dolly-bench-td3-") as folder:
        rows = [_td3_row(ratio, minutes, seed, Path(folder) / f"td3-{ratio}", eval_episodes) for ratio in ratios]
    best = max(rows, key=lambda row: (row["success_rate"], row["mean_return"]))
    return {
        "minutes_per_ratio": minutes,
        "eval_episodes": eval_episodes,
        "seed": seed,
        "rows": rows,
        "best_updates_per_env_step": best["updates_per_env_step"],
    }


def format_td3_report(report: dict[str, Any]) -> str:
    lines = [
        f"TD3 on DollyIn-Base-v0, {report['minutes_per_ratio']:g} min of training per update ratio, "
        f"evaluated on {report['eval_episodes']} episodes",
        f"{'updates/step':>12} {'env steps':>10} {'steps/s':>8} {'success':>8} {'return':>8}",
    ]
    for row in report["rows"]:
        lines.append(
            f"{row['updates_per_env_step']:>12.3g} {row['env_steps']:>10,} {row['steps_per_s']:>8.0f} "
            f"{row['success_rate']:>8.0%} {row['mean_return']:>8.2f}"
        )
    lines.append(f"best per wall-clock second: {report['best_updates_per_env_step']:.3g} updates per env step")
    return "\n".join(lines)


def bench_train(
    steps: int = 100_000,
    seed: int = 0,
    n_envs: tuple[int, ...] = (8, 32, 64),
    eval_one_by_one: bool = True,
    learn_steps: int = 0,
    learn_n_envs: tuple[int, ...] = (),
    demos: int = 25,
) -> dict[str, Any]:
    """Every figure of the module docstring; see `format_train_report` for the table.
    `demos`: the scripted-expert demos per task that GAIL learns from (recorded first,
    and the BC warm start's work grows with them)."""
    import torch

    from app.core.config import Settings
    from app.jobs.train import TrainConfig
    from app.library.seeding import seed_demos
    from app.studio import Studio

    torch.set_num_threads(TrainConfig(algo="ppo", task="base").torch_threads)
    report: dict[str, Any] = {
        "steps_per_run": steps,
        "rollout": ROLLOUT_TRANSITIONS,
        "demos_per_task": demos,
        "goals": GOALS,
        "rows": [],
    }
    with tempfile.TemporaryDirectory(prefix="dolly-bench-train-") as folder:
        root = Path(folder)
        studio = Studio(Settings(data_dir=root / "data"))
        demonstrations = {
            task: [studio.library.load(d).to_imitation() for d in seed_demos(studio.library, task, demos, "high")]
            for task in ("base", "full")
        }
        studio.close()
        trained: Any = None
        for count in n_envs:
            row: dict[str, Any] = {"n_envs": count, "n_steps": max(1, ROLLOUT_TRANSITIONS // count)}
            row["pendulum_ppo_fps"] = round(_pendulum_ppo(steps, seed, count), 1)
            fps, trained = _train(_config("ppo", "base", steps, seed, count, demos=False), None, root / f"ppo{count}")
            row["ppo_base_fps"] = round(fps, 1)
            for task in ("base", "full"):
                config = _config("gail", task, steps, seed, count, demos=True)
                row[f"gail_{task}_fps"] = round(_train(config, demonstrations[task], root / f"gail{task}{count}")[0], 1)
            pendulum = row["pendulum_ppo_fps"]
            row["ppo_vs_pendulum_ppo"] = round(row["ppo_base_fps"] / pendulum, 3)
            row["gail_base_vs_pendulum_ppo"] = round(row["gail_base_fps"] / pendulum, 3)
            row["gail_full_vs_pendulum_ppo"] = round(row["gail_full_fps"] / pendulum, 3)
            row["gail_1m_steps_minutes"] = round(1_000_000 / min(row["gail_base_fps"], row["gail_full_fps"]) / 60, 2)
            report["rows"].append(row)
        report["evaluation"] = _evaluation_seconds(trained.policy, "base", eval_one_by_one)
        report["learning"] = [
            _learning_run("base", learn_steps, seed, count, demonstrations["base"], root / f"learn{count}")
            for count in learn_n_envs
            if learn_steps
        ]
    report["goals_met"] = _goals_met(report)
    return report


def _goals_met(report: dict[str, Any]) -> dict[str, bool]:
    rows = report["rows"]
    best = min(row["gail_1m_steps_minutes"] for row in rows)
    met = {
        "ppo_vs_pendulum_ppo": all(row["ppo_vs_pendulum_ppo"] >= GOALS["ppo_vs_pendulum_ppo"] for row in rows),
        "gail_vs_pendulum_ppo": all(
            min(row["gail_base_vs_pendulum_ppo"], row["gail_full_vs_pendulum_ppo"]) >= GOALS["gail_vs_pendulum_ppo"]
            for row in rows
        ),
        "gail_1m_steps_minutes": best <= GOALS["gail_1m_steps_minutes"],
        "eval_100_episodes_s": report["evaluation"]["eval_100_episodes_s"] <= GOALS["eval_100_episodes_s"],
    }
    for run in report["learning"]:
        met[f"learning_{run['n_envs']}_envs_minutes"] = run["minutes"] <= GOALS["gail_1m_steps_minutes"]
    return met


def format_train_report(report: dict[str, Any]) -> str:
    def verdict(name: str) -> str:
        return "met" if report["goals_met"][name] else "NOT met"

    lines = [
        f"training benchmark: {report['steps_per_run']:,} steps per run, {report['rollout']:,} transitions per "
        "update (n_steps = 2048 / n_envs), minibatch 64, 5 epochs, lr 1e-4, 1 torch thread, "
        f"GAIL on {report['demos_per_task']} demos per task",
        f"{'n_envs':>6} {'Pendulum PPO':>13} {'Dolly PPO':>10} {'GAIL Base':>10} {'GAIL Full':>10}  "
        "PPO / GAIL Base / GAIL Full vs Pendulum   1M GAIL steps",
    ]
    for row in report["rows"]:
        lines.append(
            f"{row['n_envs']:>6} {row['pendulum_ppo_fps']:>13.0f} {row['ppo_base_fps']:>10.0f} "
            f"{row['gail_base_fps']:>10.0f} {row['gail_full_fps']:>10.0f}  "
            f"{row['ppo_vs_pendulum_ppo']:>4.2f}x / {row['gail_base_vs_pendulum_ppo']:.2f}x / "
            f"{row['gail_full_vs_pendulum_ppo']:.2f}x            {row['gail_1m_steps_minutes']:.1f} min"
        )
    lines.append(
        f"goals: PPO >= 1.0x Pendulum at every n_envs: {verdict('ppo_vs_pendulum_ppo')}; GAIL >= 0.8x: "
        f"{verdict('gail_vs_pendulum_ppo')}; 1M GAIL steps <= 3 min at the best n_envs: "
        f"{verdict('gail_1m_steps_minutes')}"
    )
    evaluation = report["evaluation"]
    line = f"100-episode evaluation (batched): {evaluation['eval_100_episodes_s']:.2f} s"
    if "eval_100_episodes_one_by_one_s" in evaluation:
        line += f" (one by one: {evaluation['eval_100_episodes_one_by_one_s']:.1f} s)"
    lines.append(f"{line}; goal <= 5 s: {verdict('eval_100_episodes_s')}")
    for run in report["learning"]:
        lines.append(
            f"GAIL {run['task']} {run['steps']:,} steps on {run['n_envs']} envs: {run['minutes']:.1f} min, "
            f"success {run['success_rate']:.0%}, return {run['mean_return']:.2f}, "
            f"x error {run['mean_final_x_error']:.2f}"
        )
    return "\n".join(lines)
