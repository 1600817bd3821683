"""`dolly agent`: the robot's side of deployment.

The agent connects out to the studio's `/ws/agent` (so a robot behind NAT works), says
hello with its name, backend and capabilities, heartbeats, and reconnects with
exponential backoff when the studio goes away. On `deploy` it downloads the ONNX file
and the contract with its token, checks both (`robot.agent.policy`), keeps them on disk
(so a restart of the studio or of the agent keeps the deployed policy) and reports
ready or the reason it refused. On `run` it runs the control loop in a thread of its
own; `estop` stops the robot from the network thread at once. `takeover` hands the
operator's command to the loop of the run in progress (`robot.agent.takeover`); one the
loop cannot take (another run, the wrong number of action values) is refused with an
`error`, at most once a second, and changes nothing.

`shutdown` (SIGTERM) is never held up by the studio: whatever the connection is doing
(opening, waiting for the welcome, in its reconnect backoff), the agent drops it within
twice `STOP_GRACE_S`, stops the robot and returns, even from a studio that accepted the
connection and then went silent.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import random
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urljoin, urlsplit, urlunsplit

from robot.agent.backend import RobotBackend
from robot.agent.control import ControlLoop
from robot.agent.policy import OnnxPolicy, PolicyRefusedError, RobotProfile
from robot.agent.protocol import (
    CLOSE_UNAUTHORISED,
    AgentError,
    Capabilities,
    Deploy,
    Deployed,
    DeployStatus,
    EStop,
    Heartbeat,
    Hello,
    ProtocolError,
    Run,
    RunFinished,
    StudioError,
    Takeover,
    Welcome,
    parse_studio_message,
)
from robot.agent.safety import SafetyLimits
from robot.agent.takeover import TakeoverLimits
from robot.config import TaskConfig

log = logging.getLogger("dolly.agent")
OUTBOX_SIZE = 2048
"""Messages waiting for the network; past it, frames are dropped first (telemetry next)."""
DOWNLOAD_LIMIT_BYTES = 64 * 1024 * 1024
TAKEOVER_REFUSAL_EVERY_S = 1.0
"""A refused takeover is answered (and logged) at most this often: a browser holding the
dead-man sends 20 to 60 a second, and one answer says all there is to say."""
STOP_GRACE_S = 2.0
"""On shutdown, how long the connection has to close cleanly (the studio answers the close)
before it is dropped; also websockets' close timeout."""


class TokenRefusedError(RuntimeError):
    """The studio refused the agent's token: retrying will not help."""


@dataclass(frozen=True)
class AgentOptions:
    studio_url: str
    token: str
    name: str
    state_dir: Path
    """Where the deployed policy is kept between restarts."""
    heartbeat_s: float = 1.0
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 10.0
    limits: SafetyLimits | None = None
    takeover: TakeoverLimits | None = None
    """When an operator's takeover goes stale, and how fast their command may change."""


def websocket_url(studio_url: str) -> str:
    parts = urlsplit(studio_url)
    scheme = {"http": "ws", "https": "wss"}.get(parts.scheme, parts.scheme)
    return urlunsplit((scheme, parts.netloc, parts.path.rstrip("/") + "/ws/agent", "", ""))


