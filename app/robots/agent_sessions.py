"""The agents' sessions: their `hello`, their messages, their going away.

One connection per robot (`app.robots.connection`): a newer one replaces the older. On
`hello` the studio answers `welcome` and gives the robot its deployment back
(`app.robots.deploys`); each later message goes to the part it is about, the run in
progress (`app.robots.run_control`) or the deployment. Messages of one connection are
handled one after another, in order.
"""

from __future__ import annotations

import asyncio
import contextlib
from typing import TYPE_CHECKING, Any

from app.models import Robot, RunStatus
from app.robots.connection import HEARTBEAT_SAVE_S, AgentConnection, AgentMessageError, HelloRefusedError
from app.robots.deploys import Deploys
from app.robots.hub_state import HubState
from app.robots.live_status import publish_status
from app.robots.run_control import RunControl
from robot.agent import protocol as p

if TYPE_CHECKING:
    from fastapi import WebSocket


class AgentSessions:
    def __init__(self, state: HubState, deploys: Deploys, runs: RunControl) -> None:
        self.state = state
        self.deploys = deploys
        self.runs = runs

    async def connect(self, robot: Robot, websocket: WebSocket, hello: p.Hello) -> AgentConnection:
        """Take over the robot's connection, answer `welcome`, resume its deployment."""
        state = self.state
        robot_id = robot.id
        assert robot_id is not None
        if hello.protocol != p.PROTOCOL_VERSION:
            raise HelloRefusedError(f"protocol {hello.protocol} is not the studio's {p.PROTOCOL_VERSION}")
        if hello.backend != robot.backend:
            raise HelloRefusedError(
                f"robot {robot_id} is registered as {robot.backend!r}, the agent says it is {hello.backend!r}"
            )
        connection = AgentConnection(robot_id, websocket, hello)
        older = state.connections.get(robot_id)
        state.connections[robot_id] = connection
        if older is not None:
            await older.close(p.CLOSE_REPLACED, "replaced by a newer connection of the same robot")
        robot = await asyncio.to_thread(
            state.registry.update,
            robot_id,
            capabilities=hello.capabilities.model_dump(),
            last_heartbeat_at=connection.last_seen_at,
        )
        await connection.send(p.Welcome(robot_id=robot_id, heartbeat_s=state.heartbeat_s))
        await self.deploys.resume(connection, robot, hello.deployed)
        await publish_status(state, robot_id)
        return connection

    async def disconnect(self, connection: AgentConnection) -> None:
        """The connection ended (closed by either side, or replaced)."""
        state = self.state
        connection.closed.set()
        robot_id = connection.robot_id
        current = state.connections.get(robot_id) is connection
        if current:
            del state.connections[robot_id]
        active = state.active.get(robot_id)
        if active is not None and active.connection is connection:
            await self.runs.finish_run(active, RunStatus.failed, reason="the agent disconnected during the run")
        if current:
            with contextlib.suppress(LookupError):  # the robot may have been deleted
                await asyncio.to_thread(state.registry.update, robot_id, last_heartbeat_at=connection.last_seen_at)
            await publish_status(state, robot_id)

    async def close_robot(self, robot_id: int, code: int, reason: str) -> None:
        """Close the robot's connection (its token was rotated or revoked, or it is deleted)."""
        connection = self.state.connections.get(robot_id)
        if connection is not None:
            await connection.close(code, reason)

    async def handle(self, connection: AgentConnection, message: Any) -> None:
        """Act on one valid message; raises AgentMessageError when it does not fit."""
        connection.heard()
        match message:
            case p.Heartbeat():
                await self._save_heartbeat(connection)
            case p.Telemetry():
                await self.runs.on_telemetry(connection, message)
            case p.Frame():
                self.runs.on_frame(connection, message)
            case p.RunStarted():
                await self.runs.on_run_started(connection, message)
            case p.RunFinished():
                await self.runs.on_run_finished(connection, message)
            case p.Safety():
                await self.runs.on_safety(connection, message)
            case p.TakeoverEvent():
                await self.runs.on_takeover_event(connection, message)
            case p.DeployStatus():
                await self.deploys.on_deploy_status(connection, message)
            case p.AgentError():
                await self.runs.on_agent_error(connection, message)
            case p.Hello():
                raise AgentMessageError("hello was received already: send it once, first")
            case _:  # pragma: no cover - the protocol's union is exhaustive
                raise AgentMessageError(f"unexpected message {type(message).__name__}")

    async def _save_heartbeat(self, connection: AgentConnection) -> None:
        if connection.last_seen - connection.saved_at >= HEARTBEAT_SAVE_S:
            connection.saved_at = connection.last_seen
            await asyncio.to_thread(
                self.state.registry.update, connection.robot_id, last_heartbeat_at=connection.last_seen_at
            )
