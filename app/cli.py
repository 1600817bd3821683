"""The studio's commands: `dolly up`, `dolly serve`, `dolly demos ...`, `dolly openapi`,
the access commands (`app.security.cli`), `dolly experiment sim2real | takeover` and
`dolly bench library | teleop`.

Each command imports what it needs when it runs, so `dolly --help` and the server's
commands never pay for torch or pybullet. `dolly.cli` assembles these with the robot's
and the worker's.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from robot.cli_args import positive_int


def add_commands(commands: argparse._SubParsersAction) -> None:
    from app.security.cli import add_access_commands  # light: no torch, no pybullet

    _add_serve(commands)
    _add_demos(commands)
    _add_openapi(commands)
    _add_up(commands)
    add_access_commands(commands)


MakePolicyFolder = Callable[[Path], Path]
"""Exports a fresh (untrained) policy into a folder: the worker's part provides it
(`worker.cli.fresh_policy_folder`), as the studio does not import the training stack."""


def add_bench_targets(targets: argparse._SubParsersAction, make_policy_folder: MakePolicyFolder | None = None) -> None:
    library = targets.add_parser("library", help="list / tag-update latency with many demos, and save time")
    library.add_argument("--demos", type=positive_int, default=10_000)
    library.add_argument("--queries", type=positive_int, default=200)
    library.add_argument("--saves", type=positive_int, default=40)
    library.add_argument(
        "--database-url", help="run on this (empty) database, e.g. postgresql+psycopg://...; default: a new SQLite file"
    )
    library.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    library.set_defaults(handler=_run_bench_library)
    teleop = targets.add_parser("teleop", help="teleop frames/s and input-to-frame latency over a WebSocket")
    teleop.add_argument("--seconds", type=float, default=10.0)
    teleop.add_argument(
        "--policy", type=Path, help="a policy folder (policy.onnx, contract.json) to take over; default: a fresh one"
    )
    teleop.add_argument("--takeovers", type=int, default=20, help="dead-man presses during rollouts; 0: none")
    teleop.add_argument("--table", action="store_true", help="print a readable table instead of JSON")
    teleop.set_defaults(handler=_run_bench_teleop, make_policy_folder=make_policy_folder)


def add_experiments(kinds: argparse._SubParsersAction) -> None:
    sim2real = kinds.add_parser(
        "sim2real", help="Tables II to V: policies side by side on the twin (deploy, campaign, report)"
    )
    sim2real.add_argument("--data", type=Path, required=True, help="the data folder whose registry holds the policies")
    sim2real.add_argument("--policies", required=True, help="policy ids, comma-separated (e.g. GAIL's and TD3's)")
    sim2real.add_argument("--runs-per-start", type=positive_int, default=3)
    sim2real.add_argument("--random-runs", type=int, default=75)
    sim2real.add_argument("--seed", type=int, default=0)
    sim2real.add_argument("--out", type=Path, required=True)
    sim2real.set_defaults(handler=_run_experiment_sim2real)
    takeover = kinds.add_parser(
        "takeover",
        help="learning from corrections: rounds of policy rollouts the scripted expert takes over, then improve jobs",
    )
    takeover.add_argument("--out", type=Path, required=True, help="report folder (results.json, report.md, figure)")
    takeover.add_argument("--data", type=Path, help="data folder to run in (default: OUT/data, made fresh)")
    takeover.add_argument("--task", choices=("base", "full"), default="full")
    takeover.add_argument("--base-demos", type=positive_int, default=2, help="expert demos of the weak start")
    takeover.add_argument("--rounds", type=positive_int, default=3)
    takeover.add_argument("--rollouts", type=positive_int, default=10, help="corrected rollouts per round")
    takeover.add_argument("--method", choices=("bc", "gail"), default="bc", help="the improve jobs' learner")
    takeover.add_argument("--epochs", type=positive_int, default=30, help="BC epochs of every training")
    takeover.add_argument("--gail-timesteps", type=positive_int, default=100_000, help="method gail: fine-tune steps")
    takeover.add_argument("--eval-episodes", type=positive_int, default=100)
    takeover.add_argument("--operator", default="none", help="the expert's operator model: none, steady, ...")
    takeover.add_argument("--fresh-doublings", type=positive_int, default=3)
    takeover.add_argument("--seed", type=int, default=0)
    takeover.add_argument("--seeds", type=positive_int, default=1, help="independent chains: seed, seed + 1, ...")
    takeover.set_defaults(handler=_run_experiment_takeover)


def register_robot(name: str, backend: str) -> str:
    """Register (or re-key) robot `name` in the studio's database; its new token."""
    from app.robots.registry import RobotRegistry

    studio = _studio()
    try:
        _, token = RobotRegistry(studio.db).register(name, backend)
    finally:
        studio.close()
    return token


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
    from robot.shots import DEFAULT_SHOT, SHOT_NAMES
    from robot.starts import DIVERSITY_LEVELS

    demos = commands.add_parser("demos", help="the demo library: seed, list, export, import")
    actions = demos.add_subparsers(dest="action", required=True, metavar="ACTION")

    seed = actions.add_parser("seed", help="record scripted-expert demos, tagged synthetic")
    seed.add_argument("--task", choices=("base", "full"), required=True)
    seed.add_argument("--shot", choices=SHOT_NAMES, default=DEFAULT_SHOT, help="the move (trucks and arc: --task full)")
    seed.add_argument("--count", type=positive_int, default=25)
    seed.add_argument("--diversity", choices=tuple(DIVERSITY_LEVELS), default="high")
    seed.add_argument("--operator", choices=tuple(OPERATORS), default=DEFAULT_OPERATOR)
    seed.add_argument("--seed", type=int, default=0)
    seed.set_defaults(handler=_run_demos_seed)

    listing = actions.add_parser("list", help="list demos (newest first)")
    listing.add_argument("--task", choices=("base", "full"))
    listing.add_argument("--shot", choices=SHOT_NAMES)
    listing.add_argument("--tag", action="append", default=[], help="repeatable; any of them")
    listing.add_argument("--limit", type=positive_int, default=50)
    listing.add_argument("--trash", action="store_true", help="list the trash")
    listing.add_argument("--json", action="store_true")
    listing.set_defaults(handler=_run_demos_list)

    export = actions.add_parser("export", help="write a dataset version as an imitation or LeRobot dataset")
    export.add_argument("version", type=positive_int, help="the dataset version's id")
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

        what = args.task if args.shot == "dolly_in" else f"{args.task} {args.shot}"
        print(f"recording {args.count} {what} demos ({args.diversity} diversity, operator {args.operator})")
        demos = seed_demos(
            studio.library, args.task, args.count, args.diversity, args.operator, args.seed, progress, args.shot
        )
        print(f"saved {len(demos)} demos, ids {demos[0].id}..{demos[-1].id}, tagged synthetic")
    finally:
        studio.close()
    return 0


