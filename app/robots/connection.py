"""One robot agent's WebSocket, and the errors of talking with agents.

One connection per robot: a newer one replaces the older, which is closed with
`CLOSE_REPLACED` (a robot that lost its network reconnects before the studio notices
the old socket is dead). A robot is online while it is connected and has been heard
from within three heartbeat periods (`MISSED_HEARTBEATS_OFFLINE`); any valid message
counts, so an agent busy streaming telemetry (a campaign on the twin, faster than real
time) stays online.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from typing import TYPE_CHECKING

from pydantic import BaseModel

from app.models import utc_now
from app.robots.registry import RobotConflictError
from robot.agent import protocol as p

if TYPE_CHECKING:
    from fastapi import WebSocket

MISSED_HEARTBEATS_OFFLINE = 3
HEARTBEAT_SAVE_S = 10.0
"""How often a connected robot's last heartbeat is written to its row (the hub knows it
to the moment; the row is for after the connection is gone)."""


class RobotOfflineError(RobotConflictError):
    """The robot has no live connection."""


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
