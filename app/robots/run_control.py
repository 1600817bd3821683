"""Runs on the robots: started, followed step by step with their sim twin, ended once.

The studio creates the row, builds the run's sim twin (`app.robots.shadow`, in
`app.robots.active_run`), and sends `run`; the agent answers `run_started`, a
`telemetry` per control step, `frame`s, `safety` events and `run_finished`. Each
telemetry message steps the twin once (in lockstep) and goes, with the twin's step, to
the browsers watching (`app.robots.live`). The series are written to the run's file at
least once a second and at the end (`app.robots.runs`). A run whose agent goes away is
`failed`. An operator's takeovers (`app.robots.takeover`) are logged on the run's row
beside its safety events, one entry when each ends.
"""

from __future__ import annotations

import asyncio
import base64
import binascii
import logging
import secrets
import time
from typing import Any

from app.models import DeployState, Run, RunStatus, utc_now
from app.robots import live
from app.robots.active_run import ActiveRun, build_twin, close_twin
from app.robots.connection import AgentConnection, AgentMessageError, RobotOfflineError
from app.robots.hub_state import HubState
from app.robots.live_status import publish_status
from app.robots.registry import RobotConflictError
from app.robots.run_request import RunRequest, same_start
from app.robots.runs import RunSeries
from app.robots.takeover import takeover_entry, takeover_log
from robot.agent import protocol as p

log = logging.getLogger(__name__)

SERIES_FLUSH_S = 1.0
"""A run in progress is written to its file at least this often: what a killed server loses."""
RUN_START_TIMEOUT_S = 15.0
"""An agent that neither starts a run nor answers an error within this has lost it."""


