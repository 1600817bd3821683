"""Shared fixtures: envs that are always closed, whatever a test does."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest

from robot.envs.dolly_in import DollyInEnv


@pytest.fixture
def make_env() -> Iterator[Callable[..., DollyInEnv]]:
    """Build DollyInEnv instances (any options) and close them after the test."""
    envs: list[DollyInEnv] = []

    def factory(**kwargs: Any) -> DollyInEnv:
        env = DollyInEnv(**kwargs)
        envs.append(env)
        return env

    yield factory
    for env in envs:
        env.close()