def _write_atomically(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".partial")
    with tmp.open("wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    tmp.replace(path)


class Agent:
    def __init__(self, backend: RobotBackend, options: AgentOptions, config: TaskConfig | None = None) -> None:
        self.backend, self.options = backend, options
        self.config = config or TaskConfig()
        self.profile = RobotProfile.from_task_config(self.config)
        self.policy: OnnxPolicy | None = None
        self.control: ControlLoop | None = None
        self.robot_id: int | None = None
        self.connected = threading.Event()
        self._run_thread: threading.Thread | None = None
        self._shutdown = asyncio.Event()
        self._shutdown_asked = threading.Event()
        """`shutdown` was called, perhaps before the event loop ran (a signal during start)."""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._outbox: asyncio.Queue[Any] | None = None
        self.dropped = 0
        self._deploys: set[asyncio.Task[None]] = set()
        self._takeover_refused_at = -float("inf")
        self.options.state_dir.mkdir(parents=True, exist_ok=True)
        self._load_kept_policy()

    # -- the kept policy -----------------------------------------------------------------
    @property
    def _policy_dir(self) -> Path:
        return self.options.state_dir / "policy"

    def _load_kept_policy(self) -> None:
        if not (self._policy_dir / "contract.json").is_file():
            return
        try:
            self._install(OnnxPolicy.from_folder(self._policy_dir, self.profile))
            log.info("kept policy %s loaded", self.policy.policy_id if self.policy else "?")
        except (PolicyRefusedError, OSError, ValueError) as error:
            log.warning("the kept policy does not load (%s); waiting for a deploy", error)

    def _install(self, policy: OnnxPolicy) -> None:
        if self.control is not None:
            self.control.close()
        self.policy = policy
        self.control = ControlLoop(
            self.backend, policy, self._emit, self.options.limits, self.config, self.options.takeover
        )

    # -- outbound ------------------------------------------------------------------------
    def _emit(self, message: Any) -> None:
        """From any thread: queue a message for the studio (dropped while offline)."""
        loop, outbox = self._loop, self._outbox
        if loop is None or outbox is None or not self.connected.is_set():
            self.dropped += 1
            return
        loop.call_soon_threadsafe(self._enqueue, message)

    def _enqueue(self, message: Any) -> None:
        assert self._outbox is not None
        if self._outbox.full() or (message.type == "frame" and self._outbox.qsize() > OUTBOX_SIZE // 2):
            self.dropped += 1
            return
        self._outbox.put_nowait(message)

    # -- the connection ------------------------------------------------------------------
    def hello(self) -> Hello:
        deployed = None
        if self.policy is not None:
            deployed = Deployed(policy_id=self.policy.policy_id, sha256=self.policy.sha256)
        return Hello(
            name=self.options.name,
            backend=self.backend.name,  # type: ignore[arg-type]
            capabilities=Capabilities(
                tasks=list(self.profile.tasks),  # type: ignore[arg-type]
                control_hz=self.profile.control_hz,
                starts=list(self.backend.starts),
            ),
            deployed=deployed,
        )

    def run_forever(self) -> None:
        """Connect, serve, reconnect with backoff, until `shutdown` or the token is refused."""
        self.backend.connect()
        try:
            asyncio.run(self._serve_forever())
        finally:
            if self.control is not None:
                self.control.estop("the agent is shutting down")
            if self._run_thread is not None:
                self._run_thread.join(timeout=5)
            if self.control is not None:
                self.control.close()
            self.backend.disconnect()

    def shutdown(self) -> None:
        """From any thread (a signal handler, a test): stop serving and return from
        `run_forever`. A no-op once it has returned."""
        self._shutdown_asked.set()
        loop = self._loop
        if loop is not None and not loop.is_closed():
            with contextlib.suppress(RuntimeError):  # closed between the check and the call
                loop.call_soon_threadsafe(self._shutdown.set)

    async def _serve_forever(self) -> None:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed, InvalidStatus

        self._loop = asyncio.get_running_loop()
        if self._shutdown_asked.is_set():  # asked before there was a loop to tell
            self._shutdown.set()
        url = websocket_url(self.options.studio_url)
        backoff = self.options.backoff_initial_s

        async def connect_and_serve() -> None:
            nonlocal backoff
            async with connect(
                url,
                additional_headers={"Authorization": f"Bearer {self.options.token}"},
                max_size=None,
                open_timeout=5,
                close_timeout=STOP_GRACE_S,
            ) as socket:
                backoff = self.options.backoff_initial_s
                await self._session(socket)

        while not self._shutdown.is_set():
            try:
                await self._until_shutdown(connect_and_serve())
            except InvalidStatus as error:
                if error.response.status_code in (401, 403):
                    raise TokenRefusedError(f"the studio refused the token ({error.response.status_code})") from None
                log.warning("studio answered %s; retrying", error.response.status_code)
            except ConnectionClosed as error:
                code = error.rcvd.code if error.rcvd is not None else None
                if code == CLOSE_UNAUTHORISED:
                    raise TokenRefusedError("the studio refused the token") from None
                log.warning("connection closed (%s); reconnecting", code)
            except (OSError, TimeoutError) as error:
                log.warning("studio unreachable (%s); retrying in %.1f s", error, backoff)
            finally:
                if self.connected.is_set():
                    self.connected.clear()
                    if self.control is not None and self._run_active:
                        self.control.studio_lost()
            if self._shutdown.is_set():
                break
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._shutdown.wait(), backoff * (0.8 + 0.4 * random.random()))
            backoff = min(backoff * 2, self.options.backoff_max_s)

    async def _until_shutdown(self, attempt: Coroutine[Any, Any, None]) -> None:
        """Await `attempt` (a connection, from opening to its end), but on `shutdown` drop
        it: a live session gets `STOP_GRACE_S` to close cleanly first, one still opening
        (a studio that accepted the connection and went silent) none."""
        task = asyncio.create_task(attempt)
        task.add_done_callback(lambda done: done.cancelled() or done.exception())  # read, even if dropped
        stop = asyncio.create_task(self._shutdown.wait())
        try:
            await asyncio.wait({task, stop}, return_when=asyncio.FIRST_COMPLETED)
            if not task.done() and self.connected.is_set():  # a live session closes cleanly
                await asyncio.wait({task}, timeout=STOP_GRACE_S)
        finally:
            stop.cancel()
            if not task.done():
                task.cancel()
                await asyncio.wait({task}, timeout=STOP_GRACE_S)  # its close may wait again: bounded
        if task.done() and not task.cancelled():
            task.result()  # what the connection failed with, for the caller to handle

    @property
    def _run_active(self) -> bool:
        return self._run_thread is not None and self._run_thread.is_alive()

    async def _session(self, socket: Any) -> None:
        await socket.send(self.hello().model_dump_json())
        welcome = parse_studio_message(await asyncio.wait_for(socket.recv(), timeout=10))
        if not isinstance(welcome, Welcome):
            raise ProtocolError(f"expected welcome, got {welcome.type}")
        self.robot_id = welcome.robot_id
        self._outbox = asyncio.Queue(OUTBOX_SIZE)
        self.connected.set()
        log.info("connected to %s as robot %s", self.options.studio_url, welcome.robot_id)
        tasks = [
            asyncio.create_task(self._send_loop(socket)),
            asyncio.create_task(self._heartbeat_loop(welcome.heartbeat_s)),
            asyncio.create_task(self._receive_loop(socket)),
            asyncio.create_task(self._shutdown.wait()),
        ]
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                if task.exception() is not None:
                    raise task.exception()  # type: ignore[misc]
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

    async def _send_loop(self, socket: Any) -> None:
        assert self._outbox is not None
        while True:
            message = await self._outbox.get()
            await socket.send(message.model_dump_json())

    async def _heartbeat_loop(self, every_s: float) -> None:
        while True:
            self._enqueue(Heartbeat(t=time.monotonic()))
            await asyncio.sleep(every_s)

    async def _receive_loop(self, socket: Any) -> None:
        async for text in socket:
            try:
                message = parse_studio_message(text)
            except ProtocolError as error:
                self._enqueue(AgentError(detail=str(error)))
                continue
            if isinstance(message, EStop):
                self.estop(message.reason)
            elif isinstance(message, Deploy):
                self._deploys.add(task := asyncio.create_task(self._deploy(message)))
                task.add_done_callback(self._deploys.discard)
            elif isinstance(message, Run):
                self._start_run(message)
            elif isinstance(message, Takeover):
                self.takeover(message)
            elif isinstance(message, StudioError):
                log.warning("studio: %s", message.detail)

    # -- commands ------------------------------------------------------------------------
    def estop(self, reason: str = "") -> None:
        if self.control is not None:
            self.control.estop(reason)
        else:
            self.backend.stop()

    def takeover(self, order: Takeover) -> None:
        """Hand the operator's command to the run in progress; refuse (with a reason, never
        raising) one it cannot take."""
        control = self.control
        reason = control.takeover.offer(order) if control is not None else "takeover refused: no policy is deployed"
        if reason is None:
            return
        now = time.monotonic()
        if now - self._takeover_refused_at < TAKEOVER_REFUSAL_EVERY_S:
            return
        self._takeover_refused_at = now
        log.warning("%s", reason)
        # The run id it was for, so that the studio never reads it as the refusal of a run it
        # has just started (`AgentError.run_id`).
        self._enqueue(AgentError(run_id=order.run_id, detail=reason))

    def _download(self, path: str) -> bytes:
        url = urljoin(self.options.studio_url.rstrip("/") + "/", path.lstrip("/"))
        request = urllib.request.Request(url, headers={"Authorization": f"Bearer {self.options.token}"})
        with urllib.request.urlopen(request, timeout=30) as response:
            data: bytes = response.read(DOWNLOAD_LIMIT_BYTES + 1)
        if len(data) > DOWNLOAD_LIMIT_BYTES:
            raise PolicyRefusedError(f"the download from {path} is over {DOWNLOAD_LIMIT_BYTES} bytes")
        return data

    def deploy(self, order: Deploy) -> DeployStatus:
        """Download, check and load a policy; keep it on disk. Blocking (call off the loop)."""
        if self._run_active:
            return DeployStatus(policy_id=order.policy_id, status="refused", reason="a run is in progress")
        try:
            onnx = self._download(order.onnx_url)
            contract_bytes = self._download(order.contract_url)
            contract = json.loads(contract_bytes)
            if not isinstance(contract, dict):
                raise PolicyRefusedError("the contract is not a JSON object")
            if contract.get("policy_id") not in (None, order.policy_id):
                raise PolicyRefusedError(
                    f"the contract is for policy {contract.get('policy_id')}, not {order.policy_id}"
                )
            policy = OnnxPolicy(onnx, contract, self.profile, expected_sha256=order.sha256)
        except PolicyRefusedError as error:
            return DeployStatus(policy_id=order.policy_id, status="refused", reason=str(error))
        except (urllib.error.URLError, OSError, ValueError) as error:
            return DeployStatus(policy_id=order.policy_id, status="error", reason=f"download failed: {error}")
        folder = self._policy_dir
        folder.mkdir(parents=True, exist_ok=True)
        _write_atomically(folder / "policy.onnx", onnx)
        _write_atomically(folder / "contract.json", contract_bytes)  # last: it marks the pair complete
        self._install(policy)
        return DeployStatus(policy_id=order.policy_id, status="ready", sha256=policy.sha256)

    async def _deploy(self, order: Deploy) -> None:
        status = await asyncio.to_thread(self.deploy, order)
        log.info("deploy of policy %s: %s %s", order.policy_id, status.status, status.reason)
        self._enqueue(status)

    def _start_run(self, order: Run) -> None:
        if self.control is None:
            self._enqueue(AgentError(run_id=order.run_id, detail=f"run {order.run_id}: no policy is deployed"))
            return
        if self._run_active:
            self._enqueue(AgentError(run_id=order.run_id, detail=f"run {order.run_id}: another run is in progress"))
            return
        if order.start not in self.backend.starts:
            starts = ", ".join(self.backend.starts)
            self._enqueue(
                AgentError(run_id=order.run_id, detail=f"run {order.run_id}: this robot starts from {starts}")
            )
            return
        control = self.control

        def work() -> None:
            try:
                finished = control.run(order)
            except Exception as error:  # the robot is stopped by the loop's finally
                log.exception("run %s failed", order.run_id)
                control.takeover.end()
                finished = RunFinished(
                    run_id=order.run_id, outcome="stopped", reason=f"error: {error}"[:500], steps=0, total_reward=0.0
                )
            self._emit(finished)

        self._run_thread = threading.Thread(target=work, name=f"run-{order.run_id}", daemon=True)
        self._run_thread.start()
