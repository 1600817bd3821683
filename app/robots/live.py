"""The live feed of a robot for browsers: its messages and the subscribers' queues.

The route (`/ws/robots/{id}/live`, `app.api.routes.live`) documents the wire format.
Each subscriber has a bounded queue: a browser that reads too slowly loses its oldest
messages rather than slowing the agent's connection, which must never wait for a tab.
"""

from __future__ import annotations

import asyncio
from typing import Literal

from pydantic import BaseModel

from app.robots.runs import StepSample

REAL_FRAME = 0x01
"""First byte of a binary message holding the robot's camera JPEG."""
SIM_FRAME = 0x02
"""First byte of a binary message holding the sim twin's camera JPEG."""
QUEUE_LENGTH = 64
"""Messages held per subscriber (about a second of steps and frames at 30 Hz)."""


class LiveRun(BaseModel):
    id: int
    status: str
    start: str
    seed: int | None
    policy_id: int
    campaign_id: int | None


class LiveStatus(BaseModel):
    """Sent on subscribing, and whenever the robot's connection, deployment or run changes."""

    type: Literal["status"] = "status"
    robot_id: int
    online: bool
    deployed_policy_id: int | None
    deploy_status: str
    deploy_reason: str
    run: LiveRun | None
    """The run in progress, if any."""


class LiveStep(BaseModel):
    """One control step of the run in progress: the robot's and its twin's."""

    type: Literal["step"] = "step"
    run_id: int
    step: int
    real: StepSample
    action: list[float]
    """The command the robot sent after its safety layer, one value per action field in [-1, 1]."""
    driver: Literal["policy", "operator"] = "policy"
    """Who chose this step's action: the policy, or an operator taking over (`app.robots.takeover`)."""
    sim: StepSample | None
    """The twin's step (its last one, held, once its episode ended); None for a run without a twin."""
    sim_ended: bool
    sim_outcome: str | None


class LiveSafety(BaseModel):
    type: Literal["safety"] = "safety"
    run_id: int | None
    event: str
    detail: str
    step: int | None


class LiveTakeover(BaseModel):
    """An operator took over the run (`start`) or handed it back (`end`)."""

    type: Literal["takeover"] = "takeover"
    run_id: int
    event: Literal["start", "end"]
    step: int
    """`start`: the first step the operator drove; `end`: the last one."""
    steps: int
    """`end`: the steps this takeover drove (0 for `start`)."""
    reason: str
    """`end`: `released`, `stale` (no input for 250 ms) or `run_ended`."""


class TakeoverLog(BaseModel):
    """One takeover of a run, as its row keeps it (`app.robots.takeover.takeover_entry`)."""

    started_step: int
    ended_step: int
    steps: int
    reason: str


class LiveRunFinished(BaseModel):
    type: Literal["run_finished"] = "run_finished"
    run_id: int
    status: str
    outcome: str | None
    reason: str
    steps: int
    total_reward: float | None
    sim_total_reward: float | None
    takeovers: list[TakeoverLog] = []
    """The operator's takeovers of the run, in order."""
    operator_steps: int = 0
    """The steps an operator drove, of `steps`."""


class LiveSubscriber:
    """One browser's queue of outgoing messages (text for JSON, bytes for frames)."""

    def __init__(self, length: int = QUEUE_LENGTH) -> None:
        self.queue: asyncio.Queue[str | bytes] = asyncio.Queue(maxsize=length)
        self.dropped = 0

    def offer(self, item: str | bytes) -> None:
        """Queue `item`, dropping the oldest queued message when the queue is full."""
        if self.queue.full():
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(item)


class LiveFeed:
    """Who watches which robot, and what they are sent."""

    def __init__(self) -> None:
        self._subscribers: dict[int, set[LiveSubscriber]] = {}

    def subscribe(self, robot_id: int) -> LiveSubscriber:
        subscriber = LiveSubscriber()
        self._subscribers.setdefault(robot_id, set()).add(subscriber)
        return subscriber

    def unsubscribe(self, robot_id: int, subscriber: LiveSubscriber) -> None:
        watchers = self._subscribers.get(robot_id)
        if watchers is not None:
            watchers.discard(subscriber)
            if not watchers:
                del self._subscribers[robot_id]

    def watched(self, robot_id: int) -> bool:
        """Does anyone watch? (The twin renders its frames only for someone to see.)"""
        return bool(self._subscribers.get(robot_id))

    def publish(self, robot_id: int, message: BaseModel) -> None:
        watchers = self._subscribers.get(robot_id)
        if not watchers:
            return
        text = message.model_dump_json()
        for subscriber in watchers:
            subscriber.offer(text)

    def publish_frame(self, robot_id: int, kind: int, jpeg: bytes) -> None:
        watchers = self._subscribers.get(robot_id)
        if not watchers:
            return
        data = bytes((kind,)) + jpeg
        for subscriber in watchers:
            subscriber.offer(data)
