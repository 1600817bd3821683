"""The `dolly` command.

Every subcommand imports what it needs when it runs, so `dolly --help` and the
server's commands never pay for torch or pybullet.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _add_sim(commands: argparse._SubParsersAction) -> None:
    from robot.config import DYNAMICS_NAMES
    from robot.expert import DEFAULT_OPERATOR, OPERATORS
    from robot.framing import SENSOR_NAMES
    from robot.starts import START_SPECS

    sim = commands.add_parser(
        "sim",
        help="run the scripted expert in the simulator and score it",
        description="Run the scripted expert for N episodes and print the paper's metrics.",
    )
    sim.add_argument("--task", choices=("base", "full"), default="base")
    sim.add_argument(
        "--start",
        choices=START_SPECS,
        default="random",
        help="start position, diversity level, canonical start or random (default)",
    )
    sim.add_argument("--episodes", type=_positive_int, default=10)
    sim.add_argument("--sensor", choices=SENSOR_NAMES, default="analytic")
    sim.add_argument("--dynamics", choices=DYNAMICS_NAMES, default="kinematic")
    sim.add_argument(
        "--operator",
        choices=tuple(OPERATORS),
        default=DEFAULT_OPERATOR,
        help=f"operator model of the expert (default {DEFAULT_OPERATOR}; 'none' is the bare PD)",
    )
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--max-steps", type=_positive_int, default=None, help="episode limit in control steps")
    sim.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    sim.add_argument("--video", metavar="PATH", help="write the camera view with its overlay (.mp4, .avi or .gif)")
    sim.set_defaults(handler=_run_sim)


def _run_sim(args: argparse.Namespace) -> int:
    import numpy as np

    from robot.envs.dolly_in import DollyInEnv
    from robot.evaluation import EpisodeResult, run_episode, run_episodes, summarize
    from robot.expert import ScriptedExpert
    from robot.video import VIDEO_SUFFIXES, write_video

    if args.video and not args.video.lower().endswith(VIDEO_SUFFIXES):
        raise SystemExit(f"dolly sim: --video must end in one of {', '.join(VIDEO_SUFFIXES)}")
    expert = ScriptedExpert(args.task, args.operator, seed=args.seed)
    results: list[EpisodeResult] = []
    frames: list[np.ndarray] = []
    if args.dynamics == "kinematic" and args.sensor == "analytic" and not args.video:
        # All episodes at once on the batched env (the expert drives them side by side).
        episodes = [(args.start, args.seed + episode) for episode in range(args.episodes)]
        results = run_episodes(expert, args.task, episodes, max_steps=args.max_steps)
    else:
        env = DollyInEnv(
            task=args.task, dynamics=args.dynamics, sensor=args.sensor, start=args.start, max_steps=args.max_steps
        )
        try:
            for episode in range(args.episodes):
                result, trace = run_episode(env, expert, seed=args.seed + episode, record_frames=bool(args.video))
                results.append(result)
                caption = f"{args.task} | episode {episode + 1}/{args.episodes} | {result.start}"
                frames.extend(_caption(frame, caption) for frame in trace.frames)
        finally:
            env.close()
    summary = summarize(results)
    summary.update(
        task=args.task,
        start=args.start,
        sensor=args.sensor,
        dynamics=args.dynamics,
        operator=args.operator,
        seed=args.seed,
    )
    if args.video:
        path = write_video(args.video, frames, fps=30.0)
        summary["video"] = str(path)
    if args.json:
        print(json.dumps(summary))
    else:
        print(_sim_table(summary, results))
        if args.video:
            print(f"\nwrote the camera view ({len(frames)} frames) to {summary['video']}")
    return 0


def _caption(frame: Any, caption: str) -> Any:
    import cv2

    image = frame.copy()
    scale = max(1, image.shape[1] // 240)
    cv2.putText(
        image,
        caption,
        (4 * scale, image.shape[0] - 6 * scale),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.3 * scale,
        (235, 235, 235),
        1,
        cv2.LINE_AA,
    )
    return image


def _sim_table(summary: dict[str, Any], results: Sequence[Any]) -> str:
    header = (
        f"dolly sim: {summary['task']} task, start {summary['start']}, {summary['dynamics']} dynamics, "
        f"{summary['sensor']} sensor, operator {summary['operator']}, seed {summary['seed']}"
    )
    rows = [
        header,
        "",
        f"{'start':<7} {'episodes':>8} {'framed':>7} {'success':>8} {'return':>14} {'area err':>9} "
        f"{'x err':>7} {'y err':>7} {'length':>7}",
    ]
    by_start: dict[str, list[Any]] = {}
    for r in results:
        by_start.setdefault(r.start, []).append(r)
    from robot.evaluation import summarize

    groups = sorted(by_start.items()) + ([("all", list(results))] if len(by_start) > 1 else [])
    for name, group in groups:
        s = summarize(group)
        rows.append(
            f"{name:<7} {s['episodes']:>8} {s['framed_rate']:>7.0%} {s['success_rate']:>8.0%} "
            f"{s['mean_return']:>7.2f} +-{s['std_return']:>5.2f} {s['mean_final_area_error']:>9.2f} "
            f"{s['mean_final_x_error']:>7.2f} {s['mean_final_y_error']:>7.2f} {s['mean_length']:>7.0f}"
        )
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(summary["outcomes"].items()))
    rows += ["", f"outcomes: {outcomes}"]
    return "\n".join(rows)


def _add_bench(commands: argparse._SubParsersAction) -> None:
    from robot.priority import AGENT_NICE

    bench = commands.add_parser("bench", help="benchmarks that print their figures")
    targets = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    env = targets.add_parser("env", help="env steps/s per dynamics x sensor, and render frames/s")
    env.add_argument("--task", choices=("base", "full"), default="base")
    env.add_argument("--seconds", type=float, default=2.0, help="measuring time per figure")
    env.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    env.set_defaults(handler=_run_bench_env)
    library = targets.add_parser("library", help="list / tag-update latency with many demos, and save time")
    library.add_argument("--demos", type=_positive_int, default=10_000)
    library.add_argument("--queries", type=_positive_int, default=200)
    library.add_argument("--saves", type=_positive_int, default=40)
    library.add_argument(
        "--database-url", help="run on this (empty) database, e.g. postgresql+psycopg://...; default: a new SQLite file"
    )
    library.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    library.set_defaults(handler=_run_bench_library)
    teleop = targets.add_parser("teleop", help="teleop frames/s and input-to-frame latency over a WebSocket")
    teleop.add_argument("--seconds", type=float, default=10.0)
    teleop.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    teleop.set_defaults(handler=_run_bench_teleop)
    train = targets.add_parser("train", help="PPO and GAIL frames/s on DollyIn-Base-v0 vs PPO on Pendulum-v1")
    train.add_argument("--steps", type=_positive_int, default=100_000, help="steps per measured run")
    train.add_argument(
        "--n-envs", type=_int_list, default=(8, 32, 64), help="envs per learner to measure, e.g. 8,32,64"
    )
    train.add_argument(
        "--no-eval-baseline",
        action="store_true",
        help="skip the one-by-one evaluation that the batched one is timed against",
    )
    train.add_argument("--learn-steps", type=int, default=0, help="also train GAIL (Base) this long and evaluate it")
    train.add_argument("--learn-n-envs", type=_int_list, default=(64,), help="envs of those GAIL runs, e.g. 8,64")
    train.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    train.set_defaults(handler=_run_bench_train)
    td3 = targets.add_parser("td3", help="TD3's update ratio against wall-clock time (Base task)")
    td3.add_argument("--minutes", type=float, default=3.0, help="training time per update ratio")
    td3.add_argument("--ratios", type=_float_list, default=(1.0, 0.5, 0.25, 0.125), help="updates per env step")
    td3.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    td3.set_defaults(handler=_run_bench_td3)
    agent = targets.add_parser("agent", help="ONNX inference latency and control-loop jitter on the twin")
    agent.add_argument("--policy", type=Path, help="a policy folder (policy.onnx, contract.json); default: a new one")
    agent.add_argument("--seconds", type=float, default=20.0, help="real-time twin runs for this long")
    agent.add_argument("--inferences", type=_positive_int, default=5000)
    agent.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    agent.set_defaults(handler=_run_bench_agent)
    realtime = targets.add_parser("realtime", help="real-time twin runs from P1-P5 on a busy machine: watchdog stops")
    realtime.add_argument(
        "--policy", type=Path, help="a policy folder (policy.onnx, contract.json); default: a new one"
    )
    realtime.add_argument("--runs", type=_positive_int, default=20)
    realtime.add_argument(
        "--load", type=int, default=12, help="processes spinning on the cores meanwhile (default 12; 0: none)"
    )
    realtime.add_argument(
        "--nice",
        type=_nice_list,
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


def _run_bench_env(args: argparse.Namespace) -> int:
    from robot.bench import bench_env, format_report

    report = bench_env(task=args.task, seconds=args.seconds)
    print(format_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_library(args: argparse.Namespace) -> int:
    from app.library.bench import bench_library, format_library_report

    report = bench_library(demos=args.demos, queries=args.queries, saves=args.saves, database_url=args.database_url)
    print(format_library_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_teleop(args: argparse.Namespace) -> int:
    from app.teleop.bench import bench_teleop, format_teleop_report

    report = bench_teleop(seconds=args.seconds)
    print(format_teleop_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_train(args: argparse.Namespace) -> int:
    from worker.bench import bench_train, format_train_report

    report = bench_train(
        steps=args.steps,
        n_envs=args.n_envs,
        eval_one_by_one=not args.no_eval_baseline,
        learn_steps=args.learn_steps,
        learn_n_envs=args.learn_n_envs,
    )
    print(format_train_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_td3(args: argparse.Namespace) -> int:
    from worker.bench import bench_td3, format_td3_report

    report = bench_td3(minutes=args.minutes, ratios=args.ratios)
    print(format_td3_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_agent(args: argparse.Namespace) -> int:
    import tempfile

    from robot.agent.bench import bench_agent, format_agent_report

    with tempfile.TemporaryDirectory(prefix="dolly-bench-agent-") as folder:
        policy = args.policy or _fresh_policy_folder(Path(folder))
        report = bench_agent(policy, inferences=args.inferences, seconds=args.seconds)
    print(format_agent_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_realtime(args: argparse.Namespace) -> int:
    import tempfile

    from robot.agent.bench import bench_realtime_runs, format_realtime_report

    with tempfile.TemporaryDirectory(prefix="dolly-bench-realtime-") as folder:
        policy = args.policy or _fresh_policy_folder(Path(folder))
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


def _fresh_policy_folder(folder: Path) -> Path:
    """An untrained PPO policy of the Base task, exported as the worker does (same graph size)."""
    from stable_baselines3 import PPO

    from robot.envs.dolly_in import DollyInEnv
    from worker.export import export_onnx, make_contract, write_contract

    model = PPO("MlpPolicy", DollyInEnv(task="base"), device="cpu", policy_kwargs={"net_arch": [64, 64]})
    onnx = export_onnx(model.policy, folder / "policy.onnx")
    write_contract(make_contract("base", "ppo", 0, onnx), folder / "contract.json")
    return folder


def _add_tune_reward(commands: argparse._SubParsersAction) -> None:
    tune = commands.add_parser(
        "tune-reward",
        help="the grid search that chose the reward coefficients",
        description="Score a grid of reward coefficients on expert, random, stalled and jittery episodes.",
    )
    tune.add_argument("--episodes", type=_positive_int, default=30, help="episodes per policy and task")
    tune.add_argument("--seed", type=int, default=0)
    tune.add_argument("--json", action="store_true")
    tune.set_defaults(handler=_run_tune_reward)


def _run_tune_reward(args: argparse.Namespace) -> int:
    from robot.reward_search import format_search, search

    report = search(episodes=args.episodes, seed=args.seed)
    print(json.dumps(report) if args.json else format_search(report))
    return 0


def _studio() -> Any:
    from app.core.config import Settings
    from app.studio import Studio

    return Studio(Settings())


def _add_serve(commands: argparse._SubParsersAction) -> None:
    serve = commands.add_parser(
        "serve",
        help="start the API server (uvicorn)",
        description="Serve the studio's REST API on DOLLY_HOST:DOLLY_PORT (127.0.0.1:8000 by default).",
    )
    serve.add_argument("--port", type=int, help="port (default DOLLY_PORT or 8000)")
    serve.add_argument("--host", help="host (default DOLLY_HOST or 127.0.0.1)")
    serve.set_defaults(handler=_run_serve)


def _run_serve(args: argparse.Namespace) -> int:
    from app.api.main import create_app
    from app.core.config import Settings
    from app.launcher import make_server, serve
    from app.security.cli import sign_in_banner

    overrides = {k: v for k, v in (("port", args.port), ("host", args.host)) if v is not None}
    settings = Settings(**overrides)
    settings.check_safe_to_serve()
    app = create_app(settings)
    print(
        f"Dolly Studio API on http://{settings.host}:{settings.port} (data in {settings.data_dir})",
        flush=True,
    )
    print("\n".join(sign_in_banner(settings, app.state.studio.accounts)), flush=True)
    serve(make_server(app, settings))  # Ctrl-C or SIGTERM: stopped within 10 s, status 0
    return 0


def _add_up(commands: argparse._SubParsersAction) -> None:
    up = commands.add_parser(
        "up",
        help="start the studio: API and browser UI, worker, twin robot, 3D viewer, sample demos on first start",
        description="Start the whole studio on DOLLY_HOST (127.0.0.1): the API server serving the UI, "
        "and the 3D viewer. An empty library gets sample demos. Ctrl-C stops everything.",
    )
    up.add_argument("--port", type=int, help="API and UI port (default DOLLY_PORT or 8000)")
    up.add_argument("--viewer-port", type=int, help="3D viewer port (default DOLLY_VIEWER_PORT or 8080)")
    up.add_argument("--no-viewer", action="store_true", help="run without the 3D viewer")
    up.add_argument("--no-samples", action="store_true", help="do not seed sample demos into an empty library")
    up.add_argument("--no-worker", action="store_true", help="run without a training worker")
    up.add_argument("--no-twin", action="store_true", help="run without the twin robot's agent")
    up.set_defaults(handler=_run_up)


def _run_up(args: argparse.Namespace) -> int:
    from app.core.config import Settings
    from app.launcher import run_studio

    overrides = {k: v for k, v in (("port", args.port), ("viewer_port", args.viewer_port)) if v is not None}
    run_studio(
        Settings(**overrides),
        with_viewer=not args.no_viewer,
        seed=not args.no_samples,
        with_worker=not args.no_worker,
        with_twin=not args.no_twin,
    )
    return 0


def _add_training(commands: argparse._SubParsersAction) -> None:
    train = commands.add_parser(
        "train",
        help="queue a training job (a `dolly worker` runs it)",
        description="Queue a training job; with --wait, follow it to the end and print the policy id.",
    )
    train.add_argument("--algo", choices=("gail", "ppo", "bc", "td3"), required=True)
    train.add_argument("--task", choices=("base", "full"), required=True)
    train.add_argument("--dataset", type=_positive_int, help="dataset version id (the demos of GAIL and BC)")
    train.add_argument("--steps", type=_positive_int, help="env steps (default 1,000,000; presets set their own)")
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
    worker.add_argument("--max-jobs", type=_positive_int)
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

    experiment = commands.add_parser("experiment", help="the paper's experiments")
    kinds = experiment.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    paper = kinds.add_parser("paper", help="Table I and the learning curves (GAIL vs PPO vs BC vs TD3 vs expert)")
    paper.add_argument("--task", choices=("base", "full"), required=True)
    paper.add_argument("--steps", type=_positive_int, default=1_000_000, help="env steps per run")
    paper.add_argument("--seeds", type=_positive_int, default=3)
    paper.add_argument("--demos", type=_positive_int, default=25, help="demos per diversity level")
    paper.add_argument("--algos", default="gail,ppo,bc,td3")
    paper.add_argument(
        "--diversity", default="low,moderate,high", help="GAIL's diversity levels (Table I's row is high)"
    )
    paper.add_argument(
        "--preset",
        choices=("quick", "paper"),
        help="every run is the Train page's one-click preset (its budget instead of --steps)",
    )
    paper.add_argument("--eval-episodes", type=_positive_int, default=100)
    paper.add_argument("--workers", type=_positive_int, default=2)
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
    paper.add_argument("--ray-cpus", type=_positive_int, default=1, help="CPUs (and torch threads) per trial on Ray")
    paper.add_argument(
        "--ray-ship-code",
        action="store_true",
        help="upload this checkout's code with the Ray job (for nodes with dolly's dependencies but not its code)",
    )
    paper.set_defaults(handler=_run_experiment_paper)
    sim2real = kinds.add_parser(
        "sim2real", help="Tables II to V: policies side by side on the twin (deploy, campaign, report)"
    )
    sim2real.add_argument("--data", type=Path, required=True, help="the data folder whose registry holds the policies")
    sim2real.add_argument("--policies", required=True, help="policy ids, comma-separated (e.g. GAIL's and TD3's)")
    sim2real.add_argument("--runs-per-start", type=_positive_int, default=3)
    sim2real.add_argument("--random-runs", type=int, default=75)
    sim2real.add_argument("--seed", type=int, default=0)
    sim2real.add_argument("--out", type=Path, required=True)
    sim2real.set_defaults(handler=_run_experiment_sim2real)
    robustness = kinds.add_parser(
        "robustness", help="policies beyond their training: farther, wider starts, heading noise, bullet physics"
    )
    robustness.add_argument("--data", type=Path, required=True, help="the data folder whose registry holds them")
    robustness.add_argument("--policies", required=True, help="policy ids, comma-separated")
    robustness.add_argument("--bullet-episodes", type=_positive_int, default=20, help="episodes on bullet (slow)")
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
    run_worker(Settings(), worker_id=args.name, max_jobs=args.max_jobs, exit_when_idle=args.exit_when_idle)
    return 0


def _run_experiment_paper(args: argparse.Namespace) -> int:
    import shlex
    from pathlib import Path

    from worker.experiments import ExperimentConfig, run_paper_experiment
    from worker.ray_sweep import RaySweepConfig, RayUnavailableError  # Ray itself only with --ray

    config = ExperimentConfig(
        task=args.task,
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
    from worker.experiments import rewrite_report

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


def _run_experiment_sim2real(args: argparse.Namespace) -> int:
    import shlex
    import time

    from app.robots.sim2real_experiment import run_campaigns, write_sim2real_report

    policy_ids = [int(p) for p in args.policies.split(",") if p.strip()]
    started = time.monotonic()
    reports = run_campaigns(args.data, policy_ids, args.runs_per_start, args.random_runs, args.seed)
    command = "dolly " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    print(f"wrote {write_sim2real_report(reports, args.out, command, time.monotonic() - started)}")
    return 0


def _add_openapi(commands: argparse._SubParsersAction) -> None:
    spec = commands.add_parser("openapi", help="print the REST API's OpenAPI spec (JSON)")
    spec.add_argument("--out", help="write it to this file instead, only if it changed")
    spec.set_defaults(handler=_run_openapi)


def _run_openapi(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    from app.api.main import create_app
    from app.core.config import Settings

    with tempfile.TemporaryDirectory() as folder:  # the spec needs an app, not the user's data
        app = create_app(Settings(data_dir=Path(folder)))
        text = json.dumps(app.openapi(), indent=2) + "\n"
        app.state.studio.close()
    if args.out is None:
        print(text, end="")
        return 0
    out = Path(args.out)
    # Unchanged, the file keeps its time, so that `make` does not rebuild the UI for nothing.
    if not out.exists() or out.read_text() != text:
        out.write_text(text)
    return 0


def _add_demos(commands: argparse._SubParsersAction) -> None:
    from robot.expert import DEFAULT_OPERATOR, OPERATORS
    from robot.starts import DIVERSITY_LEVELS

    demos = commands.add_parser("demos", help="the demo library: seed, list, export, import")
    actions = demos.add_subparsers(dest="action", required=True, metavar="ACTION")

    seed = actions.add_parser("seed", help="record scripted-expert demos, tagged synthetic")
    seed.add_argument("--task", choices=("base", "full"), required=True)
    seed.add_argument("--count", type=_positive_int, default=25)
    seed.add_argument("--diversity", choices=tuple(DIVERSITY_LEVELS), default="high")
    seed.add_argument("--operator", choices=tuple(OPERATORS), default=DEFAULT_OPERATOR)
    seed.add_argument("--seed", type=int, default=0)
    seed.set_defaults(handler=_run_demos_seed)

    listing = actions.add_parser("list", help="list demos (newest first)")
    listing.add_argument("--task", choices=("base", "full"))
    listing.add_argument("--tag", action="append", default=[], help="repeatable; any of them")
    listing.add_argument("--limit", type=_positive_int, default=50)
    listing.add_argument("--trash", action="store_true", help="list the trash")
    listing.add_argument("--json", action="store_true")
    listing.set_defaults(handler=_run_demos_list)

    export = actions.add_parser("export", help="write a dataset version as an imitation or LeRobot dataset")
    export.add_argument("version", type=_positive_int, help="the dataset version's id")
    export.add_argument("--format", choices=("imitation", "lerobot"), default="imitation")
    export.add_argument("--out", required=True, help="folder to create")
    export.set_defaults(handler=_run_demos_export)

    importing = actions.add_parser("import", help="import an imitation-format dataset (folder or zip)")
    importing.add_argument("path")
    importing.add_argument("--task", choices=("base", "full"), help="default: inferred from the observations")
    importing.add_argument("--operator", default="")
    importing.add_argument("--tag", action="append", default=[])
    importing.set_defaults(handler=_run_demos_import)


def _run_demos_seed(args: argparse.Namespace) -> int:
    from app.library.seeding import seed_demos

    studio = _studio()
    try:

        def progress(index: int, demo: Any) -> None:
            outcome = "success" if demo.success else "no success"
            print(f"  demo {demo.id}: {demo.start}, {demo.length} steps, {outcome}", flush=True)

        print(f"recording {args.count} {args.task} demos ({args.diversity} diversity, operator {args.operator})")
        demos = seed_demos(studio.library, args.task, args.count, args.diversity, args.operator, args.seed, progress)
        print(f"saved {len(demos)} demos, ids {demos[0].id}..{demos[-1].id}, tagged synthetic")
    finally:
        studio.close()
    return 0


def _run_demos_list(args: argparse.Namespace) -> int:
    from app.library.filters import DemoFilter

    studio = _studio()
    try:
        demos, total = studio.library.search(
            DemoFilter(task=args.task, tag=args.tag, trash=args.trash), limit=args.limit
        )
        rows = studio.library.public_demos(demos)  # as the API answers them, outlier peers included
    finally:
        studio.close()
    if args.json:
        print(json.dumps({"items": [r.model_dump(mode="json") for r in rows], "total": total}))
        return 0
    print(
        f"{'id':>6} {'task':<5} {'start':<7} {'status':<10} {'steps':>6} {'ok':>3} {'rating':>6} {'outlier':>7}  tags"
    )
    for r in rows:
        print(
            f"{r.id:>6} {r.task:<5} {r.start:<7} {r.status:<10} {r.length:>6} "
            f"{'yes' if r.success else 'no':>3} {r.rating or '-':>6} {'yes' if r.outlier else '':>7}  "
            f"{', '.join(r.tags)}"
        )
    print(f"{len(rows)} of {total} demos")
    return 0


def _run_demos_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out} exists and is not empty")
    studio = _studio()
    try:
        version = studio.datasets.version(args.version)
        studio.datasets.export_dir(version, args.format, out)
    finally:
        studio.close()
    print(f"wrote dataset version {args.version} ({len(version.demo_ids)} demos, {args.format} format) to {out}")
    return 0


def _run_demos_import(args: argparse.Namespace) -> int:
    import io
    import zipfile
    from pathlib import Path

    path = Path(args.path)
    if path.is_dir():
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for file in sorted(p for p in path.rglob("*") if p.is_file()):
                archive.write(file, file.relative_to(path).as_posix())
        content = buffer.getvalue()
    elif path.is_file():
        content = path.read_bytes()
    else:
        raise ValueError(f"{path} does not exist")
    studio = _studio()
    try:
        task, created = studio.library.import_upload(content, args.task, args.operator, args.tag)
    finally:
        studio.close()
    print(f"imported {len(created)} {task} demos, ids {created[0]}..{created[-1]}")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _nice_list(text: str) -> tuple[int, ...]:
    """Comma-separated nice values ("0,-10"), each -20 to 19."""
    try:
        values = tuple(int(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected nice values separated by commas, got {text!r}") from error
    if not all(-20 <= value <= 19 for value in values):
        raise argparse.ArgumentTypeError(f"a nice value is between -20 and 19, got {text!r}")
    return values


def _int_list(text: str) -> tuple[int, ...]:
    """Comma-separated positive integers ("8,32,64")."""
    try:
        values = tuple(_positive_int(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from error
    return values


def _float_list(text: str) -> tuple[float, ...]:
    """Comma-separated positive numbers ("1,0.5,0.25")."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from error
    if not all(0 < value < float("inf") for value in values):
        raise argparse.ArgumentTypeError(f"every number must be positive and finite, got {text!r}")
    return values


