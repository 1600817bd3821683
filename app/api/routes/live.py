"""/ws/robots/{id}/live: a robot's live feed for the browser, real and sim side by side;
/ws/robots/{id}/takeover: an operator taking over the robot's run (below the feed's format).

The server sends; whatever the browser sends is ignored. An unknown robot is closed with
4404, an id no robot row can have (below 1 or over 2**31 - 1, the REST routes' 422) with
4422 and the reason "robot id out of range". Messages (the models are in `app.robots.live`):

Text frames, one JSON object each, `type` naming it:

- `status`, first and whenever the robot's state changes:
  `{"type": "status", "robot_id": 1, "online": true, "deployed_policy_id": 3,
  "deploy_status": "ready", "deploy_reason": "", "run": null | {"id", "status", "start",
  "seed", "policy_id", "campaign_id"}}`
- `step`, once per control step of the run in progress (about 30 a second, or faster
  on the twin in a campaign):
  `{"type": "step", "run_id": 7, "step": 41, "real": SAMPLE, "action": [0.8, -0.1],
  "driver": "policy" | "operator", "sim": SAMPLE | null, "sim_ended": false,
  "sim_outcome": null}`, where a SAMPLE is
  `{"t", "x", "y", "area", "visible", "pose_x", "pose_y", "yaw", "pan", "tilt", "reward"}`
  (framing in the frame's units, 120 x 80, area in percent; pose in metres and radians,
  subject at the origin; t in seconds since the start). `sim` is the sim twin's step,
  its last one held once its episode ended; null for a run without a twin (`here`).
- `safety`: `{"type": "safety", "run_id", "event", "detail", "step"}` (`event` as in
  `robot.agent.protocol.SAFETY_EVENTS`).
- `takeover`: `{"type": "takeover", "run_id", "event": "start" | "end", "step", "steps",
  "reason"}`: an operator took over (`step` the first step they drove) or handed back
  (`step` the last, `steps` how many, `reason` `released`, `stale` or `run_ended`).
- `run_finished`: `{"type": "run_finished", "run_id", "status", "outcome", "reason",
  "steps", "total_reward", "sim_total_reward", "takeovers": [{"started_step",
  "ended_step", "steps", "reason"}], "operator_steps"}`.

Binary frames, each one camera JPEG after a one-byte tag: `0x01` the robot's camera (as
the agent streams it, at the run's frame_hz), `0x02` the sim twin's (rendered every
`control_hz / frame_hz` steps, only while someone watches). A frame shows the step of the
latest `step` message or an earlier one.

A browser that reads slowly loses its oldest messages (64 are held) rather than
slowing the robot.

The takeover socket needs the operator role and the studio's own origin, as every socket
that drives a robot (`app.security.guard`: another site's page is refused at the
handshake). The browser sends the teleop socket's `input` messages (docs/protocol.md):
`{"type": "input", "axes": [...], "buttons": [...], "t": ms, "source": "gamepad" |
"keyboard", "connected": true, "pad": ""}`, while the dead-man is held (LB or RB, or a
keyboard drive key) and once more on release. Each goes to the agent of the robot's run in
progress as a `takeover` (`app.robots.takeover`); the robot drives with it from its next
step and hands back to the policy on release or 250 ms without input. The studio answers
only when it cannot: `{"type": "error", "message": "...", "about": "takeover"}` (no run in
progress, another operator driving: at most once a second), or `about: "input"` for a
malformed message. Input is parsed strictly (`app.teleop.protocol`): a string or a bool
where a number is expected (`"axes": ["0", "-1"]`, `"buttons": [false, true]`), a string
for `connected`, or null for a field, is malformed, and none of it reaches the robot.
`MAX_BAD_MESSAGES` malformed messages in a row close the socket (1008), one over 16 kB
closes it with 1009, an unknown robot with 4404, an id out of range with 4422.
"""

from __future__ import annotations

import asyncio
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from pydantic import TypeAdapter, ValidationError

from app.accounts import Role
from app.robots.hub import RobotHub
from app.robots.live import LiveSubscriber
from app.robots.registry import RobotConflictError, RobotNotFoundError
from app.security.live_credentials import close_when_credentials_end
from app.teleop import protocol as teleop

router = APIRouter(tags=["robots"])

