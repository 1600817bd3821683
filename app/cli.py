"""The `dolly` command.

Every subcommand imports what it needs when it runs, so `dolly --help` and the
server's commands never pay for torch or pybullet.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any


def _add_sim(commands: argparse._SubParsersAction) -> None:
    from robot.dynamics import DYNAMICS_NAMES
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
    sim.add_argument(
        "--video", metavar="PATH", help="write the camera view with its overlay (.mp4, .avi or .gif)"
    )
    sim.set_defaults(handler=_run_sim)


def _run_sim(args: argparse.Namespace) -> int:
    import numpy as np

    from robot.envs.dolly_in import DollyInEnv
    from robot.evaluation import EpisodeResult, run_episode, summarize
    from robot.expert import ScriptedExpert
    from robot.video import VIDEO_SUFFIXES, write_video

    if args.video and not args.video.lower().endswith(VIDEO_SUFFIXES):
        raise SystemExit(f"dolly sim: --video must end in one of {', '.join(VIDEO_SUFFIXES)}")
    env = DollyInEnv(
        task=args.task, dynamics=args.dynamics, sensor=args.sensor, start=args.start, max_steps=args.max_steps
    )
    expert = ScriptedExpert(args.task, args.operator, seed=args.seed)
    results: list[EpisodeResult] = []
    frames: list[np.ndarray] = []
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
        f"{'start':<7} {'episodes':>8} {'success':>8} {'return':>14} {'area err':>9} "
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
            f"{name:<7} {s['episodes']:>8} {s['success_rate']:>8.0%} "
            f"{s['mean_return']:>7.2f} +-{s['std_return']:>5.2f} {s['mean_final_area_error']:>9.2f} "
            f"{s['mean_final_x_error']:>7.2f} {s['mean_final_y_error']:>7.2f} {s['mean_length']:>7.0f}"
        )
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(summary["outcomes"].items()))
    rows += ["", f"outcomes: {outcomes}"]
    return "\n".join(rows)


def _add_bench(commands: argparse._SubParsersAction) -> None:
    bench = commands.add_parser("bench", help="benchmarks that print their figures")
    targets = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    env = targets.add_parser("env", help="env steps/s per dynamics x sensor, and render frames/s")
    env.add_argument("--task", choices=("base", "full"), default="base")
    env.add_argument("--seconds", type=float, default=2.0, help="measuring time per figure")
    env.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    env.set_defaults(handler=_run_bench_env)


def _run_bench_env(args: argparse.Namespace) -> int:
    from robot.bench import bench_env, format_report

    report = bench_env(task=args.task, seconds=args.seconds)
    print(format_report(report) if args.table else json.dumps(report, indent=2))
    return 0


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


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dolly",
        description="Dolly Studio: teach a filming robot a dolly-in shot by demonstration.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_sim(commands)
    _add_bench(commands)
    _add_tune_reward(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.handler(args))
    except ValueError as error:
        print(f"dolly {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
