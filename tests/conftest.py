"""Shared fixtures: envs that are always closed, and a studio on a real database in a
temporary data folder."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from app.core.config import Settings
from app.studio import Studio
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


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    return Settings(data_dir=tmp_path / "data")


@pytest.fixture
def studio(settings: Settings) -> Iterator[Studio]:
    studio = Studio(settings)
    yield studio
    studio.close()