CLOSE_NOT_FOUND = 4404
CLOSE_OUT_OF_RANGE = 4422
"""An id no robot can have: the REST routes answer it 422, the sockets close with 4422."""
CLOSE_POLICY_VIOLATION = 1008
MAX_ROBOT_ID = 2**31 - 1
"""The largest id a robot row can have (an SQL integer), as the REST routes' `RobotId`: a
larger one would overflow the database's query (an OverflowError, and no close frame)."""
MAX_BAD_MESSAGES = 20
"""Malformed takeover messages in a row before the studio closes the socket."""
REFUSAL_EVERY_S = 1.0
"""The same refusal is answered at most this often (the page sends up to 60 inputs a second)."""
_INPUT: TypeAdapter[teleop.InputMessage] = TypeAdapter(teleop.InputMessage)


async def _refused_id(websocket: WebSocket, robot_id: int) -> bool:
    """Close the (accepted) socket with 4422 if no robot can have `robot_id`; True if closed."""
    if 1 <= robot_id <= MAX_ROBOT_ID:
        return False
    await websocket.close(code=CLOSE_OUT_OF_RANGE, reason="robot id out of range")
    return True


@router.websocket("/ws/robots/{robot_id}/live")
async def live_feed(websocket: WebSocket, robot_id: int) -> None:
    hub: RobotHub = websocket.app.state.robots
    await websocket.accept()
    if await _refused_id(websocket, robot_id):
        return
    try:
        status = await hub.status_message(robot_id)
    except RobotNotFoundError as error:
        await websocket.close(code=CLOSE_NOT_FOUND, reason=str(error))
        return
    subscriber = hub.live.subscribe(robot_id)
    subscriber.offer(status.model_dump_json())
    sender = asyncio.create_task(_send_forever(websocket, subscriber))
    credentials = asyncio.create_task(close_when_credentials_end(websocket, Role.viewer))
    try:
        while not sender.done():
            event = await websocket.receive()
            if event["type"] == "websocket.disconnect":
                break
    finally:
        hub.live.unsubscribe(robot_id, subscriber)
        sender.cancel()
        credentials.cancel()
        await asyncio.gather(sender, credentials, return_exceptions=True)


async def _send_forever(websocket: WebSocket, subscriber: LiveSubscriber) -> None:
    while True:
        item = await subscriber.queue.get()
        if isinstance(item, bytes):
            await websocket.send_bytes(item)
        else:
            await websocket.send_text(item)


@router.websocket("/ws/robots/{robot_id}/takeover")
async def takeover(websocket: WebSocket, robot_id: int) -> None:
    hub: RobotHub = websocket.app.state.robots
    await websocket.accept()
    if await _refused_id(websocket, robot_id):
        return
    try:
        await asyncio.to_thread(hub.registry.get, robot_id)
    except RobotNotFoundError as error:
        await websocket.close(code=CLOSE_NOT_FOUND, reason=str(error))
        return
    client = object()  # this socket, as the hub tells drivers apart
    credentials = asyncio.create_task(close_when_credentials_end(websocket, Role.operator))
    refused_at: dict[str, float] = {}

    async def answer(message: str, about: str) -> None:
        now = time.monotonic()
        if now - refused_at.get(message, -REFUSAL_EVERY_S) >= REFUSAL_EVERY_S:
            refused_at[message] = now
            await websocket.send_text(teleop.Error(message=message, about=about).model_dump_json())

    try:
        bad_in_a_row = 0
        while True:  # until the browser goes, or its credentials end (`credentials` closes the socket)
            event = await websocket.receive()
            if event["type"] == "websocket.disconnect":
                break
            raw = event.get("text")
            if raw is None:
                raw = event.get("bytes") or b""
            if len(raw) > teleop.MAX_MESSAGE_BYTES:
                await websocket.close(code=teleop.CLOSE_TOO_BIG, reason="message too big")
                break
            try:
                message = _INPUT.validate_json(raw)
            except ValidationError as error:
                bad_in_a_row += 1
                problems = "; ".join(
                    f"{'.'.join(str(p) for p in e['loc']) or 'message'}: {e['msg']}" for e in error.errors()[:3]
                )
                await answer(f"invalid takeover input: {problems}", "input")
                if bad_in_a_row >= MAX_BAD_MESSAGES:
                    await websocket.close(code=CLOSE_POLICY_VIOLATION, reason="too many invalid messages")
                    break
                continue
            bad_in_a_row = 0
            try:
                await hub.takeovers.offer(robot_id, client, message)
            except RobotConflictError as error:  # no run in progress, another operator, the robot offline
                await answer(str(error), "takeover")
    except WebSocketDisconnect:
        pass
    finally:
        credentials.cancel()
        await asyncio.gather(credentials, return_exceptions=True)
        await hub.takeovers.leave(robot_id, client)
