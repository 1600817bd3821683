"""The connected robot agents, and what the studio does with what they say.

`RobotHub` is the one object the routes hold; it puts together the parts, each in a
module of its own, around the state they share (`app.robots.hub_state`):

- the agents' sessions, `hello` to going away, and their messages
  (`app.robots.agent_sessions`, over `app.robots.connection`);
- deploying a policy to a robot (`app.robots.deploys`);
- runs, with their sim twin in lockstep (`app.robots.run_control`, `app.robots.active_run`);
- an operator taking over a run from the Robot page (`app.robots.takeover`);
- the status browsers watching a robot are sent (`app.robots.live_status`);
- and here: sim-to-real campaigns (`app.robots.campaign`), the emergency stop, and
  what ends with a robot or with the studio.

Everything here runs on the server's event loop; database calls go to a worker
thread so that a busy SQLite file never stalls the sockets, and each twin steps in a
thread of its own. Messages of one connection are handled one after another, in order.
"""

from __future__ import annotations

import asyncio
import contextlib
from datetime import datetime
from typing import TYPE_CHECKING, Any

from app.library.policies import PolicyRegistry
from app.models import DeployState, Robot, Run, RunStatus
from app.robots.active_run import ActiveRun
from app.robots.agent_sessions import AgentSessions
from app.robots.campaign import Campaign, CampaignPlan
from app.robots.connection import AgentConnection
from app.robots.deploys import Deploys
from app.robots.hub_state import HubState
from app.robots.live import LiveFeed, LiveStatus
from app.robots.live_status import status_message
from app.robots.registry import RobotConflictError, RobotRegistry
from app.robots.run_control import RunControl
from app.robots.run_request import RunRequest, same_start
from app.robots.runs import RunStore
from app.robots.takeover import Takeovers
from robot.agent import protocol as p

if TYPE_CHECKING:
    from fastapi import WebSocket

    from app.studio import Studio

CLOSE_GOING_AWAY = 1001


class RobotHub:
    def __init__(self, studio: Studio) -> None:
        self.studio = studio
        self.state = HubState(
            registry=RobotRegistry(studio.db),
            runs=RunStore(studio.db, studio.storage),
            policies=studio.policies,
            live=LiveFeed(),
            heartbeat_s=studio.settings.agent_heartbeat_s,
        )
        self.deploys = Deploys(self.state)
        self.run_control = RunControl(self.state)
        self.sessions = AgentSessions(self.state, self.deploys, self.run_control)
        self.takeovers = Takeovers(self.state, studio.settings.teleop_mapping)
        self.recovered = self.runs.recover_interrupted()

    # -- the shared state, by the names the routes know ----------------------------------
    @property
    def heartbeat_s(self) -> float:
        return self.state.heartbeat_s

    @property
    def registry(self) -> RobotRegistry:
        return self.state.registry

    @property
    def runs(self) -> RunStore:
        return self.state.runs

    @property
    def policies(self) -> PolicyRegistry:
        return self.state.policies

    @property
    def live(self) -> LiveFeed:
        return self.state.live

    @property
    def connections(self) -> dict[int, AgentConnection]:
        return self.state.connections

    @property
    def active(self) -> dict[int, ActiveRun]:
        """The run in progress of each robot, by robot id."""
        return self.state.active

    @property
    def campaigns(self) -> dict[int, Campaign]:
        """Each robot's newest campaign (running or not), by robot id."""
        return self.state.campaigns

    # -- state ---------------------------------------------------------------------------
    def online(self, robot_id: int) -> bool:
        return self.state.online(robot_id)

    def last_heartbeat_at(self, robot: Robot) -> datetime | None:
        return self.state.last_heartbeat_at(robot)

    def active_run_id(self, robot_id: int) -> int | None:
        return self.run_control.active_run_id(robot_id)

    def campaign_running(self, robot_id: int) -> bool:
        return self.state.campaign_running(robot_id)

    def series_of(self, run_id: int) -> dict[str, Any] | None:
        """A run in progress's series from memory (newer than its file); None for others."""
        return self.run_control.series_of(run_id)

    # -- connections and their messages ----------------------------------------------------
    async def connect(self, robot: Robot, websocket: WebSocket, hello: p.Hello) -> AgentConnection:
        """Take over the robot's connection, answer `welcome`, resume its deployment."""
        return await self.sessions.connect(robot, websocket, hello)

    async def disconnect(self, connection: AgentConnection) -> None:
        """The connection ended (closed by either side, or replaced)."""
        await self.sessions.disconnect(connection)

    async def close_robot(self, robot_id: int, code: int, reason: str) -> None:
        """Close the robot's connection (its token was rotated or revoked, or it is deleted)."""
        await self.sessions.close_robot(robot_id, code, reason)

    async def handle(self, connection: AgentConnection, message: Any) -> None:
        """Act on one valid message; raises AgentMessageError when it does not fit."""
        await self.sessions.handle(connection, message)

    # -- runs ----------------------------------------------------------------------------
    async def start_run(self, robot_id: int, request: RunRequest, campaign_id: int | None = None) -> Run:
        """Create the run, build its twin, send `run`. RobotConflictError when it cannot start."""
        return await self.run_control.start_run(robot_id, request, campaign_id)

    async def wait_run(self, robot_id: int, run_id: int) -> Run:
        """The run's row once it has ended."""
        return await self.run_control.wait_run(robot_id, run_id)

    async def fail_run(self, robot_id: int, run_id: int, reason: str) -> None:
        await self.run_control.fail_run(robot_id, run_id, reason)

    # -- commands ------------------------------------------------------------------------
    async def deploy(self, robot_id: int, policy_id: int, force: bool = False) -> Robot:
        """Send `deploy`; the robot's deploy status is pending until the agent answers
        (`app.robots.deploys.Deploys.deploy`: a policy not ready needs `force`)."""
        return await self.deploys.deploy(robot_id, policy_id, force)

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
        state = self.state
        robot = await asyncio.to_thread(state.registry.get, robot_id)
        state.connection(robot_id)
        if robot.deployed_policy_id is None or robot.deploy_status != DeployState.ready.value:
            raise RobotConflictError(f"robot {robot_id} has no policy ready (deploy one first)")
        if robot_id in state.active or robot_id in state.starting or state.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        offered = list(robot.capabilities.get("starts") or [])
        missing = [start for start in plan.starts() if offered and not same_start(start, offered)]
        if missing:
            raise RobotConflictError(f"robot {robot_id} cannot start from {sorted(set(missing))} (it offers {offered})")
        ids = [c.id for c in state.campaigns.values()]
        campaign_id = max([await asyncio.to_thread(state.runs.next_campaign_id), *(i + 1 for i in ids)])
        campaign = Campaign(campaign_id, robot_id, robot.deployed_policy_id, plan, self)
        state.campaigns[robot_id] = campaign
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
    async def status_message(self, robot_id: int) -> LiveStatus:
        return await status_message(self.state, robot_id)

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
            await self.run_control.finish_run(active, RunStatus.failed, reason="the robot was deleted")
        await self.close_robot(robot_id, p.CLOSE_UNAUTHORISED, "the robot was deleted")

    async def close(self) -> None:
        """The server stops: campaigns end, runs in progress fail with what they have."""
        for campaign in list(self.campaigns.values()):
            campaign.cancel()
        for campaign in list(self.campaigns.values()):
            await campaign.wait()
        for active in list(self.active.values()):
            await self.run_control.finish_run(active, RunStatus.failed, reason="the studio stopped during the run")
        for connection in list(self.connections.values()):
            await connection.close(CLOSE_GOING_AWAY, "the studio is stopping")
