"""The connected robot agents, and what the studio does with what they say.

One connection per robot: a newer one replaces the older, which is closed with
`CLOSE_REPLACED` (a robot that lost its network reconnects before the studio notices
the old socket is dead). A robot is online while it is connected and has been heard
from within three heartbeat periods; any valid message counts, so an agent busy
streaming telemetry (a campaign on the twin, faster than real time) stays online.

Runs: the studio creates the row, builds the run's sim twin (`app.robots.shadow`),
and sends `run`; the agent answers `run_started`, a `telemetry` per control step,
`frame`s, `safety` events and `run_finished`. Each telemetry message steps the twin
once (in lockstep) and goes, with the twin's step, to the browsers watching
(`app.robots.live`). The series are written to the run's file at least once a second
and at the end (`app.robots.runs`). A run whose agent goes away is `failed`.

Everything here runs on the server's event loop; database calls go to a worker
thread so that a busy SQLite file never stalls the sockets, and each twin steps in a
thread of its own. Messages of one connection are handled one after another, in order.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import contextlib
import json
import logging
import secrets
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime
from typing import TYPE_CHECKING, Any, TypeVar

from pydantic import BaseModel

from app.library.policies import PolicyNotFoundError, PolicyRegistry, readiness
from app.models import DeployState, Robot, Run, RunStatus, utc_now
from app.robots import live
from app.robots.campaign import Campaign, CampaignPlan
from app.robots.registry import RobotConflictError, RobotRegistry
from app.robots.runs import RunSeries, RunStore
from robot.agent import protocol as p
from robot.starts import CANONICAL_STARTS

if TYPE_CHECKING:
    from fastapi import WebSocket

    from app.robots.shadow import ShadowRun
    from app.studio import Studio

log = logging.getLogger(__name__)
T = TypeVar("T")

MISSED_HEARTBEATS_OFFLINE = 3
HEARTBEAT_SAVE_S = 10.0
"""How often a connected robot's last heartbeat is written to its row (the hub knows it
to the moment; the row is for after the connection is gone)."""
SERIES_FLUSH_S = 1.0
"""A run in progress is written to its file at least this often: what a killed server loses."""
RUN_START_TIMEOUT_S = 15.0
"""An agent that neither starts a run nor answers an error within this has lost it."""
CLOSE_GOING_AWAY = 1001


class RobotOfflineError(RobotConflictError):
    """The robot has no live connection."""


class PolicyNotReadyError(RobotConflictError):
    """The policy's evaluation says it is not ready (`app.library.policies.readiness`) and the deploy
    was not forced."""


class AgentMessageError(ValueError):
    """A valid message that does not fit the state (a run that is not in progress, say):
    the agent is answered with an `error`."""


class HelloRefusedError(ValueError):
    """A `hello` the studio cannot work with (another backend, another protocol)."""


class AgentConnection:
    """One agent's WebSocket: sends are serialised, the last sign of life is kept."""

    def __init__(self, robot_id: int, websocket: WebSocket, hello: p.Hello) -> None:
        self.robot_id = robot_id
        self.websocket = websocket
        self.hello = hello
        self.closed = asyncio.Event()
        self.last_seen = time.monotonic()
        self.last_seen_at = utc_now()
        self.saved_at = self.last_seen
        self._send_lock = asyncio.Lock()

    def heard(self) -> None:
        self.last_seen, self.last_seen_at = time.monotonic(), utc_now()

    async def send(self, message: BaseModel) -> None:
        if self.closed.is_set():
            raise RobotOfflineError(f"robot {self.robot_id}'s connection is closed")
        async with self._send_lock:  # two tasks must never interleave one frame's writes
            await self.websocket.send_text(message.model_dump_json())

    async def close(self, code: int, reason: str) -> None:
        if self.closed.is_set():
            return
        self.closed.set()
        with contextlib.suppress(Exception):  # the peer may be gone already
            async with self._send_lock:
                await self.websocket.close(code=code, reason=reason[:120])