def _add_agent(commands: argparse._SubParsersAction) -> None:
    from robot.priority import AGENT_NICE

    agent = commands.add_parser(
        "agent",
        help="run the robot agent: connect to a studio, take deployed policies, run them",
        description=(
            "Connect out to a studio, register this robot, and run the policies it deploys. "
            "The token comes from `POST /api/robots` (or DOLLY_AGENT_TOKEN). See docs/robot.md."
        ),
    )
    agent.add_argument("--studio", default="http://127.0.0.1:8000", help="the studio's URL")
    agent.add_argument("--token", default=None, help="the robot's token (default: DOLLY_AGENT_TOKEN)")
    agent.add_argument(
        "--register",
        action="store_true",
        help=(
            "register this robot in the studio's database (DOLLY_DATABASE_URL), or give it a fresh "
            "token if it is registered, and use that token, as dolly up does for its twin"
        ),
    )
    agent.add_argument("--name", required=True, help="the robot's name, as registered")
    agent.add_argument("--backend", choices=("twin", "ros2"), default="twin")
    agent.add_argument("--state-dir", type=Path, default=None, help="where the deployed policy is kept")
    agent.add_argument("--seed", type=int, default=0, help="the twin's draws of friction, mass, lag, latency")
    agent.add_argument(
        "--deadline-ms",
        type=float,
        default=None,
        help="the watchdog stops the robot when the loop sends no command for this long "
        "(default: three control periods, 100 ms at 30 Hz)",
    )
    agent.add_argument(
        "--nice",
        type=int,
        default=AGENT_NICE,
        help=f"the agent's CPU priority, -20 (highest) to 19 (default {AGENT_NICE}: the control loop comes "
        "first on a busy machine; below 0 needs root or CAP_SYS_NICE, else the agent says so and goes on)",
    )
    agent.add_argument(
        "--keep-running-without-studio",
        action="store_true",
        help="finish a run when the studio goes away (default: stop the robot)",
    )
    agent.set_defaults(handler=_run_agent)


