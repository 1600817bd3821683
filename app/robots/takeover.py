"""The operator taking over a robot's run from the Robot page, and the run's log of it.

The browser sends its controller's state over `/ws/robots/{id}/takeover`
(`app.api.routes.live`) as the teleop socket's `input` messages, 20 to 60 a second while
the dead-man is held. Here each one becomes a `takeover` for the agent of the robot's run
in progress (`robot.agent.protocol.Takeover`): the sticks mapped to the policy's action
fields exactly as capture maps them (`app.teleop.mapping`: the same deadzone, inversion and
dead-man; `DOLLY_TELEOP_MAPPING` changes both), the agent doing the rest (freshness, the
per-step ramp, its safety layer: `robot.agent.takeover`).

One operator drives a robot at a time: while one tab holds the dead-man, another's input is
refused; a tab's release counts only if that tab was driving. A tab that goes away while
holding hands back at once. The agent answers with `takeover_event`s (start, end), which
`RunControl` logs on the run (`takeover_entry`).
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any

from app.models import RunStatus
from app.robots.hub_state import HubState
from app.robots.registry import RobotConflictError
from app.teleop.mapping import StickMapping, drive_held, target_action
from app.teleop.protocol import InputMessage
from robot.agent import protocol as p

TAKEOVER_KIND = "takeover"
"""`kind` of a takeover's entry in the run's `safety_events` (safety events have none)."""


class TakeoverRefusedError(RobotConflictError):
    """The input cannot drive the robot now (no run in progress, another operator drives)."""


def input_held(message: InputMessage, mapping: StickMapping) -> bool:
    """Does this input take over? As capture's session decides it drives
    (`app.teleop.mapping.drive_held`): a connected pad with the dead-man held, or a keyboard
    drive key held (the keyboard's dead-man)."""
    return message.connected and drive_held(message, mapping)


def takeover_entry(started_step: int, ended_step: int, reason: str, at: str) -> dict[str, Any]:
    """A takeover as the run's `safety_events` keep it."""
    return {
        "kind": TAKEOVER_KIND,
        "event": TAKEOVER_KIND,  # readers that list safety events by `event` still can
        "started_step": started_step,
        "ended_step": ended_step,
        "steps": max(0, ended_step - started_step + 1),
        "reason": reason,
        "at": at,
    }


def is_takeover(entry: dict[str, Any]) -> bool:
    return entry.get("kind") == TAKEOVER_KIND


def takeover_log(events: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The takeovers among a run's `safety_events`: `started_step`, `ended_step`, `steps`,
    `reason` each (an entry that lacks them, written by hand, is left out)."""
    log = []
    for entry in events:
        if not is_takeover(entry):
            continue
        try:
            started, ended, steps = int(entry["started_step"]), int(entry["ended_step"]), int(entry["steps"])
        except (KeyError, TypeError, ValueError):
            continue
        reason = str(entry.get("reason", ""))
        log.append({"started_step": started, "ended_step": ended, "steps": max(0, steps), "reason": reason})
    return log


@dataclass
class _Driver:
    client: object
    run_id: int
    at: float


class Takeovers:
    """Who takes over which robot now, and the forwarding of their input to its agent."""

    def __init__(self, state: HubState, mapping: StickMapping) -> None:
        self.state = state
        self.mapping = mapping
        self._drivers: dict[int, _Driver] = {}
        self._tasks: dict[int, str] = {}

    def driving(self, robot_id: int, client: object) -> bool:
        driver = self._drivers.get(robot_id)
        return driver is not None and driver.client is client

    async def _task_of(self, policy_id: int) -> str:
        task = self._tasks.get(policy_id)
        if task is None:
            task = (await asyncio.to_thread(self.state.policies.get, policy_id)).task
            self._tasks[policy_id] = task
        return task

    async def offer(self, robot_id: int, client: object, message: InputMessage) -> None:
        """Forward `client`'s input to the agent of the robot's run in progress;
        TakeoverRefusedError when it cannot drive now."""
        active = self.state.active.get(robot_id)
        if active is None or active.finishing or active.run.status != RunStatus.running.value:
            self._drivers.pop(robot_id, None)
            raise TakeoverRefusedError(f"robot {robot_id} has no run in progress to take over")
        held = input_held(message, self.mapping)
        now = time.monotonic()
        driver = self._drivers.get(robot_id)
        if driver is not None and (driver.run_id != active.run_id or now - driver.at > self.mapping.stale_input_s):
            driver = None  # that takeover is over on the robot too (its run ended, or it went stale)
        if driver is not None and driver.client is not client:
            if held:
                raise TakeoverRefusedError(f"another operator is driving robot {robot_id}")
            return  # a release from a tab that is not driving changes nothing
        if driver is None and not held:
            self._drivers.pop(robot_id, None)
            return  # nothing to hand back
        action: list[float] = []
        if held:
            try:
                task = await self._task_of(active.run.policy_id)
            except LookupError:  # the policy was deleted during its run
                raise TakeoverRefusedError(f"policy {active.run.policy_id} of run {active.run_id} is gone") from None
            action = target_action(task, message.axes, self.mapping)
        await active.connection.send(p.Takeover(run_id=active.run_id, held=held, action=action))
        if held:
            self._drivers[robot_id] = _Driver(client, active.run_id, now)
        else:
            self._drivers.pop(robot_id, None)

    async def leave(self, robot_id: int, client: object) -> None:
        """`client`'s socket closed: if it was driving, hand back now (not 250 ms later)."""
        driver = self._drivers.get(robot_id)
        if driver is None or driver.client is not client:
            return
        del self._drivers[robot_id]
        active = self.state.active.get(robot_id)
        if active is not None and active.run_id == driver.run_id and not active.finishing:
            try:
                await active.connection.send(p.Takeover(run_id=driver.run_id, held=False))
            except Exception:  # the agent went too: its run ends, and the takeover with it
                return