class RunControl:
    def __init__(self, state: HubState) -> None:
        self.state = state

    # -- state ---------------------------------------------------------------------------
    def active_run_id(self, robot_id: int) -> int | None:
        active = self.state.active.get(robot_id)
        return active.run_id if active is not None else None

    def series_of(self, run_id: int) -> dict[str, Any] | None:
        """A run in progress's series from memory (newer than its file); None for others."""
        for active in self.state.active.values():
            if active.run_id == run_id:
                return active.series.document()
        return None

    # -- messages from the agent -----------------------------------------------------------
    def _active_for(self, connection: AgentConnection, run_id: int) -> ActiveRun:
        active = self.state.active.get(connection.robot_id)
        if active is None or active.run_id != run_id or active.connection is not connection or active.finishing:
            current = f"run {active.run_id} is" if active is not None else "no run is"
            raise AgentMessageError(f"run {run_id} is not in progress on this robot ({current})")
        return active

    async def on_run_started(self, connection: AgentConnection, message: p.RunStarted) -> None:
        active = self._active_for(connection, message.run_id)
        if active.run.status != RunStatus.queued.value:
            raise AgentMessageError(f"run {message.run_id} has started already")
        await self._mark_running(active)

    async def _mark_running(self, active: ActiveRun) -> None:
        if active.watchdog is not None:
            active.watchdog.cancel()
        active.run = await asyncio.to_thread(
            self.state.runs.update, active.run_id, status=RunStatus.running.value, started_at=utc_now()
        )
        await publish_status(self.state, active.connection.robot_id)

    async def on_telemetry(self, connection: AgentConnection, message: p.Telemetry) -> None:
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
        feed = self.state.live
        feed.publish(
            robot_id,
            live.LiveStep(
                run_id=active.run_id,
                step=message.step,
                real=real,
                action=list(message.action),
                driver=message.driver,
                sim=sim,
                sim_ended=shadow.ended if shadow is not None else False,
                sim_outcome=shadow.outcome if shadow is not None else None,
            ),
        )
        frame_due = active.frame_every and message.step % active.frame_every == 0
        if shadow is not None and frame_due and feed.watched(robot_id):  # rendering costs: only to be seen
            jpeg = await active.in_twin(shadow.jpeg)
            feed.publish_frame(robot_id, live.SIM_FRAME, jpeg)
        if time.monotonic() - active.flushed_at >= SERIES_FLUSH_S:
            await self._flush(active)

    def on_frame(self, connection: AgentConnection, message: p.Frame) -> None:
        self._active_for(connection, message.run_id)
        try:
            jpeg = base64.b64decode(message.jpeg_b64, validate=True)
        except (binascii.Error, ValueError):
            raise AgentMessageError("frame: jpeg_b64 is not base64") from None
        if not jpeg.startswith(b"\xff\xd8"):
            raise AgentMessageError("frame: the image is not a JPEG")
        self.state.live.publish_frame(connection.robot_id, live.REAL_FRAME, jpeg)

    async def on_safety(self, connection: AgentConnection, message: p.Safety) -> None:
        active = self.state.active.get(connection.robot_id)
        if message.run_id is not None:
            active = self._active_for(connection, message.run_id)
        elif active is not None and active.connection is not connection:
            active = None
        event = {"event": message.event, "detail": message.detail, "step": message.step, "at": utc_now().isoformat()}
        if active is not None:
            active.safety_events.append(event)
            active.run = await asyncio.to_thread(
                self.state.runs.update, active.run_id, safety_events=list(active.safety_events)
            )
        self.state.live.publish(
            connection.robot_id,
            live.LiveSafety(
                run_id=active.run_id if active else None, event=message.event, detail=message.detail, step=message.step
            ),
        )

    async def on_takeover_event(self, connection: AgentConnection, message: p.TakeoverEvent) -> None:
        active = self._active_for(connection, message.run_id)
        if message.event == "start":
            active.takeover_open = message
        else:
            active.takeover_open = None
            await self._log_takeover(active, message.step - message.steps + 1, message.step, message.reason)
        self.state.live.publish(
            connection.robot_id,
            live.LiveTakeover(
                run_id=active.run_id, event=message.event, step=message.step, steps=message.steps, reason=message.reason
            ),
        )

    async def _log_takeover(self, active: ActiveRun, started_step: int, ended_step: int, reason: str) -> None:
        active.safety_events.append(takeover_entry(started_step, ended_step, reason, utc_now().isoformat()))
        active.run = await asyncio.to_thread(
            self.state.runs.update, active.run_id, safety_events=list(active.safety_events)
        )

    async def on_run_finished(self, connection: AgentConnection, message: p.RunFinished) -> None:
        active = self._active_for(connection, message.run_id)
        status = RunStatus.stopped if message.outcome == "stopped" else RunStatus.finished
        await self.finish_run(
            active,
            status,
            outcome=message.outcome,
            reason=message.reason,
            steps=message.steps,
            total_reward=message.total_reward,
        )

    async def on_agent_error(self, connection: AgentConnection, message: p.AgentError) -> None:
        log.warning("robot %s: agent error: %s", connection.robot_id, message.detail)
        active = self.state.active.get(connection.robot_id)
        about_this_run = message.run_id is None or (active is not None and message.run_id == active.run.id)
        if (
            active is not None
            and about_this_run
            and active.connection is connection
            and active.run.status == RunStatus.queued.value
        ):
            # An error before run_started is the agent's answer to `run`: it will not run it.
            await self.finish_run(active, RunStatus.failed, reason=f"the agent: {message.detail}")

    # -- runs ----------------------------------------------------------------------------
    async def start_run(self, robot_id: int, request: RunRequest, campaign_id: int | None = None) -> Run:
        """Create the run, build its twin, send `run`. RobotConflictError when it cannot start."""
        state = self.state
        robot = await asyncio.to_thread(state.registry.get, robot_id)
        connection = state.connection(robot_id)
        if robot.deployed_policy_id is None or robot.deploy_status != DeployState.ready.value:
            raise RobotConflictError(f"robot {robot_id} has no policy ready (deploy one first)")
        if robot_id in state.active or robot_id in state.starting:
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        if campaign_id is None and state.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} is running a sim-to-real campaign")
        offered = list(robot.capabilities.get("starts") or [])
        if offered and not same_start(request.start, offered):
            raise RobotConflictError(f"robot {robot_id} cannot start from {request.start} (it offers {offered})")
        seed = request.seed if request.seed is not None else secrets.randbelow(2**31)
        policy_id = robot.deployed_policy_id
        state.starting.add(robot_id)
        try:
            shadow, executor = await build_twin(state.policies, policy_id, request.start, seed, request.max_seconds)
            try:
                run = await asyncio.to_thread(state.runs.create, robot_id, policy_id, request.start, seed, campaign_id)
            except BaseException:
                await close_twin(shadow, executor)
                raise
            control_hz = int(robot.capabilities.get("control_hz") or 30)
            frame_every = max(1, round(control_hz / request.frame_hz)) if request.frame_hz > 0 else 0
            assert run.id is not None
            active = ActiveRun(run, connection, RunSeries(run.id), shadow, executor, frame_every)
            state.active[robot_id] = active
        finally:
            state.starting.discard(robot_id)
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
            await self.finish_run(active, RunStatus.failed, reason=f"the run could not be sent: {error}")
            raise RobotOfflineError(f"robot {robot_id} went offline") from error
        active.watchdog = asyncio.create_task(self._expect_start(active))
        await publish_status(state, robot_id)
        return run

    async def _expect_start(self, active: ActiveRun) -> None:
        await asyncio.sleep(RUN_START_TIMEOUT_S)
        if active.run.status == RunStatus.queued.value and not active.finishing:
            await self.finish_run(
                active, RunStatus.failed, reason=f"the agent did not start the run within {RUN_START_TIMEOUT_S:.0f} s"
            )

    async def wait_run(self, robot_id: int, run_id: int) -> Run:
        """The run's row once it has ended."""
        active = self.state.active.get(robot_id)
        if active is not None and active.run_id == run_id:
            await active.done.wait()
            assert active.final is not None
            return active.final
        return await asyncio.to_thread(self.state.runs.get, run_id)

    async def fail_run(self, robot_id: int, run_id: int, reason: str) -> None:
        active = self.state.active.get(robot_id)
        if active is not None and active.run_id == run_id:
            await self.finish_run(active, RunStatus.failed, reason=reason)

    async def _flush(self, active: ActiveRun) -> None:
        async with active.flush_lock:
            if active.series.version == active.flushed_version:
                return
            version, document = active.series.version, active.series.document()
            await asyncio.to_thread(self.state.runs.write_series, active.run_id, document)
            active.flushed_version, active.flushed_at = version, time.monotonic()

    async def finish_run(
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
            await close_twin(shadow, active.executor)
        try:
            await self._flush(active)
        except Exception:
            log.exception("run %s: writing the series failed", active.run_id)
        if active.takeover_open is not None:  # the agent went away mid-takeover: it ends with the run
            opened, active.takeover_open = active.takeover_open, None
            ended = max(opened.step, active.last_step)
            active.safety_events.append(takeover_entry(opened.step, ended, "run_ended", utc_now().isoformat()))
        try:
            active.final = await asyncio.to_thread(
                self.state.runs.update,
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
            if self.state.active.get(robot_id) is active:
                del self.state.active[robot_id]
            active.done.set()
        final = active.final
        takeovers = takeover_log(final.safety_events)
        self.state.live.publish(
            robot_id,
            live.LiveRunFinished(
                run_id=active.run_id,
                status=final.status,
                outcome=final.outcome,
                reason=final.reason,
                steps=final.steps,
                total_reward=final.total_reward,
                sim_total_reward=final.sim_total_reward,
                takeovers=[live.TakeoverLog.model_validate(entry) for entry in takeovers],
                operator_steps=sum(entry["steps"] for entry in takeovers),
            ),
        )
        await publish_status(self.state, robot_id)