def _run_agent(args: argparse.Namespace) -> int:
    import logging
    import os
    import signal

    from robot.agent.agent import Agent, AgentOptions, TokenRefusedError
    from robot.agent.backend import RobotBackend
    from robot.agent.safety import SafetyLimits
    from robot.priority import current_nice, set_nice

    # First, before any thread starts: the threads the agent makes (the control loop's among
    # them) inherit the priority.
    not_raised = set_nice(args.nice, "the agent")
    if args.register and args.token:
        raise ValueError("--register makes a fresh token: give it or --token, not both")
    token: str | None
    if args.register:
        from app.robots.registry import RobotRegistry

        studio = _studio()
        try:
            _, token = RobotRegistry(studio.db).register(args.name, args.backend)
        finally:
            studio.close()
    else:
        token = args.token or os.environ.get("DOLLY_AGENT_TOKEN")
    if not token:
        raise ValueError("give the robot's token with --token or DOLLY_AGENT_TOKEN, or use --register")
    backend: RobotBackend
    if args.backend == "twin":
        from robot.agent.twin import TwinRobot

        backend = TwinRobot(seed=args.seed)
    else:
        try:
            from robot.agent.ros2_node import RclpyTransport
        except ImportError as error:
            raise ValueError(f"the ros2 backend needs ROS 2 (rclpy) installed and sourced: {error}") from None
        from robot.agent.ros2 import Ros2Robot

        backend = Ros2Robot(RclpyTransport())
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if not_raised:
        busy = "on a busy machine the watchdog may stop real-time runs"
        logging.getLogger("dolly.agent").warning("%s; %s", not_raised, busy)
    state_dir = args.state_dir or Path("data") / "agent" / args.name
    if args.deadline_ms is not None and not 10 <= args.deadline_ms <= 5000:
        raise ValueError(f"--deadline-ms must be between 10 and 5000, got {args.deadline_ms}")
    limits = SafetyLimits.for_robot(
        stop_on_studio_lost=not args.keep_running_without_studio,
        deadline_s=None if args.deadline_ms is None else args.deadline_ms / 1000,
    )
    agent = Agent(backend, AgentOptions(args.studio, token, args.name, state_dir, limits=limits))
    signal.signal(signal.SIGTERM, lambda *_: agent.shutdown())
    print(f"dolly agent {args.name} ({args.backend}, nice {current_nice()}) connecting to {args.studio}", flush=True)
    try:
        agent.run_forever()
    except KeyboardInterrupt:
        pass
    except TokenRefusedError as error:
        print(f"dolly agent: {error}", file=sys.stderr)
        return 3
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dolly",
        description="Dolly Studio: teach a filming robot a dolly-in shot by demonstration.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_sim(commands)
    _add_bench(commands)
    _add_tune_reward(commands)
    _add_serve(commands)
    _add_demos(commands)
    _add_openapi(commands)
    _add_up(commands)
    _add_training(commands)
    _add_agent(commands)
    from app.security.cli import add_access_commands  # light: no torch, no pybullet

    add_access_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from app.library.demos import ConflictError, NotFoundError

    try:
        return int(args.handler(args))
    except (ValueError, NotFoundError, ConflictError) as error:
        print(f"dolly {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