@dataclass(eq=False)
class ActiveRun:
    """A run in progress: its row, series, twin and the connection that runs it."""

    run: Run
    connection: AgentConnection
    series: RunSeries
    shadow: ShadowRun | None
    executor: ThreadPoolExecutor | None
    frame_every: int
    """Render a twin frame every this many steps (0: none)."""
    safety_events: list[dict[str, Any]] = field(default_factory=list)
    last_step: int = -1
    flushed_version: int = 0
    flushed_at: float = field(default_factory=time.monotonic)
    flush_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    finishing: bool = False
    done: asyncio.Event = field(default_factory=asyncio.Event)
    final: Run | None = None
    watchdog: asyncio.Task[None] | None = None
    """Fails the run if the agent does not start it."""
    ending: asyncio.Task[None] | None = None
    """The task that ends the run (held: a task nobody references may be collected)."""

    @property
    def run_id(self) -> int:
        assert self.run.id is not None
        return self.run.id

    async def in_twin(self, function: Callable[[], T]) -> T:
        """Call `function` in the twin's own thread (every twin call, in order)."""
        assert self.executor is not None
        return await asyncio.get_running_loop().run_in_executor(self.executor, function)


@dataclass(frozen=True)
class RunRequest:
    start: str = "P3"
    seed: int | None = None
    max_seconds: float = 60.0
    realtime: bool = True
    frame_hz: float = 10.0


def _same_start(start: str, offered: list[str]) -> bool:
    return start in offered or CANONICAL_STARTS.get(start) in offered


