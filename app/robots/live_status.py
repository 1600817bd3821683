"""The status browsers watching a robot are sent (`app.robots.live.LiveStatus`).

Sent on subscribing, and published by the hub's parts whenever the robot's connection,
deployment or run changes; built only when a browser watches.
"""

from __future__ import annotations

import asyncio
import contextlib

from app.robots import live
from app.robots.hub_state import HubState


async def status_message(state: HubState, robot_id: int) -> live.LiveStatus:
    robot = await asyncio.to_thread(state.registry.get, robot_id)
    active = state.active.get(robot_id)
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
        online=state.online(robot_id),
        deployed_policy_id=robot.deployed_policy_id,
        deploy_status=robot.deploy_status,
        deploy_reason=robot.deploy_reason,
        run=run,
    )


async def publish_status(state: HubState, robot_id: int) -> None:
    if not state.live.watched(robot_id):
        return
    with contextlib.suppress(LookupError):
        state.live.publish(robot_id, await status_message(state, robot_id))
