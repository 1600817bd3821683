"""`dolly bench train`: training frames per second of PPO and GAIL on DollyIn-Base-v0, next
to SB3 PPO on Pendulum-v1 with the same settings in the same run (the ceiling).

Same settings: the defaults of `worker.config` (8 envs in the learner's process, 2,048
steps per update, minibatch 64, 5 epochs, learning rate 1e-4, 2 torch threads). GAIL
learns from 25 scripted-expert demos (high diversity) recorded into a temporary library.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

GOALS = {"gail_vs_pendulum_ppo": 0.70, "gail_1m_steps_minutes": 10.0}


def _pendulum_ppo(steps: int, seed: int) -> float:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from worker.algorithms.ppo import make_ppo
    from worker.config import TrainConfig

    config = TrainConfig(algo="ppo", task="base")
    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1") for _ in range(config.n_envs)])
    venv.seed(seed)
    model = make_ppo(venv, config.ppo, seed)
    start = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - start)


def _learner_fps(
    algo: str, steps: int, seed: int, demos: list[Any] | None, workdir: Path, label: str = "", **overrides: Any
) -> float:
    from worker.algorithms import make_learner
    from worker.config import TrainConfig
    from worker.context import JobContext

    config = TrainConfig(
        algo=algo,
        task="base",
        total_timesteps=steps,
        seed=seed,
        dataset_version=1 if demos else None,
        checkpoint_every=10**12,
        **overrides,
    )
    ctx = JobContext(job_id=0, workdir=workdir / (label or algo), queue=None)
    learner = make_learner(config, ctx, demos)
    start = time.perf_counter()
    learner.train()
    return steps / (time.perf_counter() - start)


def bench_train(steps: int = 100_000, seed: int = 0, td3_steps: int = 0) -> dict[str, Any]:
    """The PPO / GAIL figures; with `td3_steps`, TD3 too, at one update per env step
    (the default) and at a quarter of that (`td3.gradient_steps=8` with 8 envs)."""
    import torch

    from app.core.config import Settings
    from app.seeding import seed_demos
    from app.studio import Studio
    from worker.config import TrainConfig

    torch.set_num_threads(TrainConfig(algo="ppo", task="base").torch_threads)
    with tempfile.TemporaryDirectory(prefix="dolly-bench-train-") as folder:
        studio = Studio(Settings(data_dir=Path(folder) / "data"))
        demos = [studio.library.load(d).to_imitation() for d in seed_demos(studio.library, "base", 25, "high")]
        studio.close()
        pendulum = _pendulum_ppo(steps, seed)
        ppo = _learner_fps("ppo", steps, seed, None, Path(folder))
        gail = _learner_fps("gail", steps, seed, demos, Path(folder))
        td3 = {}
        if td3_steps:
            from worker.config import TD3Config

            for label, updates in (("td3_fps", -1), ("td3_quarter_updates_fps", 8)):
                config = TD3Config(gradient_steps=updates)
                td3[label] = round(_learner_fps("td3", td3_steps, seed, None, Path(folder), label, td3=config), 1)
    ratio = gail / pendulum
    minutes = 1_000_000 / gail / 60
    return {
        **({"td3_steps_per_run": td3_steps, **td3} if td3 else {}),
        "steps_per_run": steps,
        "settings": "8 envs, 2048 steps per update, minibatch 64, 5 epochs, lr 1e-4, 2 torch threads",
        "pendulum_ppo_fps": round(pendulum, 1),
        "dolly_ppo_fps": round(ppo, 1),
        "dolly_gail_fps": round(gail, 1),
        "gail_vs_pendulum_ppo": round(ratio, 3),
        "gail_1m_steps_minutes": round(minutes, 2),
        "goals": GOALS,
        "goals_met": {
            "gail_vs_pendulum_ppo": ratio >= GOALS["gail_vs_pendulum_ppo"],
            "gail_1m_steps_minutes": minutes <= GOALS["gail_1m_steps_minutes"],
        },
    }


def format_train_report(report: dict[str, Any]) -> str:
    met = {name: "met" if ok else "NOT met" for name, ok in report["goals_met"].items()}
    return "\n".join(
        [
            f"training benchmark: {report['steps_per_run']:,} steps per run; {report['settings']}",
            f"SB3 PPO on Pendulum-v1 (ceiling)  {report['pendulum_ppo_fps']:9.0f} steps/s",
            f"PPO on DollyIn-Base-v0            {report['dolly_ppo_fps']:9.0f} steps/s",
            f"GAIL on DollyIn-Base-v0           {report['dolly_gail_fps']:9.0f} steps/s  "
            f"({report['gail_vs_pendulum_ppo']:.0%} of the ceiling; goal >= 70%: {met['gail_vs_pendulum_ppo']})",
            f"1M GAIL steps would take          {report['gail_1m_steps_minutes']:9.1f} min    "
            f"(goal <= 10 min: {met['gail_1m_steps_minutes']})",
        ]
        + (
            [
                f"TD3 on DollyIn-Base-v0            {report['td3_fps']:9.0f} steps/s  "
                f"(one update per env step; {report['td3_steps_per_run']:,} steps, 5,000 random first)",
                f"TD3, a quarter of the updates     {report['td3_quarter_updates_fps']:9.0f} steps/s",
            ]
            if "td3_fps" in report
            else []
        )
    )
