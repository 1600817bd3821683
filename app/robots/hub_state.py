"""What the hub knows of the robots right now, shared by its parts.

The stores behind it (robots, runs, policies), the live feed to browsers, and by robot
id: its connection, its run in progress (or one being set up), its newest campaign.
The parts that act on it (`app.robots.deploys`, `app.robots.run_control`,
`app.robots.agent_sessions`, `app.robots.hub`) share this one object and read the
robot's state through its questions, so that each answers them the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime

from app.library.policies import PolicyRegistry
from app.models import Robot
from app.robots.active_run import ActiveRun
from app.robots.campaign import Campaign
from app.robots.connection import MISSED_HEARTBEATS_OFFLINE, AgentConnection, RobotOfflineError
from app.robots.live import LiveFeed
from app.robots.registry import RobotRegistry
from app.robots.runs import RunStore


@dataclass(eq=False)
class HubState:
    registry: RobotRegistry
    runs: RunStore
    policies: PolicyRegistry
    live: LiveFeed
    heartbeat_s: float
    connections: dict[int, AgentConnection] = field(default_factory=dict)
    active: dict[int, ActiveRun] = field(default_factory=dict)
    """The run in progress of each robot, by robot id."""
    campaigns: dict[int, Campaign] = field(default_factory=dict)
    """Each robot's newest campaign (running or not), by robot id."""
    starting: set[int] = field(default_factory=set)
    """Robots whose run is being set up (its twin built, its row created), not yet in `active`."""

    def online(self, robot_id: int) -> bool:
        connection = self.connections.get(robot_id)
        if connection is None or connection.closed.is_set():
            return False
        return time.monotonic() - connection.last_seen <= MISSED_HEARTBEATS_OFFLINE * self.heartbeat_s

    def last_heartbeat_at(self, robot: Robot) -> datetime | None:
        connection = self.connections.get(robot.id) if robot.id is not None else None
        return connection.last_seen_at if connection is not None else robot.last_heartbeat_at

    def campaign_running(self, robot_id: int) -> bool:
        campaign = self.campaigns.get(robot_id)
        return campaign is not None and campaign.running

    def connection(self, robot_id: int) -> AgentConnection:
        """The robot's connection; RobotOfflineError unless it is online."""
        connection = self.connections.get(robot_id)
        if connection is None or not self.online(robot_id):
            raise RobotOfflineError(f"robot {robot_id} is offline")
        return connection
