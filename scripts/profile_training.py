"""Where a GAIL (or PPO) run's time goes: cProfile over a short run, split into the parts
of the learner's loop. Runs on any checkout of Dolly Studio (it only uses `make_learner`),
so the same command profiles the code before and after a change:

    python scripts/profile_training.py --algo gail --steps 40960 --n-envs 64 [--n-steps 32]

Prints each part's share of the wall time: PPO's minibatch updates, the rollout's policy
forward passes, the env's steps, imitation's reward wrapper and buffering around them,
and the discriminator's updates; then the top functions by own time.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

PARTS = {
    "PPO minibatch updates (PPO.train)": ("stable_baselines3/ppo/ppo.py", "train"),
    "rollout collection (collect_rollouts, all of it)": ("on_policy_algorithm.py", "collect_rollouts"),
    "  the policy's forward passes": ("stable_baselines3/common/policies.py", "forward"),
    "  imitation's reward wrapper + buffering (around the env)": ("imitation/rewards/reward_wrapper.py", "step_wait"),
    "  the discriminator's reward (per step)": ("worker/algorithms/gail.py", "predict_processed"),
    "  the envs' steps (DummyVecEnv)": ("vec_env/dummy_vec_env.py", "step_wait"),
    "  the envs' steps (batched)": ("robot/envs/vec_env.py", "step_wait"),
    "discriminator updates (train_disc)": ("imitation/algorithms/adversarial/common.py", "train_disc"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=("gail", "ppo"), default="gail")
    parser.add_argument("--task", choices=("base", "full"), default="base")
    parser.add_argument("--steps", type=int, default=40_960)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=None, help="steps per env per rollout (2048 / n_envs)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()

    import torch

    from app.core.config import Settings
    from app.jobs.learners import PPOConfig
    from app.jobs.train import TrainConfig
    from app.library.seeding import seed_demos
    from app.studio import Studio
    from worker.algorithms import make_learner
    from worker.context import JobContext

    torch.set_num_threads(args.threads)
    n_steps = args.n_steps or max(1, 2048 // args.n_envs)
    with tempfile.TemporaryDirectory(prefix="dolly-profile-") as folder:
        demos = None
        if args.algo == "gail":
            studio = Studio(Settings(data_dir=Path(folder) / "data"))
            demos = [studio.library.load(d).to_imitation() for d in seed_demos(studio.library, args.task, 25, "high")]
            studio.close()

        def run(steps: int, label: str) -> float:
            config = TrainConfig(
                algo=args.algo,
                task=args.task,
                total_timesteps=steps,
                dataset_version=1 if demos else None,
                checkpoint_every=10**12,
                n_envs=args.n_envs,
                torch_threads=args.threads,
                ppo=PPOConfig(n_steps=n_steps),
            )
            learner = make_learner(config, JobContext(job_id=0, workdir=Path(folder) / label, queue=None), demos)
            start = time.perf_counter()
            learner.train()
            return time.perf_counter() - start

        run(4096, "warm-up")  # imports, first compilations
        plain = run(args.steps, "plain")
        profile = cProfile.Profile()
        profile.enable()
        profiled = run(args.steps, "profiled")
        profile.disable()
    stats = pstats.Stats(profile)
    print(
        f"{args.algo} {args.task}, {args.steps:,} steps, {args.n_envs} envs x {n_steps} steps per rollout, "
        f"{args.threads} torch thread(s): {args.steps / plain:,.0f} steps/s unprofiled, {profiled:.1f} s profiled"
    )
    entries = stats.stats  # type: ignore[attr-defined]
    for name, (path, function) in PARTS.items():
        cumulative = sum(
            value[3] for (file, _, func), value in entries.items() if file.endswith(path) and func == function
        )
        if cumulative:
            print(f"{name:<62} {cumulative:7.2f} s  {cumulative / profiled:6.1%}")
    print("\ntop functions by own time:")
    stats.sort_stats("tottime").print_stats(12)


if __name__ == "__main__":
    main()
