"""The worker's commands: `dolly worker`, `dolly train`, `dolly experiment paper | robustness
| report`, `dolly bench train | td3 | agent | realtime` (the last two on a policy as the
worker exports it, by default a fresh one).

Each command imports what it needs when it runs. `dolly.cli` assembles these with the
robot's and the studio's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from robot.cli_args import float_list, int_list, nice_list, positive_int


def add_commands(commands: argparse._SubParsersAction) -> None:
    train = commands.add_parser(
        "train",
        help="queue a training job (a `dolly worker` runs it)",
        description="Queue a training job; with --wait, follow it to the end and print the policy id.",
    )
    train.add_argument("--algo", choices=("gail", "ppo", "bc", "td3"), required=True)
    train.add_argument("--task", choices=("base", "full"), required=True)
    train.add_argument("--dataset", type=positive_int, help="dataset version id (the demos of GAIL and BC)")
    train.add_argument("--steps", type=positive_int, help="env steps (default 1,000,000; presets set their own)")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--preset", choices=("quick", "paper"))
    train.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="any other TrainConfig field, e.g. --set 'gail={\"bc_warm_start_epochs\": 10}'",
    )
    train.add_argument("--wait", action="store_true", help="follow the job's progress until it ends")
    train.add_argument("--json", action="store_true", help="print the job (and its result) as JSON")
    train.set_defaults(handler=_run_train)

    from robot.priority import WORKER_NICE

    worker = commands.add_parser("worker", help="run queued jobs (training, evaluation, experiments)")
    worker.add_argument("--name", help="worker id (default host:pid)")
    worker.add_argument("--max-jobs", type=positive_int)
    worker.add_argument(
        "--exit-when-idle",
        action="store_true",
        help="stop once no job is queued or running (a running job may come back)",
    )
    worker.add_argument(
        "--nice",
        type=int,
        default=WORKER_NICE,
        help=f"the worker's CPU priority, -20 (highest) to 19 (default {WORKER_NICE}: training yields the CPU "
        "to the studio and the robot's control loop, and loses nothing on a quiet machine)",
    )
    worker.set_defaults(handler=_run_worker)


def add_bench_targets(targets: argparse._SubParsersAction) -> None:
    from robot.priority import AGENT_NICE

    train = targets.add_parser("train", help="PPO and GAIL frames/s on DollyIn-Base-v0 vs PPO on Pendulum-v1")
    train.add_argument("--steps", type=positive_int, default=100_000, help="steps per measured run")
    train.add_argument("--n-envs", type=int_list, default=(8, 32, 64), help="envs per learner to measure, e.g. 8,32,64")
    train.add_argument(
        "--no-eval-baseline",
        action="store_true",
        help="skip the one-by-one evaluation that the batched one is timed against",
    )
    train.add_argument("--learn-steps", type=int, default=0, help="also train GAIL (Base) this long and evaluate it")
    train.add_argument("--learn-n-envs", type=int_list, default=(64,), help="envs of those GAIL runs, e.g. 8,64")
    train.add_argument(
        "--demos",
        type=positive_int,
        default=25,
        help="scripted-expert demos per task that GAIL learns from (default 25; 2, the fewest that fill GAIL's "
        "batch of 512 transitions, makes a quick smoke run)",
    )
    train.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    train.set_defaults(handler=_run_bench_train)
    td3 = targets.add_parser("td3", help="TD3's update ratio against wall-clock time (Base task)")
    td3.add_argument("--minutes", type=float, default=3.0, help="training time per update ratio")
    td3.add_argument("--ratios", type=float_list, default=(1.0, 0.5, 0.25, 0.125), help="updates per env step")
    td3.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=100,
        help="evaluation episodes per policy, in the evaluation's mix of starts (default 100, the paper's)",
    )
    td3.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    td3.set_defaults(handler=_run_bench_td3)
    agent = targets.add_parser("agent", help="ONNX inference latency and control-loop jitter on the twin")
    agent.add_argument("--policy", type=Path, help="a policy folder (policy.onnx, contract.json); default: a new one")
    agent.add_argument("--seconds", type=float, default=20.0, help="real-time twin runs for this long")
    agent.add_argument("--inferences", type=positive_int, default=5000)
    agent.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    agent.set_defaults(handler=_run_bench_agent)
    realtime = targets.add_parser("realtime", help="real-time twin runs from P1-P5 on a busy machine: watchdog stops")
    realtime.add_argument(
        "--policy", type=Path, help="a policy folder (policy.onnx, contract.json); default: a new one"
    )
    realtime.add_argument("--runs", type=positive_int, default=20)
    realtime.add_argument(
        "--load", type=int, default=12, help="processes spinning on the cores meanwhile (default 12; 0: none)"
    )
    realtime.add_argument(
        "--nice",
        type=nice_list,
        default=(0, AGENT_NICE),
        help=f"the loop's priorities to compare, one set of runs each (default 0,{AGENT_NICE}: an ordinary "
        "process, then as `dolly agent` runs)",
    )
    realtime.add_argument(
        "--frame-hz", type=float, default=10.0, help="camera frames sent per second, as the studio asks"
    )
    realtime.add_argument("--max-seconds", type=float, default=30.0, help="each run's limit")
    realtime.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    realtime.set_defaults(handler=_run_bench_realtime)


def add_experiments(kinds: argparse._SubParsersAction) -> None:
    paper = kinds.add_parser("paper", help="Table I and the learning curves (GAIL vs PPO vs BC vs TD3 vs expert)")
    paper.add_argument("--task", choices=("base", "full"), required=True)
    paper.add_argument(
        "--shot",
        choices=("dolly_in", "dolly_out", "truck_left", "truck_right", "arc", "follow"),
        default="dolly_in",
        help="the move every run learns, from demos of it (robot.shots; default dolly_in)",
    )
    paper.add_argument("--steps", type=positive_int, default=1_000_000, help="env steps per run")
    paper.add_argument("--seeds", type=positive_int, default=3)
    paper.add_argument("--demos", type=positive_int, default=25, help="demos per diversity level")
    paper.add_argument("--algos", default="gail,ppo,bc,td3")
    paper.add_argument(
        "--diversity", default="low,moderate,high", help="GAIL's diversity levels (Table I's row is high)"
    )
    paper.add_argument(
        "--preset",
        choices=("quick", "paper"),
        help="every run is the Train page's one-click preset (its budget instead of --steps)",
    )
    paper.add_argument("--eval-episodes", type=positive_int, default=100)
    paper.add_argument("--workers", type=positive_int, default=2)
    paper.add_argument(
        "--set", action="append", default=[], metavar="FIELD=JSON", help="TrainConfig fields for every run"
    )
    paper.add_argument(
        "--set-for",
        action="append",
        default=[],
        metavar="ALGO:FIELD=JSON",
        help="a TrainConfig field for one algorithm's runs only (td3:total_timesteps=100000)",
    )
    paper.add_argument("--out", required=True, help="folder for the library, the table and the figures")
    paper.add_argument(
        "--ray",
        metavar="ADDRESS",
        help="run each trial as a Ray task instead of on --workers: local (start Ray here), auto (the running "
        "cluster), ray://HOST:10001 or HOST:6379; needs pip install 'dolly-studio[ray]'",
    )
    paper.add_argument("--ray-cpus", type=positive_int, default=1, help="CPUs (and torch threads) per trial on Ray")
    paper.add_argument(
        "--ray-ship-code",
        action="store_true",
        help="upload this checkout's code with the Ray job (for nodes with dolly's dependencies but not its code)",
    )
    paper.set_defaults(handler=_run_experiment_paper)
    robustness = kinds.add_parser(
        "robustness", help="policies beyond their training: farther, wider starts, heading noise, bullet physics"
    )
    robustness.add_argument("--data", type=Path, required=True, help="the data folder whose registry holds them")
    robustness.add_argument("--policies", required=True, help="policy ids, comma-separated")
    robustness.add_argument("--bullet-episodes", type=positive_int, default=20, help="episodes on bullet (slow)")
    robustness.add_argument("--out", type=Path, required=True, help="the Markdown table (the JSON goes beside it)")
    robustness.set_defaults(handler=_run_experiment_robustness)
    report = kinds.add_parser("report", help="rewrite a paper experiment's report from its results JSON")
    report.add_argument("results", type=Path, help="the results_{task}.json that `dolly experiment paper` wrote")
    report.add_argument("--out", type=Path, required=True, help="the folder for the report and its figure")
    report.set_defaults(handler=_run_experiment_report)


def _config_overrides(pairs: list[str]) -> dict[str, Any]:
    overrides: dict[str, Any] = {}
    for pair in pairs:
        name, _, value = pair.partition("=")
        if not name or not value:
            raise ValueError(f"--set takes FIELD=JSON, got {pair!r}")
        try:
            overrides[name] = json.loads(value)
        except json.JSONDecodeError:
            overrides[name] = value
    return overrides


def _algo_overrides(pairs: list[str]) -> dict[str, dict[str, Any]]:
    by_algo: dict[str, dict[str, Any]] = {}
    for pair in pairs:
        algo, _, setting = pair.partition(":")
        if not algo or not setting:
            raise ValueError(f"--set-for takes ALGO:FIELD=JSON, got {pair!r}")
        by_algo.setdefault(algo, {}).update(_config_overrides([setting]))
    return by_algo


def _run_train(args: argparse.Namespace) -> int:
    import time

    from app.jobs.queue import JobQueue
    from app.jobs.submit import JobRequest, submit_job

    studio = _studio()
    try:
        request = JobRequest(
            algo=args.algo,
            task=args.task,
            dataset_version=args.dataset,
            total_timesteps=args.steps,
            seed=args.seed,
            preset=args.preset,
            config=_config_overrides(args.set),
        )
        job = submit_job(studio, request)
        if not args.json:
            print(f"queued job {job.id}: {args.algo} on {args.task}, {job.config['total_timesteps']:,} steps")
        job_id = job.id
        assert job_id is not None
        if args.wait:
            queue = JobQueue(studio.db)
            seen_log = 0
            while job.status not in ("succeeded", "failed", "cancelled"):
                time.sleep(1.0)
                job = queue.get(job_id)
                for line in queue.logs(job_id, seen_log):
                    seen_log = line.id or seen_log
                    if not args.json and line.level != "error":
                        print(f"\r{line.message:<80}")
                if not args.json:
                    bar = "#" * int(30 * job.progress)
                    print(
                        f"\r[{bar:<30}] {job.progress:6.1%} {job.timesteps_done:>9,} steps  {job.status:<9}",
                        end="",
                        flush=True,
                    )
            if not args.json:
                print()
        if args.json:
            print(json.dumps({"job_id": job.id, "status": job.status, "policy_id": job.policy_id, "error": job.error}))
        elif args.wait:
            print(f"policy {job.policy_id}" if job.policy_id else f"job {job.status}: {job.error or ''}")
        return 0 if job.status != "failed" else 1
    finally:
        studio.close()


def _run_worker(args: argparse.Namespace) -> int:
    from app.core.config import Settings
    from robot.priority import set_nice
    from worker.runner import run_worker

    not_set = set_nice(args.nice, "the worker")  # before torch starts its threads: they inherit it
    if not_set:
        print(f"dolly worker: {not_set}", file=sys.stderr)
    from worker.experiments import run_any_job

    run_worker(
        Settings(),
        worker_id=args.name,
        max_jobs=args.max_jobs,
        exit_when_idle=args.exit_when_idle,
        run_job=run_any_job,
    )
    return 0


def _run_experiment_paper(args: argparse.Namespace) -> int:
    import shlex
    from pathlib import Path

    from worker.experiments import ExperimentConfig, run_paper_experiment
    from worker.ray_sweep import RaySweepConfig, RayUnavailableError  # Ray itself only with --ray

    config = ExperimentConfig(
        task=args.task,
        shot=args.shot,
        total_timesteps=args.steps,
        seeds=args.seeds,
        demos_per_level=args.demos,
        algos=tuple(a.strip() for a in args.algos.split(",") if a.strip()),
        diversity=tuple(d.strip() for d in args.diversity.split(",") if d.strip()),
        eval_episodes=args.eval_episodes,
        train_overrides=_config_overrides(args.set),
        algo_overrides=_algo_overrides(args.set_for),
        preset=args.preset,
    )
    ray = (
        RaySweepConfig(address=args.ray, cpus_per_trial=args.ray_cpus, ship_code=args.ray_ship_code)
        if args.ray
        else None
    )
    command = "dolly " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    try:
        report = run_paper_experiment(config, Path(args.out), workers=args.workers, command=command, ray=ray)
    except RayUnavailableError as error:  # Ray not installed, or the cluster out of reach
        print(f"dolly experiment paper: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {report}")
    return 0


def _run_experiment_report(args: argparse.Namespace) -> int:
    from worker.experiment_report import rewrite_report

    try:
        print(f"wrote {rewrite_report(args.results, args.out)}")
    except ValueError as error:
        print(f"dolly experiment report: error: {error}", file=sys.stderr)
        return 2
    return 0


def _run_experiment_robustness(args: argparse.Namespace) -> int:
    from worker.robustness import robustness_report

    try:
        ids = [int(part) for part in args.policies.split(",") if part.strip()]
    except ValueError:
        print(f"dolly experiment robustness: error: --policies takes ids, got {args.policies!r}", file=sys.stderr)
        return 2
    print(f"wrote {robustness_report(args.data, ids, args.out, args.bullet_episodes)}")
    return 0


def _run_bench_train(args: argparse.Namespace) -> int:
    from worker.bench import bench_train, format_train_report

    report = bench_train(
        steps=args.steps,
        n_envs=args.n_envs,
        eval_one_by_one=not args.no_eval_baseline,
        learn_steps=args.learn_steps,
        learn_n_envs=args.learn_n_envs,
        demos=args.demos,
    )
    print(format_train_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_td3(args: argparse.Namespace) -> int:
    from worker.bench import bench_td3, format_td3_report

    report = bench_td3(minutes=args.minutes, ratios=args.ratios, eval_episodes=args.eval_episodes)
    print(format_td3_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_agent(args: argparse.Namespace) -> int:
    import tempfile

    from robot.agent.bench import bench_agent, format_agent_report

    with tempfile.TemporaryDirectory(prefix="dolly-bench-agent-") as folder:
        policy = args.policy or fresh_policy_folder(Path(folder))
        report = bench_agent(policy, inferences=args.inferences, seconds=args.seconds)
    print(format_agent_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_realtime(args: argparse.Namespace) -> int:
    import tempfile

    from robot.agent.bench import bench_realtime_runs, format_realtime_report

    with tempfile.TemporaryDirectory(prefix="dolly-bench-realtime-") as folder:
        policy = args.policy or fresh_policy_folder(Path(folder))
        report = bench_realtime_runs(
            policy,
            runs=args.runs,
            load=max(0, args.load),
            frame_hz=args.frame_hz,
            max_seconds=args.max_seconds,
            nice_levels=args.nice,
        )
    print(format_realtime_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def fresh_policy_folder(folder: Path) -> Path:
    """An untrained PPO policy of the Base task, exported as the worker does (same graph size)."""
    from stable_baselines3 import PPO

    from robot.envs.dolly_in import DollyInEnv
    from worker.export import export_onnx, make_contract, write_contract

    model = PPO("MlpPolicy", DollyInEnv(task="base"), device="cpu", policy_kwargs={"net_arch": [64, 64]})
    onnx = export_onnx(model.policy, folder / "policy.onnx")
    write_contract(make_contract("base", "ppo", 0, onnx), folder / "contract.json")
    return folder


def _studio() -> Any:
    from app.core.config import Settings
    from app.studio import Studio

    return Studio(Settings())
