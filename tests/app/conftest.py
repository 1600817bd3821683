"""Fixtures of the studio's tests: a real database in a temporary data folder, real demos.

Demonstrations are recorded once per test session by running the scripted expert, and
saved afresh into each test's library (saving takes milliseconds, recording does not).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from app.api.main import create_app
from app.library.demo_files import Demonstration
from app.models import Demo, DemoSource
from app.studio import Studio
from robot.envs.dolly_in import DollyInEnv
from robot.evaluation import run_episode
from robot.expert import ScriptedExpert
from robot.spaces import ACTION_FIELDS
from tests.loopback import LoopbackClient


def record_expert(
    task: str, seed: int, start: str = "P3", operator: str = "steady", max_steps: int | None = None
) -> Demonstration:
    """One scripted-expert take as a Demonstration (what the recorder would produce)."""
    env = DollyInEnv(task=task, max_steps=max_steps)
    try:
        result, trace = run_episode(env, ScriptedExpert(task, operator, seed=seed), seed=seed, start=start)
    finally:
        env.close()
    steps = len(trace.actions)
    return Demonstration(
        obs=np.array(trace.observations),
        acts=np.array(trace.actions),
        rews=np.array(trace.rewards),
        infos=trace.infos[1:],
        terminal=result.outcome != "timeout",
        timestamps=np.arange(steps + 1) / 30.0,
        operator_input=np.array(trace.actions),
        meta={
            "task": task,
            "start": start,
            "operator": operator,
            "operator_input_fields": list(ACTION_FIELDS[task]),
        },
    )


@pytest.fixture(scope="session")
def expert_takes() -> dict[str, list[Demonstration]]:
    """Six takes per task from P1, P3 and P5, recorded once."""
    return {
        task: [record_expert(task, seed, start=("P1", "P3", "P5")[seed % 3]) for seed in range(6)]
        for task in ("base", "full")
    }


@pytest.fixture
def add_demo(studio: Studio, expert_takes) -> Callable[..., Demo]:
    """Save a recorded take into the test's library: add_demo(task, index, **metadata)."""

    def add(task: str = "base", index: int = 0, **metadata) -> Demo:
        take = expert_takes[task][index % len(expert_takes[task])]
        metadata.setdefault("start", take.meta["start"])
        metadata.setdefault("operator", "steady")
        metadata.setdefault("source", DemoSource.synthetic)
        return studio.library.add(take, task, **metadata)

    return add


@contextmanager
def api_on(studio: Studio) -> Iterator[LoopbackClient]:
    """The API served on `studio` itself (the same database and storage the test writes to)."""
    app = create_app(studio.settings)
    app.state.studio.close()
    app.state.studio = studio
    with LoopbackClient(app) as test_client:
        yield test_client


@pytest.fixture
def client(studio: Studio) -> Iterator[LoopbackClient]:
    """The API on the test's studio (the same database the fixtures write to)."""
    with api_on(studio) as test_client:
        yield test_client
