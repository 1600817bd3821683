"""/ws/agent: where robot agents connect (`dolly agent`), speaking `robot.agent.protocol`.

1. The agent sends its token as `Authorization: Bearer <token>`. A missing, wrong or
   revoked token is closed with `CLOSE_UNAUTHORISED` (4401) before anything else.
2. Its first message must be `hello`, within `HELLO_TIMEOUT_S`; anything else is
   answered with an `error` and the socket is closed (1008). So is a hello of another
   protocol version, or of another backend than the robot was registered with.
3. The studio answers `welcome` (robot id, heartbeat period), and `deploy` when the
   robot has a policy deployed that the agent no longer holds.
4. Then any number of messages. One that is malformed, too big or does not fit the
   state (telemetry of a run that is not in progress, say) is answered with an `error`
   and the connection stays up; `MAX_BAD_MESSAGES` of them in a row close it (1008).

A second connection of the same robot replaces this one (`CLOSE_REPLACED`, 4409);
rotating or revoking the robot's token closes it (4401).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import anyio
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from app.api.deps import bearer_token
from app.robots.connection import AgentConnection, AgentMessageError, HelloRefusedError
from app.robots.hub import RobotHub
from robot.agent import protocol as p

router = APIRouter(tags=["robots"])
log = logging.getLogger(__name__)

HELLO_TIMEOUT_S = 10.0
MAX_BAD_MESSAGES = 20
"""Invalid messages in a row before the studio gives up on a connection."""
CLOSE_POLICY_VIOLATION = 1008


async def _receive(websocket: WebSocket) -> str | bytes:
    event = await websocket.receive()
    if event["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(event.get("code", 1000))
    text = event.get("text")
    return text if text is not None else (event.get("bytes") or b"")


async def _refuse(websocket: WebSocket, detail: str) -> None:
    with contextlib.suppress(Exception):  # the agent may have gone already
        await websocket.send_text(p.StudioError(detail=detail[:2000]).model_dump_json())
        await websocket.close(code=CLOSE_POLICY_VIOLATION, reason=detail[:120])


async def _hello(websocket: WebSocket) -> p.Hello | None:
    """The first message, if it is a valid hello; the socket is closed otherwise."""
    try:
        raw = await asyncio.wait_for(_receive(websocket), HELLO_TIMEOUT_S)
    except TimeoutError:
        await _refuse(websocket, f"no hello within {HELLO_TIMEOUT_S:.0f} s")
        return None
    try:
        message = p.parse_agent_message(raw)
    except p.ProtocolError as error:
        await _refuse(websocket, f"the first message must be a valid hello: {error}")
        return None
    if not isinstance(message, p.Hello):
        await _refuse(websocket, f"the first message must be hello, not {message.type}")
        return None
    return message


@router.websocket("/ws/agent")
async def agent(websocket: WebSocket) -> None:
    hub: RobotHub = websocket.app.state.robots
    token = bearer_token(websocket.headers.get("authorization"))
    robot = await asyncio.to_thread(hub.registry.authenticate, token)
    await websocket.accept()
    if robot is None:
        await websocket.close(code=p.CLOSE_UNAUTHORISED, reason="missing, wrong or revoked token")
        return
    try:
        hello = await _hello(websocket)
    except WebSocketDisconnect:
        return
    if hello is None:
        return
    try:
        connection = await hub.connect(robot, websocket, hello)
    except HelloRefusedError as error:
        await _refuse(websocket, str(error))
        return
    receiver = asyncio.create_task(_receive_forever(websocket, hub, connection))
    closed = asyncio.create_task(connection.closed.wait())
    try:
        # Ends when the agent goes, or when the studio closes the connection (replaced by a
        # newer one, token rotated): then nothing more is read from it.
        await asyncio.wait({receiver, closed}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (receiver, closed):
            task.cancel()
        with anyio.CancelScope(shield=True):  # a closing server cancels us: still end the run
            results = await asyncio.gather(receiver, closed, return_exceptions=True)
            for result in results:
                if isinstance(result, Exception) and not isinstance(result, WebSocketDisconnect):
                    log.error("robot %s: the agent connection failed", robot.id, exc_info=result)
            try:
                await hub.disconnect(connection)
            except Exception:  # the socket is gone either way; what failed is in the log
                log.exception("robot %s: cleaning up after the agent connection failed", robot.id)


async def _receive_forever(websocket: WebSocket, hub: RobotHub, connection: AgentConnection) -> None:
    bad_in_a_row = 0
    while True:
        raw = await _receive(websocket)
        try:
            message = p.parse_agent_message(raw)
            await hub.handle(connection, message)
        except (p.ProtocolError, AgentMessageError) as error:
            bad_in_a_row += 1
            await connection.send(p.StudioError(detail=str(error)[:2000]))
            if bad_in_a_row >= MAX_BAD_MESSAGES:
                await connection.close(CLOSE_POLICY_VIOLATION, f"{MAX_BAD_MESSAGES} invalid messages in a row")
                return
            continue
        except Exception as error:  # the studio's fault, not the agent's: say so, keep the connection
            log.exception("robot %s: handling a message failed", connection.robot_id)
            await connection.send(p.StudioError(detail=f"the studio failed to handle the message: {error}"[:2000]))
            continue
        bad_in_a_row = 0
