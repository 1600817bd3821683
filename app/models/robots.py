"""The robots' tables: the robot agents the studio knows, and the runs of policies on them."""

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, Column
from sqlmodel import Field, SQLModel

from app.models.common import utc_now


class RobotBackend(StrEnum):
    twin = "twin"
    """The simulated robot of `robot.envs` (PyBullet), run by `dolly agent --backend twin`."""
    ros2 = "ros2"
    """A real ROSbot, through ROS 2."""


class DeployState(StrEnum):
    none = "none"
    """Nothing deployed."""
    pending = "pending"
    """The studio sent `deploy`; the agent has not answered yet."""
    ready = "ready"
    """The agent checked the files and loaded the policy: runs may start."""
    refused = "refused"
    """The agent refused the policy (its contract does not fit the robot): `deploy_reason` says why."""
    error = "error"
    """The download or loading failed: `deploy_reason` says why."""


class Robot(SQLModel, table=True):
    """A robot agent the studio knows: its token's hash, what it can do, what it runs."""

    __tablename__ = "robots"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=64, unique=True, index=True)
    backend: str = Field(max_length=8)
    token_hash: str = Field(max_length=64, index=True)
    """sha256 (hex) of the agent's token; the token itself is shown once and never stored."""
    token_created_at: datetime = Field(default_factory=utc_now)
    token_revoked_at: datetime | None = None
    """Set when the token was revoked: the agent is refused until the token is rotated."""
    created_at: datetime = Field(default_factory=utc_now)
    last_heartbeat_at: datetime | None = None
    """The last heartbeat saved (the hub saves one every few seconds, and on disconnect)."""
    capabilities: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    """What the agent's last `hello` said it can do (`robot.agent.protocol.Capabilities`)."""
    deployed_policy_id: int | None = Field(default=None, index=True)
    """No foreign key: a policy deleted from the registry leaves the robot's record of it."""
    deploy_status: str = Field(default=DeployState.none.value, max_length=16)
    deploy_reason: str = Field(default="", max_length=2000)


class RunStatus(StrEnum):
    queued = "queued"
    """Sent to the agent; it has not started yet."""
    running = "running"
    finished = "finished"
    """The run ended with an outcome of the task (success, a failure of the task, timeout)."""
    stopped = "stopped"
    """The agent's safety layer stopped it (estop, watchdog, ...): `reason` says which."""
    failed = "failed"
    """It could not run to its end: the agent disconnected or answered an error."""


ENDED_RUN_STATUSES = (RunStatus.finished.value, RunStatus.stopped.value, RunStatus.failed.value)


class Run(SQLModel, table=True):
    """One episode of a deployed policy on a robot, with its sim twin.

    The per-step series (real and sim) are in `data/runs/run-<id:06d>.json` (`app.robots.runs`).
    """

    __tablename__ = "runs"

    id: int | None = Field(default=None, primary_key=True)
    robot_id: int = Field(foreign_key="robots.id", index=True, ondelete="CASCADE")
    policy_id: int = Field(index=True)
    start: str = Field(max_length=16, index=True)
    seed: int | None = None
    status: str = Field(default=RunStatus.queued.value, index=True, max_length=16)
    outcome: str | None = Field(default=None, max_length=64)
    reason: str = Field(default="", max_length=2000)
    steps: int = 0
    total_reward: float | None = None
    """The real run's cumulative handcrafted reward (as the agent reports it)."""
    sim_total_reward: float | None = None
    """The sim twin's cumulative reward from the same start and seed."""
    safety_events: list[dict[str, Any]] = Field(default_factory=list, sa_column=Column(JSON, nullable=False))
    """The safety layer's events during the run: event, detail, step."""
    created_at: datetime = Field(default_factory=utc_now, index=True)
    started_at: datetime | None = None
    finished_at: datetime | None = None
    campaign_id: int | None = Field(default=None, index=True)
    """The sim-to-real campaign the run belongs to, if any (`app.robots.campaign`)."""
