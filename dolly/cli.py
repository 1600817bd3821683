"""The `dolly` command: one parser assembled from the parts' own commands.

Each part owns its commands next to its code: the robot's (`robot.cli`: sim, tune-reward,
agent, bench env), the worker's (`worker.cli`: worker, train, experiment paper /
robustness / report, bench train / td3 / agent / realtime) and the studio's (`app.cli`:
up, serve, demos, openapi, the access commands, experiment sim2real / takeover, bench
library / teleop). `bench` and `experiment` are groups that several parts add to. Every command
imports what it needs when it runs, so `dolly --help` never pays for torch or pybullet.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import app.cli
import robot.cli
import worker.cli


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dolly",
        description="Dolly Studio: teach a filming robot a dolly-in shot by demonstration.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    robot.cli.add_commands(commands, register_robot=app.cli.register_robot)
    bench = commands.add_parser("bench", help="benchmarks that print their figures")
    targets = bench.add_subparsers(dest="target", required=True, metavar="TARGET")
    robot.cli.add_bench_targets(targets)
    app.cli.add_bench_targets(targets, make_policy_folder=worker.cli.fresh_policy_folder)
    worker.cli.add_bench_targets(targets)
    app.cli.add_commands(commands)
    worker.cli.add_commands(commands)
    experiment = commands.add_parser("experiment", help="the paper's experiments")
    kinds = experiment.add_subparsers(dest="experiment", required=True, metavar="EXPERIMENT")
    worker.cli.add_experiments(kinds)
    app.cli.add_experiments(kinds)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from app.library.demos import ConflictError, NotFoundError

    try:
        return int(args.handler(args))
    except (ValueError, NotFoundError, ConflictError) as error:
        print(f"dolly {args.command}: error: {error}", file=sys.stderr)
        return 2
