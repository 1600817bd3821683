"""A run in progress, and its sim twin: built, stepped and closed in a thread of its own.

Each twin (`app.robots.shadow`) steps in a thread of its own, so that pybullet never
stalls the server's event loop; every call of one twin goes to that thread, in order.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeVar

from app.models import Run
from app.robots.connection import AgentConnection
from app.robots.registry import RobotConflictError
from app.robots.runs import RunSeries
from robot.agent import protocol as p

if TYPE_CHECKING:
    from app.library.policies import PolicyRegistry
    from app.robots.shadow import ShadowRun

log = logging.getLogger(__name__)
T = TypeVar("T")


@dataclass(eq=False)
class ActiveRun:
    """A run in progress: its row, series, twin and the connection that runs it."""

    run: Run
    connection: AgentConnection
    series: RunSeries
    shadow: ShadowRun | None
    executor: ThreadPoolExecutor | None
    frame_every: int
    """Render a twin frame every this many steps (0: none)."""
    safety_events: list[dict[str, Any]] = field(default_factory=list)
    """The safety layer's events and the operator's takeovers (`app.robots.takeover`), in order."""
    takeover_open: p.TakeoverEvent | None = None
    """The start of the takeover in progress, while the operator drives."""
    last_step: int = -1
    flushed_version: int = 0
    flushed_at: float = field(default_factory=time.monotonic)
    flush_lock: asyncio.Lock = field(default_factory=asyncio.Lock)
    finishing: bool = False
    done: asyncio.Event = field(default_factory=asyncio.Event)
    final: Run | None = None
    watchdog: asyncio.Task[None] | None = None
    """Fails the run if the agent does not start it."""
    ending: asyncio.Task[None] | None = None
    """The task that ends the run (held: a task nobody references may be collected)."""

    @property
    def run_id(self) -> int:
        assert self.run.id is not None
        return self.run.id

    async def in_twin(self, function: Callable[[], T]) -> T:
        """Call `function` in the twin's own thread (every twin call, in order)."""
        assert self.executor is not None
        return await asyncio.get_running_loop().run_in_executor(self.executor, function)


async def build_twin(
    policies: PolicyRegistry, policy_id: int, start: str, seed: int, max_seconds: float
) -> tuple[ShadowRun | None, ThreadPoolExecutor | None]:
    """The run's twin and its thread; none for a start the twin cannot take. RobotConflictError
    when the twin cannot run the policy."""
    from app.robots.shadow import NO_TWIN_STARTS, ShadowRun, steps_for  # pybullet: with the first run

    if start in NO_TWIN_STARTS:
        return None, None
    executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"twin-{policy_id}")
    loop = asyncio.get_running_loop()
    try:
        shadow = await loop.run_in_executor(
            executor,
            lambda: ShadowRun.from_registry(policies, policy_id, start, seed, steps_for(max_seconds)),
        )
    except Exception as error:  # a refused contract, a missing file: nothing starts
        executor.shutdown(wait=False)
        raise RobotConflictError(f"the sim twin cannot run policy {policy_id}: {error}") from error
    return shadow, executor


async def close_twin(shadow: ShadowRun | None, executor: ThreadPoolExecutor | None) -> None:
    if executor is None:
        return
    if shadow is not None:
        try:
            await asyncio.get_running_loop().run_in_executor(executor, shadow.close)
        except Exception:
            log.exception("closing a sim twin failed")
    executor.shutdown(wait=False)
