"""The robot's commands: `dolly sim`, `dolly tune-reward`, `dolly agent`, `dolly bench env`.

Each command imports what it needs when it runs, so `dolly --help` never pays for torch
or pybullet. `dolly.cli` assembles these with the worker's and the studio's.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from robot.cli_args import positive_int

RegisterRobot = Callable[[str, str], str]
"""`(name, backend) -> token`: registers a robot in the studio's database (`dolly agent
--register`); the studio's part provides it (`app.cli.register_robot`), as the robot's
code imports nothing of the studio's."""


def add_commands(commands: argparse._SubParsersAction, register_robot: RegisterRobot | None = None) -> None:
    _add_sim(commands)
    _add_shots(commands)
    _add_tune_reward(commands)
    _add_agent(commands, register_robot)


def add_bench_targets(targets: argparse._SubParsersAction) -> None:
    env = targets.add_parser("env", help="env steps/s per dynamics x sensor, and render frames/s")
    env.add_argument("--task", choices=("base", "full"), default="base")
    env.add_argument("--seconds", type=float, default=2.0, help="measuring time per figure")
    env.add_argument(
        "--min-calls",
        type=positive_int,
        help="least calls per figure, instead of each figure's own (2,000 env steps, 100 with an image "
        "sensor, 200 batched steps, 30 frames): a quick smoke run, not a measurement",
    )
    env.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    env.set_defaults(handler=_run_bench_env)


def _add_sim(commands: argparse._SubParsersAction) -> None:
    from robot.config import DYNAMICS_NAMES
    from robot.expert import DEFAULT_OPERATOR, OPERATORS
    from robot.framing_sensors import SENSOR_NAMES
    from robot.shots import DEFAULT_SHOT, SHOT_NAMES
    from robot.starts import START_SPECS

    sim = commands.add_parser(
        "sim",
        help="run the scripted expert in the simulator and score it",
        description="Run the scripted expert for N episodes and print the paper's metrics.",
    )
    sim.add_argument("--task", choices=("base", "full"), default="base")
    sim.add_argument("--shot", choices=SHOT_NAMES, default=DEFAULT_SHOT, help="the move (default dolly_in)")
    sim.add_argument(
        "--start",
        choices=START_SPECS,
        default="random",
        help="start position, diversity level, canonical start or random (default)",
    )
    sim.add_argument("--episodes", type=positive_int, default=10)
    sim.add_argument("--sensor", choices=SENSOR_NAMES, default="analytic")
    sim.add_argument("--dynamics", choices=DYNAMICS_NAMES, default="kinematic")
    sim.add_argument(
        "--operator",
        choices=tuple(OPERATORS),
        default=DEFAULT_OPERATOR,
        help=f"operator model of the expert (default {DEFAULT_OPERATOR}; 'none' is the bare PD)",
    )
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--max-steps", type=positive_int, default=None, help="episode limit in control steps")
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
    from robot.shots import get_shot, shot_config

    try:
        get_shot(args.shot).validate_task(args.task)
    except ValueError as error:
        raise SystemExit(f"dolly sim: {error}") from None
    expert = ScriptedExpert(args.task, args.operator, seed=args.seed, shot=args.shot)
    results: list[EpisodeResult] = []
    frames: list[np.ndarray] = []
    if args.dynamics == "kinematic" and args.sensor == "analytic" and not args.video:
        # All episodes at once on the batched env (the expert drives them side by side).
        episodes = [(args.start, args.seed + episode) for episode in range(args.episodes)]
        results = run_episodes(expert, args.task, episodes, max_steps=args.max_steps, config=shot_config(args.shot))
    else:
        env = DollyInEnv(
            task=args.task,
            dynamics=args.dynamics,
            sensor=args.sensor,
            start=args.start,
            max_steps=args.max_steps,
            shot=args.shot,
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
        shot=args.shot,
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
        f"dolly sim: {summary['shot']}, {summary['task']} task, start {summary['start']}, "
        f"{summary['dynamics']} dynamics, "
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


def _run_bench_env(args: argparse.Namespace) -> int:
    from robot.bench import bench_env, format_report

    report = bench_env(task=args.task, seconds=args.seconds, min_calls=args.min_calls)
    print(format_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _add_shots(commands: argparse._SubParsersAction) -> None:
    shots = commands.add_parser(
        "shots",
        help="every shot performed by the scripted expert: scored, and drawn from above",
        description="Score the scripted expert on every shot and control from random starts; "
        "--figure draws the shots' paths (docs/task.md).",
    )
    shots.add_argument("--episodes", type=positive_int, default=50, help="episodes per shot and control")
    shots.add_argument("--seed", type=int, default=0)
    shots.add_argument("--figure", metavar="PNG", help="also draw every shot's paths (Full control) to this file")
    shots.add_argument("--json", action="store_true")
    shots.set_defaults(handler=_run_shots)


def _run_shots(args: argparse.Namespace) -> int:
    from pathlib import Path

    from robot.expert import DEFAULT_OPERATOR
    from robot.shot_figure import draw_shots, format_scores, score_shots

    rows = score_shots(args.episodes, args.seed)
    print(json.dumps(rows) if args.json else format_scores(rows, args.episodes, DEFAULT_OPERATOR))
    if args.figure:
        print(f"figure: {draw_shots(Path(args.figure), args.seed)}")
    return 0


def _add_tune_reward(commands: argparse._SubParsersAction) -> None:
    tune = commands.add_parser(
        "tune-reward",
        help="the grid search that chose the reward coefficients",
        description="Score a grid of reward coefficients on expert, random, stalled and jittery episodes.",
    )
    tune.add_argument("--episodes", type=positive_int, default=30, help="episodes per policy and task")
    tune.add_argument("--seed", type=int, default=0)
    tune.add_argument("--json", action="store_true")
    tune.set_defaults(handler=_run_tune_reward)


def _run_tune_reward(args: argparse.Namespace) -> int:
    from robot.reward_search import format_search, search

    report = search(episodes=args.episodes, seed=args.seed)
    print(json.dumps(report) if args.json else format_search(report))
    return 0


def _add_agent(commands: argparse._SubParsersAction, register_robot: RegisterRobot | None) -> None:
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
    agent.set_defaults(handler=_run_agent, register_robot=register_robot)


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
        if args.register_robot is None:
            raise ValueError("--register needs the studio's database, which this command cannot reach")
        token = args.register_robot(args.name, args.backend)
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
    # Ctrl-C stops it the way SIGTERM does, by handler rather than by KeyboardInterrupt: a
    # process started in the background (or by a test runner) inherits SIGINT ignored, and
    # Python installs no KeyboardInterrupt for it then.
    for stop in (signal.SIGTERM, signal.SIGINT):
        signal.signal(stop, lambda *_: agent.shutdown())
    print(f"dolly agent {args.name} ({args.backend}, nice {current_nice()}) connecting to {args.studio}", flush=True)
    try:
        agent.run_forever()
    except KeyboardInterrupt:
        pass
    except TokenRefusedError as error:
        print(f"dolly agent: {error}", file=sys.stderr)
        return 3
    return 0