class RobotHub:
    def __init__(self, studio: Studio) -> None:
        self.studio = studio
        self.heartbeat_s = studio.settings.agent_heartbeat_s
        self.registry = RobotRegistry(studio.db)
        self.runs = RunStore(studio.db, studio.storage)
        self.policies: PolicyRegistry = studio.policies
        self.live = live.LiveFeed()
        self.connections: dict[int, AgentConnection] = {}
        self.active: dict[int, ActiveRun] = {}
        """The run in progress of each robot, by robot id."""
        self.campaigns: dict[int, Campaign] = {}
        """Each robot's newest campaign (running or not), by robot id."""
        self._starting: set[int] = set()
        self.recovered = self.runs.recover_interrupted()

    # -- state ---------------------------------------------------------------------------
    def online(self, robot_id: int) -> bool:
        connection = self.connections.get(robot_id)
        if connection is None or connection.closed.is_set():
            return False
        return time.monotonic() - connection.last_seen <= MISSED_HEARTBEATS_OFFLINE * self.heartbeat_s

    def last_heartbeat_at(self, robot: Robot) -> datetime | None:
        connection = self.connections.get(robot.id) if robot.id is not None else None
        return connection.last_seen_at if connection is not None else robot.last_heartbeat_at

    def active_run_id(self, robot_id: int) -> int | None:
        active = self.active.get(robot_id)
        return active.run_id if active is not None else None

    def campaign_running(self, robot_id: int) -> bool:
        campaign = self.campaigns.get(robot_id)
        return campaign is not None and campaign.running

    def series_of(self, run_id: int) -> dict[str, Any] | None:
        """A run in progress's series from memory (newer than its file); None for others."""
        for active in self.active.values():
            if active.run_id == run_id:
                return active.series.document()
        return None

    def _connection(self, robot_id: int) -> AgentConnection:
        connection = self.connections.get(robot_id)
        if connection is None or not self.online(robot_id):
            raise RobotOfflineError(f"robot {robot_id} is offline")
        return connection

    # -- connections ---------------------------------------------------------------------
    async def connect(self, robot: Robot, websocket: WebSocket, hello: p.Hello) -> AgentConnection:
        """Take over the robot's connection, answer `welcome`, resume its deployment."""
        robot_id = robot.id
        assert robot_id is not None
        if hello.protocol != p.PROTOCOL_VERSION:
            raise HelloRefusedError(f"protocol {hello.protocol} is not the studio's {p.PROTOCOL_VERSION}")
        if hello.backend != robot.backend:
            raise HelloRefusedError(
                f"robot {robot_id} is registered as {robot.backend!r}, the agent says it is {hello.backend!r}"
            )
        connection = AgentConnection(robot_id, websocket, hello)
        older = self.connections.get(robot_id)
        self.connections[robot_id] = connection
        if older is not None:
            await older.close(p.CLOSE_REPLACED, "replaced by a newer connection of the same robot")
        robot = await asyncio.to_thread(
            self.registry.update,
            robot_id,
            capabilities=hello.capabilities.model_dump(),
            last_heartbeat_at=connection.last_seen_at,
        )
        await connection.send(p.Welcome(robot_id=robot_id, heartbeat_s=self.heartbeat_s))
        await self._resume_deploy(connection, robot, hello.deployed)
        await self._publish_status(robot_id)
        return connection

    async def _resume_deploy(self, connection: AgentConnection, robot: Robot, held: p.Deployed | None) -> None:
        """The agent still holding the deployed policy is ready at once; one that lost it
        (a restart, a new disk) is sent it again. Its readiness is not asked again: it was
        deployed (forced or not) already, and this only restores that."""
        assert robot.id is not None
        if robot.deployed_policy_id is None:
            return
        contract = await asyncio.to_thread(self._contract, robot.deployed_policy_id)
        if contract is None:
            await asyncio.to_thread(
                self.registry.set_deploy,
                robot.id,
                robot.deployed_policy_id,
                DeployState.error,
                f"policy {robot.deployed_policy_id} is no longer in the registry",
            )
            return
        sha = contract["onnx"]["sha256"]
        if held is not None and held.policy_id == robot.deployed_policy_id and held.sha256 == sha:
            await asyncio.to_thread(self.registry.set_deploy, robot.id, held.policy_id, DeployState.ready)
            return
        await asyncio.to_thread(self.registry.set_deploy, robot.id, robot.deployed_policy_id, DeployState.pending)
        await connection.send(self._deploy_message(robot.id, robot.deployed_policy_id, sha))

    async def disconnect(self, connection: AgentConnection) -> None:
        """The connection ended (closed by either side, or replaced)."""
        connection.closed.set()
        robot_id = connection.robot_id
        current = self.connections.get(robot_id) is connection
        if current:
            del self.connections[robot_id]
        active = self.active.get(robot_id)
        if active is not None and active.connection is connection:
            await self._finish_run(active, RunStatus.failed, reason="the agent disconnected during the run")
        if current:
            with contextlib.suppress(LookupError):  # the robot may have been deleted
                await asyncio.to_thread(self.registry.update, robot_id, last_heartbeat_at=connection.last_seen_at)
            await self._publish_status(robot_id)

    async def close_robot(self, robot_id: int, code: int, reason: str) -> None:
        """Close the robot's connection (its token was rotated or revoked, or it is deleted)."""
        connection = self.connections.get(robot_id)
        if connection is not None:
            await connection.close(code, reason)

    # -- messages from the agent -----------------------------------------------------------
    async def handle(self, connection: AgentConnection, message: Any) -> None:
        """Act on one valid message; raises AgentMessageError when it does not fit."""
        connection.heard()
        match message:
            case p.Heartbeat():
                await self._save_heartbeat(connection)
            case p.Telemetry():
                await self._on_telemetry(connection, message)
            case p.Frame():
                self._on_frame(connection, message)
            case p.RunStarted():
                await self._on_run_started(connection, message)
            case p.RunFinished():
                await self._on_run_finished(connection, message)
            case p.Safety():
                await self._on_safety(connection, message)
            case p.DeployStatus():
                await self._on_deploy_status(connection, message)
            case p.AgentError():
                await self._on_agent_error(connection, message)
            case p.Hello():
                raise AgentMessageError("hello was received already: send it once, first")
            case _:  # pragma: no cover - the protocol's union is exhaustive
                raise AgentMessageError(f"unexpected message {type(message).__name__}")

    async def _save_heartbeat(self, connection: AgentConnection) -> None:
        if connection.last_seen - connection.saved_at >= HEARTBEAT_SAVE_S:
            connection.saved_at = connection.last_seen
            await asyncio.to_thread(
                self.registry.update, connection.robot_id, last_heartbeat_at=connection.last_seen_at
            )

    def _active_for(self, connection: AgentConnection, run_id: int) -> ActiveRun:
        active = self.active.get(connection.robot_id)
        if active is None or active.run_id != run_id or active.connection is not connection or active.finishing:
            current = f"run {active.run_id} is" if active is not None else "no run is"
            raise AgentMessageError(f"run {run_id} is not in progress on this robot ({current})")
        return active

    async def _on_run_started(self, connection: AgentConnection, message: p.RunStarted) -> None:
        active = self._active_for(connection, message.run_id)
        if active.run.status != RunStatus.queued.value:
            raise AgentMessageError(f"run {message.run_id} has started already")
        await self._mark_running(active)

    async def _mark_running(self, active: ActiveRun) -> None:
        if active.watchdog is not None:
            active.watchdog.cancel()
        active.run = await asyncio.to_thread(
            self.runs.update, active.run_id, status=RunStatus.running.value, started_at=utc_now()
        )
        await self._publish_status(active.connection.robot_id)

    async def _on_telemetry(self, connection: AgentConnection, message: p.Telemetry) -> None:
        active = self._active_for(connection, message.run_id)
        if message.step <= active.last_step:
            raise AgentMessageError(f"telemetry step {message.step} is not after step {active.last_step}")
        if active.run.status == RunStatus.queued.value:  # run_started went missing: the steps say it runs
            await self._mark_running(active)
        active.last_step = message.step
        real = active.series.add_real(message)
        sim = None
        shadow = active.shadow
        if shadow is not None:
            stepped = await active.in_twin(shadow.step)
            if active.finishing:  # the run ended while the twin stepped
                return
            if stepped is not None:
                active.series.add_sim(stepped)
            sim = shadow.latest
        robot_id = connection.robot_id
        self.live.publish(
            robot_id,
            live.LiveStep(
                run_id=active.run_id,
                step=message.step,
                real=real,
                action=list(message.action),
                sim=sim,
                sim_ended=shadow.ended if shadow is not None else False,
                sim_outcome=shadow.outcome if shadow is not None else None,
            ),
        )
        frame_due = active.frame_every and message.step % active.frame_every == 0
        if shadow is not None and frame_due and self.live.watched(robot_id):  # rendering costs: only to be seen
            jpeg = await active.in_twin(shadow.jpeg)
            self.live.publish_frame(robot_id, live.SIM_FRAME, jpeg)
        if time.monotonic() - active.flushed_at >= SERIES_FLUSH_S:
            await self._flush(active)

    def _on_frame(self, connection: AgentConnection, message: p.Frame) -> None:
        self._active_for(connection, message.run_id)
        try:
            jpeg = base64.b64decode(message.jpeg_b64, validate=True)
        except (binascii.Error, ValueError):
            raise AgentMessageError("frame: jpeg_b64 is not base64") from None
        if not jpeg.startswith(b"\xff\xd8"):
            raise AgentMessageError("frame: the image is not a JPEG")
        self.live.publish_frame(connection.robot_id, live.REAL_FRAME, jpeg)

    async def _on_safety(self, connection: AgentConnection, message: p.Safety) -> None:
        active = self.active.get(connection.robot_id)
        if message.run_id is not None:
            active = self._active_for(connection, message.run_id)
        elif active is not None and active.connection is not connection:
            active = None
        event = {"event": message.event, "detail": message.detail, "step": message.step, "at": utc_now().isoformat()}
        if active is not None:
            active.safety_events.append(event)
            active.run = await asyncio.to_thread(
                self.runs.update, active.run_id, safety_events=list(active.safety_events)
            )
        self.live.publish(
            connection.robot_id,
            live.LiveSafety(
                run_id=active.run_id if active else None, event=message.event, detail=message.detail, step=message.step
            ),
        )

    async def _on_run_finished(self, connection: AgentConnection, message: p.RunFinished) -> None:
        active = self._active_for(connection, message.run_id)
        status = RunStatus.stopped if message.outcome == "stopped" else RunStatus.finished
        await self._finish_run(
            active,
            status,
            outcome=message.outcome,
            reason=message.reason,
            steps=message.steps,
            total_reward=message.total_reward,
        )

    async def _on_deploy_status(self, connection: AgentConnection, message: p.DeployStatus) -> None:
        robot_id = connection.robot_id
        robot = await asyncio.to_thread(self.registry.get, robot_id)
        if message.policy_id != robot.deployed_policy_id:
            raise AgentMessageError(
                f"deploy_status for policy {message.policy_id}, but policy {robot.deployed_policy_id} is deployed"
            )
        state, reason = DeployState(message.status), message.reason
        if state is DeployState.ready and message.sha256:
            contract = await asyncio.to_thread(self._contract, message.policy_id)
            if contract is not None and message.sha256 != contract["onnx"]["sha256"]:
                state, reason = DeployState.error, f"the agent loaded a file of sha256 {message.sha256[:12]}..."
        await asyncio.to_thread(self.registry.set_deploy, robot_id, message.policy_id, state, reason)
        await self._publish_status(robot_id)

    async def _on_agent_error(self, connection: AgentConnection, message: p.AgentError) -> None:
        log.warning("robot %s: agent error: %s", connection.robot_id, message.detail)
        active = self.active.get(connection.robot_id)
        about_this_run = message.run_id is None or (active is not None and message.run_id == active.run.id)
        if (
            active is not None
            and about_this_run
            and active.connection is connection
            and active.run.status == RunStatus.queued.value
        ):
            # An error before run_started is the agent's answer to `run`: it will not run it.
            await self._finish_run(active, RunStatus.failed, reason=f"the agent: {message.detail}")

    # -- runs ----------------------------------------------------------------------------
    async def start_run(self, robot_id: int, request: RunRequest, campaign_id: int | None = None) -> Run:
        """Create the run, build its twin, send `run`. RobotConflictError when it cannot start."""
        robot = await asyncio.to_thread(self.registry.get, robot_id)
        connection = self._connection(robot_id)
        if robot.deployed_policy_id is None or robot.deploy_status != DeployState.ready.value:
            raise RobotConflictError(f"robot {robot_id} has no policy ready (deploy one first)")
        if robot_id in self.active or robot_id in self._starting:
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        if campaign_id is None and self.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} is running a sim-to-real campaign")
        offered = list(robot.capabilities.get("starts") or [])
        if offered and not _same_start(request.start, offered):
            raise RobotConflictError(f"robot {robot_id} cannot start from {request.start} (it offers {offered})")
        seed = request.seed if request.seed is not None else secrets.randbelow(2**31)
        policy_id = robot.deployed_policy_id
        self._starting.add(robot_id)
        try:
            shadow, executor = await self._build_twin(policy_id, request.start, seed, request.max_seconds)
            try:
                run = await asyncio.to_thread(self.runs.create, robot_id, policy_id, request.start, seed, campaign_id)
            except BaseException:
                await self._close_twin(shadow, executor)
                raise
            control_hz = int(robot.capabilities.get("control_hz") or 30)
            frame_every = max(1, round(control_hz / request.frame_hz)) if request.frame_hz > 0 else 0
            assert run.id is not None
            active = ActiveRun(run, connection, RunSeries(run.id), shadow, executor, frame_every)
            self.active[robot_id] = active
        finally:
            self._starting.discard(robot_id)
        try:
            await connection.send(
                p.Run(
                    run_id=run.id,
                    start=request.start,
                    seed=seed,
                    max_seconds=request.max_seconds,
                    frame_hz=request.frame_hz,
                    realtime=request.realtime,
                )
            )
        except Exception as error:  # the socket went away between the check and the send
            await self._finish_run(active, RunStatus.failed, reason=f"the run could not be sent: {error}")
            raise RobotOfflineError(f"robot {robot_id} went offline") from error
        active.watchdog = asyncio.create_task(self._expect_start(active))
        await self._publish_status(robot_id)
        return run

    async def _build_twin(
        self, policy_id: int, start: str, seed: int, max_seconds: float
    ) -> tuple[ShadowRun | None, ThreadPoolExecutor | None]:
        from app.robots.shadow import NO_TWIN_STARTS, ShadowRun, steps_for  # pybullet: with the first run

        if start in NO_TWIN_STARTS:
            return None, None
        executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"twin-{policy_id}")
        loop = asyncio.get_running_loop()
        try:
            shadow = await loop.run_in_executor(
                executor,
                lambda: ShadowRun.from_registry(self.policies, policy_id, start, seed, steps_for(max_seconds)),
            )
        except Exception as error:  # a refused contract, a missing file: nothing starts
            executor.shutdown(wait=False)
            raise RobotConflictError(f"the sim twin cannot run policy {policy_id}: {error}") from error
        return shadow, executor

    async def _close_twin(self, shadow: ShadowRun | None, executor: ThreadPoolExecutor | None) -> None:
        if executor is None:
            return
        if shadow is not None:
            try:
                await asyncio.get_running_loop().run_in_executor(executor, shadow.close)
            except Exception:
                log.exception("closing a sim twin failed")
        executor.shutdown(wait=False)

    async def _expect_start(self, active: ActiveRun) -> None:
        await asyncio.sleep(RUN_START_TIMEOUT_S)
        if active.run.status == RunStatus.queued.value and not active.finishing:
            await self._finish_run(
                active, RunStatus.failed, reason=f"the agent did not start the run within {RUN_START_TIMEOUT_S:.0f} s"
            )

    async def wait_run(self, robot_id: int, run_id: int) -> Run:
        """The run's row once it has ended."""
        active = self.active.get(robot_id)
        if active is not None and active.run_id == run_id:
            await active.done.wait()
            assert active.final is not None
            return active.final
        return await asyncio.to_thread(self.runs.get, run_id)

    async def fail_run(self, robot_id: int, run_id: int, reason: str) -> None:
        active = self.active.get(robot_id)
        if active is not None and active.run_id == run_id:
            await self._finish_run(active, RunStatus.failed, reason=reason)

    async def _flush(self, active: ActiveRun) -> None:
        async with active.flush_lock:
            if active.series.version == active.flushed_version:
                return
            version, document = active.series.version, active.series.document()
            await asyncio.to_thread(self.runs.write_series, active.run_id, document)
            active.flushed_version, active.flushed_at = version, time.monotonic()

    async def _finish_run(
        self,
        active: ActiveRun,
        status: RunStatus,
        outcome: str | None = None,
        reason: str = "",
        steps: int | None = None,
        total_reward: float | None = None,
    ) -> None:
        """End the run once: play out and close the twin, write the series, update the row.

        The work is a task of its own, shielded: a caller cancelled halfway (its connection
        replaced while it handled `run_finished`) must not leave the run forever ending."""
        if active.finishing:
            await active.done.wait()
            return
        active.finishing = True
        if active.watchdog is not None and active.watchdog is not asyncio.current_task():
            active.watchdog.cancel()
        active.ending = asyncio.create_task(self._end_run(active, status, outcome, reason, steps, total_reward))
        await asyncio.shield(active.ending)

    async def _end_run(
        self,
        active: ActiveRun,
        status: RunStatus,
        outcome: str | None,
        reason: str,
        steps: int | None,
        total_reward: float | None,
    ) -> None:
        robot_id = active.connection.robot_id
        sim_total = None
        shadow = active.shadow
        try:
            if shadow is not None:
                for sample in await active.in_twin(shadow.finish):
                    active.series.add_sim(sample)
                active.series.sim_outcome = shadow.outcome
                sim_total = shadow.total_reward
        except Exception:  # the row must still end: the series keep what they have
            log.exception("run %s: playing out the sim twin failed", active.run_id)
        finally:
            await self._close_twin(shadow, active.executor)
        try:
            await self._flush(active)
        except Exception:
            log.exception("run %s: writing the series failed", active.run_id)
        try:
            active.final = await asyncio.to_thread(
                self.runs.update,
                active.run_id,
                status=status.value,
                outcome=outcome,
                reason=reason[:2000],
                steps=steps if steps is not None else active.series.real_steps,
                total_reward=total_reward if total_reward is not None else sum(active.series.real["reward"]),
                sim_total_reward=sim_total,
                safety_events=list(active.safety_events),
                finished_at=utc_now(),
            )
        except Exception as error:  # deleted with its robot meanwhile, or the database failed
            if not isinstance(error, LookupError):
                log.exception("run %s: saving its end failed", active.run_id)
            active.final = active.run
        finally:
            if self.active.get(robot_id) is active:
                del self.active[robot_id]
            active.done.set()
        final = active.final
        self.live.publish(
            robot_id,
            live.LiveRunFinished(
                run_id=active.run_id,
                status=final.status,
                outcome=final.outcome,
                reason=final.reason,
                steps=final.steps,
                total_reward=final.total_reward,
                sim_total_reward=final.sim_total_reward,
            ),
        )
        await self._publish_status(robot_id)

    # -- commands ------------------------------------------------------------------------
    async def deploy(self, robot_id: int, policy_id: int, force: bool = False) -> Robot:
        """Send `deploy`; the robot's deploy status is pending until the agent answers.

        A policy that is not ready (`app.library.policies.readiness`: not evaluated, or framing
        under 90% of its evaluation shots) is refused unless `force`. That check comes
        last, so that a refusal `force` would not lift (offline, busy, another task) says
        so instead of asking for `force`."""
        robot = await asyncio.to_thread(self.registry.get, robot_id)
        policy = await asyncio.to_thread(self.policies.get, policy_id)  # PolicyNotFoundError: 404
        connection = self._connection(robot_id)
        tasks = list(robot.capabilities.get("tasks") or [])
        if policy.task not in tasks:
            raise RobotConflictError(f"policy {policy_id} is a {policy.task} policy; robot {robot_id} runs {tasks}")
        if robot_id in self.active or robot_id in self._starting or self.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        contract = await asyncio.to_thread(self._contract, policy_id)
        if contract is None:
            raise RobotConflictError(f"policy {policy_id} has no ONNX file and contract to deploy")
        control_hz = robot.capabilities.get("control_hz")
        if control_hz is not None and contract.get("control_hz") != control_hz:
            raise RobotConflictError(
                f"policy {policy_id} runs at {contract.get('control_hz')} Hz; robot {robot_id} at {control_hz} Hz"
            )
        ready, reason = readiness(policy.metrics)
        if not ready and not force:
            raise PolicyNotReadyError(
                f"policy {policy_id} is not ready ({reason}): nothing was sent to robot {robot_id}; "
                'deploy it anyway with "force": true'
            )
        before = robot
        robot = await asyncio.to_thread(self.registry.set_deploy, robot_id, policy_id, DeployState.pending)
        try:
            await connection.send(self._deploy_message(robot_id, policy_id, contract["onnx"]["sha256"]))
        except Exception as error:  # the socket went away between the check and the send: undo
            await asyncio.to_thread(
                self.registry.update,
                robot_id,
                deployed_policy_id=before.deployed_policy_id,
                deploy_status=before.deploy_status,
                deploy_reason=before.deploy_reason,
            )
            raise RobotOfflineError(f"robot {robot_id} went offline") from error
        await self._publish_status(robot_id)
        return robot

    def _deploy_message(self, robot_id: int, policy_id: int, sha256: str) -> p.Deploy:
        # Paths relative to the studio's root: the agent joins them to the URL it connected to.
        return p.Deploy(
            policy_id=policy_id,
            onnx_url=f"/api/robots/{robot_id}/policy/onnx",
            contract_url=f"/api/robots/{robot_id}/policy/contract",
            sha256=sha256,
        )

    def _contract(self, policy_id: int) -> dict[str, Any] | None:
        """The policy's contract, if it has an ONNX file and a readable contract naming its sha256."""
        try:
            self.policies.artifact_key(policy_id, "onnx")
            contract: dict[str, Any] = json.loads(self.policies.read_artifact(policy_id, "contract"))
            sha = contract["onnx"]["sha256"]
        except (PolicyNotFoundError, OSError, ValueError, KeyError, TypeError):
            return None
        return contract if isinstance(sha, str) and len(sha) == 64 else None

    async def estop(self, robot_id: int, reason: str = "") -> bool:
        """Send `estop` now, on any open connection (a late heartbeat does not delay it), and
        cancel a campaign so that no next run starts. False when the robot is not connected."""
        connection = self.connections.get(robot_id)
        campaign = self.campaigns.get(robot_id)
        if campaign is not None and campaign.running:
            campaign.cancel()
        if connection is None or connection.closed.is_set():
            return False
        await connection.send(p.EStop(reason=reason))
        return True

    # -- campaigns -----------------------------------------------------------------------
    async def start_campaign(self, robot_id: int, plan: CampaignPlan) -> Campaign:
        robot = await asyncio.to_thread(self.registry.get, robot_id)
        self._connection(robot_id)
        if robot.deployed_policy_id is None or robot.deploy_status != DeployState.ready.value:
            raise RobotConflictError(f"robot {robot_id} has no policy ready (deploy one first)")
        if robot_id in self.active or robot_id in self._starting or self.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        offered = list(robot.capabilities.get("starts") or [])
        missing = [start for start in plan.starts() if offered and not _same_start(start, offered)]
        if missing:
            raise RobotConflictError(f"robot {robot_id} cannot start from {sorted(set(missing))} (it offers {offered})")
        ids = [c.id for c in self.campaigns.values()]
        campaign_id = max([await asyncio.to_thread(self.runs.next_campaign_id), *(i + 1 for i in ids)])
        campaign = Campaign(campaign_id, robot_id, robot.deployed_policy_id, plan, self)
        self.campaigns[robot_id] = campaign
        campaign.begin()
        return campaign

    async def cancel_campaign(self, robot_id: int) -> Campaign | None:
        campaign = self.campaigns.get(robot_id)
        if campaign is None:
            return None
        campaign.cancel()
        await campaign.wait()
        return campaign

    # -- browsers ------------------------------------------------------------------------
    async def status_message(self, robot_id: int) -> live.LiveStatus:
        robot = await asyncio.to_thread(self.registry.get, robot_id)
        active = self.active.get(robot_id)
        run = None
        if active is not None:
            row = active.run
            run = live.LiveRun(
                id=active.run_id,
                status=row.status,
                start=row.start,
                seed=row.seed,
                policy_id=row.policy_id,
                campaign_id=row.campaign_id,
            )
        return live.LiveStatus(
            robot_id=robot_id,
            online=self.online(robot_id),
            deployed_policy_id=robot.deployed_policy_id,
            deploy_status=robot.deploy_status,
            deploy_reason=robot.deploy_reason,
            run=run,
        )

    async def _publish_status(self, robot_id: int) -> None:
        if not self.live.watched(robot_id):
            return
        with contextlib.suppress(LookupError):
            self.live.publish(robot_id, await self.status_message(robot_id))

    # -- shutdown ------------------------------------------------------------------------
    async def forget_robot(self, robot_id: int) -> None:
        """Before a robot is deleted: stop its campaign and run, close its connection."""
        campaign = self.campaigns.pop(robot_id, None)
        if campaign is not None:
            campaign.cancel()
            await campaign.wait()
        active = self.active.get(robot_id)
        if active is not None:
            with contextlib.suppress(Exception):
                await active.connection.send(p.EStop(reason="the robot was deleted from the studio"))
            await self._finish_run(active, RunStatus.failed, reason="the robot was deleted")
        await self.close_robot(robot_id, p.CLOSE_UNAUTHORISED, "the robot was deleted")

    async def close(self) -> None:
        """The server stops: campaigns end, runs in progress fail with what they have."""
        for campaign in list(self.campaigns.values()):
            campaign.cancel()
        for campaign in list(self.campaigns.values()):
            await campaign.wait()
        for active in list(self.active.values()):
            await self._finish_run(active, RunStatus.failed, reason="the studio stopped during the run")
        for connection in list(self.connections.values()):
            await connection.close(CLOSE_GOING_AWAY, "the studio is stopping")
