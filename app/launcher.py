"""`dolly up`: the whole studio on one machine.

The API server (serving the built browser UI at `/`), a training worker (its own
process), a robot agent with the `twin` backend (its own process, registered as robot
`twin`: the Robot page has a robot to deploy to out of the box), the 3D viewer (viser)
and, on first start with an empty library, a set of sample demos. Everything binds to
127.0.0.1 by default; Ctrl-C stops it all (uvicorn's shutdown closes the viewer and
the database, and a take in progress is kept as an incomplete demo).

Ctrl-C or SIGTERM stops the whole studio within 10 s (`docker stop` kills after 10 s),
with exit status 0: the worker and the twin's agent are told at once, in
parallel with the server's shutdown, and killed if they are not gone by
`CHILDREN_STOP_S`; the server gives open connections (a teleop tab, a robot agent)
`SERVER_GRACE_S` to close before it cancels them. `serve` is the same server stop for
`dolly serve`.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from app.core.config import Settings
from app.library.filters import DemoFilter

if TYPE_CHECKING:
    import uvicorn
    from fastapi import FastAPI

SERVER_GRACE_S = 3
"""How long a stopping server waits for open requests and connections to finish before
it cancels them (uvicorn's `timeout_graceful_shutdown`; it waits forever unset)."""
CHILDREN_STOP_S = 8.0
"""From the signal: how long `dolly up` waits for its worker and agent (each stops within
this on its own) before it kills them, leaving time to exit within 10 s of the signal."""

SAMPLE_DEMOS = (("base", 5), ("full", 5))
"""(task, count) of the sample demos seeded into an empty library, from P1..P5."""


def seed_samples(studio: object) -> int:
    """Record the sample demos if the library has none yet; returns how many were made."""
    from app.library.seeding import seed_demos
    from app.studio import Studio

    assert isinstance(studio, Studio)
    _, total = studio.library.search(DemoFilter(), limit=1)
    _, trashed = studio.library.search(DemoFilter(trash=True), limit=1)
    if total or trashed:
        return 0
    made = 0
    for task, count in SAMPLE_DEMOS:
        demos = seed_demos(studio.library, task, count, diversity="high", seed=1000 * (made + 1))
        studio.library.bulk_tag([d.id for d in demos if d.id is not None], ["sample"], [])
        made += len(demos)
    return made


def start_worker(settings: Settings) -> subprocess.Popen[bytes]:
    """A `dolly worker` process beside the server: training never runs in the server."""
    env = {**os.environ, "DOLLY_DATA_DIR": str(settings.data_dir)}
    if settings.database_url:
        env["DOLLY_DATABASE_URL"] = settings.database_url
    return subprocess.Popen([sys.executable, "-m", "dolly", "worker", "--name", "studio-worker"], env=env)


TWIN_ROBOT_NAME = "twin"


def start_twin_agent(studio: object, settings: Settings) -> subprocess.Popen[bytes]:
    """Register (or re-key) the robot `twin` and start its agent: the token is new every
    start, handed to the agent in its environment, and never written down."""
    from app.robots.registry import RobotRegistry
    from app.studio import Studio

    assert isinstance(studio, Studio)
    _, token = RobotRegistry(studio.db).register(TWIN_ROBOT_NAME, "twin")
    env = {**os.environ, "DOLLY_AGENT_TOKEN": token}
    url = f"http://{settings.host}:{settings.port}"
    state_dir = settings.data_dir / "agent" / TWIN_ROBOT_NAME
    command = [sys.executable, "-m", "dolly", "agent", "--studio", url, "--name", TWIN_ROBOT_NAME]
    return subprocess.Popen([*command, "--backend", "twin", "--state-dir", str(state_dir)], env=env)


def _terminate(children: dict[str, subprocess.Popen[bytes]]) -> None:
    """SIGTERM each child still running (safe in a signal handler: nothing waits)."""
    for process in children.values():
        if process.poll() is None:
            process.terminate()


def _stop_children(children: dict[str, subprocess.Popen[bytes]], deadline: float) -> None:
    """Terminate the children together and wait for them until `deadline` (monotonic);
    kill whoever is left."""
    _terminate(children)
    for name, process in children.items():
        try:
            process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"the {name} did not stop in time: killed", flush=True)
            process.kill()
            process.wait()


def make_server(app: FastAPI, settings: Settings) -> uvicorn.Server:
    """uvicorn on the settings' host and port, its graceful shutdown bounded."""
    import uvicorn

    config = uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level="warning", timeout_graceful_shutdown=SERVER_GRACE_S
    )
    return uvicorn.Server(config)


def serve(server: uvicorn.Server, on_stop: Callable[[], None] | None = None) -> None:
    """Run the uvicorn `server` until Ctrl-C or SIGTERM, then shut it down and return
    (so the process exits with status 0); `on_stop` is called in the signal handler. A
    second signal stops the server at once, without waiting for its connections."""

    def stop(signum: int, frame: object) -> None:
        if server.should_exit:
            server.force_exit = True
        server.should_exit = True
        if on_stop is not None:
            on_stop()

    # uvicorn would install its own handlers and, after shutting down, raise the signal
    # again: the process would die of it (status -15, or a KeyboardInterrupt traceback).
    server.capture_signals = contextlib.nullcontext  # type: ignore[method-assign,assignment]
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        server.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_studio(
    settings: Settings, with_viewer: bool = True, seed: bool = True, with_worker: bool = True, with_twin: bool = True
) -> None:
    from app.api.main import create_app
    from app.security.cli import sign_in_banner

    settings.check_safe_to_serve()
    app = create_app(settings)
    studio = app.state.studio
    if seed:
        made = seed_samples(studio)
        if made:
            print(f"The library was empty: recorded {made} sample demos (tagged sample).", flush=True)
    if with_viewer:
        from app.viewer.server import StudioViewer

        viewer = StudioViewer(host=settings.host, port=settings.viewer_port, dev_panel=settings.viewer_dev_panel)
        app.state.viewer = viewer
        app.state.teleop.on_tick = viewer.follow
    # The twin stops its robot on SIGTERM (a run in progress ends stopped); the worker puts
    # its job back in the queue, checkpointed.
    children: dict[str, subprocess.Popen[bytes]] = {}
    if with_worker:
        children["worker"] = start_worker(settings)
    if with_twin:
        children["twin's agent"] = start_twin_agent(studio, settings)
    frontend = "" if (settings.frontend_dir / "index.html").is_file() else " (UI not built: run make run)"
    print(f"\nDolly Studio is running: http://{settings.host}:{settings.port}/{frontend}", flush=True)
    print("\n".join(sign_in_banner(settings, studio.accounts)), flush=True)
    if app.state.viewer is not None:
        print(f"3D viewer: {app.state.viewer.url}", flush=True)
    print("Press Ctrl-C to stop.", flush=True)
    stop_asked: list[float] = []

    def stop_children() -> None:  # at the signal: the children stop while the server does
        if not stop_asked:
            stop_asked.append(time.monotonic())
        _terminate(children)

    try:
        serve(make_server(app, settings), on_stop=stop_children)
    finally:
        _stop_children(children, (stop_asked[0] if stop_asked else time.monotonic()) + CHILDREN_STOP_S)
    print("Dolly Studio stopped.", flush=True)