def _run_demos_list(args: argparse.Namespace) -> int:
    from app.library.filters import DemoFilter

    studio = _studio()
    try:
        demos, total = studio.library.search(
            DemoFilter(task=args.task, shot=args.shot, tag=args.tag, trash=args.trash), limit=args.limit
        )
        rows = studio.library.public_demos(demos)  # as the API answers them, outlier peers included
    finally:
        studio.close()
    if args.json:
        print(json.dumps({"items": [r.model_dump(mode="json") for r in rows], "total": total}))
        return 0
    print(
        f"{'id':>6} {'task':<5} {'shot':<11} {'start':<7} {'status':<10} {'steps':>6} {'ok':>3} "
        f"{'rating':>6} {'outlier':>7}  tags"
    )
    for r in rows:
        print(
            f"{r.id:>6} {r.task:<5} {r.shot.value:<11} {r.start:<7} {r.status:<10} {r.length:>6} "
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


def _run_bench_library(args: argparse.Namespace) -> int:
    from app.api.bench import bench_library, format_library_report

    report = bench_library(demos=args.demos, queries=args.queries, saves=args.saves, database_url=args.database_url)
    print(format_library_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_bench_teleop(args: argparse.Namespace) -> int:
    import tempfile

    from app.teleop.bench import bench_teleop, format_teleop_report

    with tempfile.TemporaryDirectory(prefix="dolly-bench-policy-") as folder:
        policy = args.policy
        if policy is None and args.takeovers > 0 and args.make_policy_folder is not None:
            policy = args.make_policy_folder(Path(folder))
        takeovers = max(0, args.takeovers)
        report = bench_teleop(seconds=args.seconds, policy_folder=policy if takeovers else None, takeovers=takeovers)
    print(format_teleop_report(report) if args.table else json.dumps(report, indent=2))
    return 0


def _run_experiment_takeover(args: argparse.Namespace) -> int:
    from app.core.config import Settings
    from app.experiments.takeover import TakeoverExperiment, TakeoverPlan
    from app.experiments.takeover_report import write_takeover_report
    from app.studio import Studio

    data = args.data or args.out / "data"
    if args.data is None and data.exists():
        raise ValueError(f"{data} exists: give --out a new folder, or --data a folder to run in")
    plan = TakeoverPlan(
        task=args.task,
        base_demos=args.base_demos,
        rounds=args.rounds,
        rollouts=args.rollouts,
        method=args.method,
        epochs=args.epochs,
        gail_timesteps=args.gail_timesteps,
        eval_episodes=args.eval_episodes,
        operator=args.operator,
        fresh_doublings=args.fresh_doublings,
        seed=args.seed,
        seeds=args.seeds,
    )
    studio = Studio(Settings(data_dir=data))
    try:
        report = TakeoverExperiment(studio, plan, log=lambda line: print(line, flush=True)).run()
    finally:
        studio.close()
    for path in write_takeover_report(report, args.out):
        print(f"wrote {path}")
    return 0


def _run_experiment_sim2real(args: argparse.Namespace) -> int:
    import shlex
    import time

    from app.experiments.sim2real import run_campaigns, write_sim2real_report

    policy_ids = [int(p) for p in args.policies.split(",") if p.strip()]
    started = time.monotonic()
    reports = run_campaigns(args.data, policy_ids, args.runs_per_start, args.random_runs, args.seed)
    command = "dolly " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    print(f"wrote {write_sim2real_report(reports, args.out, command, time.monotonic() - started)}")
    return 0
