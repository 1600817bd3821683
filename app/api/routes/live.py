"""/ws/robots/{id}/live: a robot's live feed for the browser, real and sim side by side.

The server sends; whatever the browser sends is ignored. An unknown robot is closed with
4404. Messages (the models are in `app.robots.live`):

Text frames, one JSON object each, `type` naming it:

- `status`, first and whenever the robot's state changes:
  `{"type": "status", "robot_id": 1, "online": true, "deployed_policy_id": 3,
  "deploy_status": "ready", "deploy_reason": "", "run": null | {"id", "status", "start",
  "seed", "policy_id", "campaign_id"}}`
- `step`, once per control step of the run in progress (about 30 a second, or faster
  on the twin in a campaign):
  `{"type": "step", "run_id": 7, "step": 41, "real": SAMPLE, "action": [0.8, -0.1],
  "sim": SAMPLE | null, "sim_ended": false, "sim_outcome": null}`, where a SAMPLE is
  `{"t", "x", "y", "area", "visible", "pose_x", "pose_y", "yaw", "pan", "tilt", "reward"}`
  (framing in the frame's units, 120 x 80, area in percent; pose in metres and radians,
  subject at the origin; t in seconds since the start). `sim` is the sim twin's step,
  its last one held once its episode ended; null for a run without a twin (`here`).
- `safety`: `{"type": "safety", "run_id", "event", "detail", "step"}` (`event` as in
  `robot.agent.protocol.SAFETY_EVENTS`).
- `run_finished`: `{"type": "run_finished", "run_id", "status", "outcome", "reason",
  "steps", "total_reward", "sim_total_reward"}`.

Binary frames, each one camera JPEG after a one-byte tag: `0x01` the robot's camera (as
the agent streams it, at the run's frame_hz), `0x02` the sim twin's (rendered every
`control_hz / frame_hz` steps, only while someone watches). A frame shows the step of the
latest `step` message or an earlier one.

A browser that reads slowly loses its oldest messages (64 are held) rather than
slowing the robot.
"""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, WebSocket

from app.robots.hub import RobotHub
from app.robots.live import LiveSubscriber
from app.robots.registry import RobotNotFoundError
from app.security.live_credentials import close_when_credentials_end
from app.security.principal import Role

router = APIRouter(tags=["robots"])

CLOSE_NOT_FOUND = 4404


@router.websocket("/ws/robots/{robot_id}/live")
async def live_feed(websocket: WebSocket, robot_id: int) -> None:
    hub: RobotHub = websocket.app.state.robots
    await websocket.accept()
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
