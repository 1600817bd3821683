"""A sim-to-real campaign: the paper's real-world evaluation, run by the studio.

For a robot and the policy deployed on it: `runs_per_start` runs from each canonical
start, left (P1), centre (P3) and right (P5), then `random_runs` runs from random starts
(the paper: one run per canonical start and 75 random trials; the defaults here take 3
per start for a mean). Runs go one after another, each with its sim twin, on the twin
backend faster than real time (`realtime: false`; a real robot ignores it). Run `i`
gets seed `seed + i`, so a campaign can be run again exactly. The tables come from the
finished runs (`GET /api/policies/{id}/sim2real`, `app.robots.sim2real`).

The campaign is an asyncio task of the hub: cancelling it stops the run in progress
(an `estop`) and starts no other. A run that fails (the agent went away, or never
answered) ends the campaign as failed; runs that the safety layer stopped count, as
the failures of the task they are.
"""

from __future__ import annotations

import asyncio
import contextlib
import secrets
from dataclasses import dataclass
from datetime import datetime
from typing import Protocol

from app.models import Run, RunStatus, utc_now
from app.robots.run_request import RunRequest

CANONICAL_ORDER = ("P1", "P3", "P5")
"""Left, centre, right: the paper's canonical starts, in its tables' order."""
DEFAULT_RUNS_PER_START = 3
DEFAULT_RANDOM_RUNS = 75
RUN_MARGIN_S = 30.0
"""Time a run may take beyond its max_seconds (start-up, the last messages) before the
campaign gives up on it."""


@dataclass(frozen=True)
class CampaignPlan:
    runs_per_start: int = DEFAULT_RUNS_PER_START
    random_runs: int = DEFAULT_RANDOM_RUNS
    max_seconds: float = 60.0
    """Each run's limit (the episode's own limit is 50 s at 30 Hz)."""
    seed: int | None = None
    """Run i's seed is seed + i; drawn at random when not given."""
    frame_hz: float = 0.0
    """Frames a second streamed during the runs (0: none, the fastest)."""

    def starts(self) -> list[str]:
        return [start for start in CANONICAL_ORDER for _ in range(self.runs_per_start)] + ["random"] * self.random_runs


class CampaignHub(Protocol):
    """What a campaign needs of the hub that runs it (`app.robots.hub.RobotHub`): the hub
    creates campaigns, so the campaign knows it only by these."""

    async def start_run(self, robot_id: int, request: RunRequest, campaign_id: int | None = None) -> Run: ...

    async def wait_run(self, robot_id: int, run_id: int) -> Run: ...

    async def estop(self, robot_id: int, reason: str = "") -> bool: ...

    async def fail_run(self, robot_id: int, run_id: int, reason: str) -> None: ...


class Campaign:
    def __init__(self, campaign_id: int, robot_id: int, policy_id: int, plan: CampaignPlan, hub: CampaignHub) -> None:
        self.id = campaign_id
        self.robot_id = robot_id
        self.policy_id = policy_id
        self.plan = plan
        self.seed = plan.seed if plan.seed is not None else secrets.randbelow(2**31 - 10_000)
        self.starts = plan.starts()
        self.hub = hub
        self.status = "running"
        """running, finished, cancelled or failed."""
        self.error = ""
        self.run_ids: list[int] = []
        self.runs_done = 0
        self.current_run_id: int | None = None
        self.created_at: datetime = utc_now()
        self.finished_at: datetime | None = None
        self._task: asyncio.Task[None] | None = None

    @property
    def running(self) -> bool:
        return self.status == "running"

    def begin(self) -> None:
        self._task = asyncio.create_task(self._run_all(), name=f"campaign-{self.id}")

    def cancel(self) -> None:
        if self._task is not None and not self._task.done():
            self._task.cancel()

    async def wait(self) -> None:
        if self._task is not None:
            await asyncio.gather(self._task, return_exceptions=True)

    async def _run_all(self) -> None:
        try:
            for index, start in enumerate(self.starts):
                request = RunRequest(
                    start=start,
                    seed=self.seed + index,
                    max_seconds=self.plan.max_seconds,
                    realtime=False,
                    frame_hz=self.plan.frame_hz,
                )
                run = await self.hub.start_run(self.robot_id, request, campaign_id=self.id)
                assert run.id is not None
                self.current_run_id = run.id
                self.run_ids.append(run.id)
                try:
                    final = await asyncio.wait_for(
                        self.hub.wait_run(self.robot_id, run.id), self.plan.max_seconds + RUN_MARGIN_S
                    )
                except TimeoutError:
                    await self.hub.estop(self.robot_id, f"campaign {self.id}: run {run.id} took too long")
                    await self.hub.fail_run(self.robot_id, run.id, "no run_finished in time (campaign)")
                    raise RuntimeError(f"run {run.id} did not finish within its time") from None
                self.runs_done += 1
                self.current_run_id = None
                if final.status == RunStatus.failed.value:
                    raise RuntimeError(f"run {run.id} failed: {final.reason}")
            self.status = "finished"
        except asyncio.CancelledError:
            self.status = "cancelled"
            if self.current_run_id is not None:
                with contextlib.suppress(Exception):  # the robot may be gone: nothing to stop then
                    await self.hub.estop(self.robot_id, f"campaign {self.id} cancelled")
            raise
        except Exception as error:  # offline, no policy ready, a failed run: the campaign ends here
            self.status, self.error = "failed", str(error)
        finally:
            self.finished_at = utc_now()
