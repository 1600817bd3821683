"""Experiment jobs: the paper's experiment as one job (worker.experiments runs it): scripted
demos at each diversity level, a train job per algorithm and seed, the expert's
evaluation, and the report.

The kind's whole contract, in the order a request meets it: its config
(`ExperimentConfig`, stored with the job; `ExperimentJobConfig`, the same fields with
their ranges, is what a request's `config` may hold), its validation (`request_errors`:
strict, and `train_overrides` checked as a train job's config) and its submission
(`prepare`; `app.jobs.submit` queues it).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import InitErrorDetails

from app.jobs.fields import MAX_TIMESTEPS, Shot
from app.jobs.request import JobRequestBody, located, request_error
from app.jobs.train import REQUEST_FIELDS, TRAIN_PRESETS, train_errors

if TYPE_CHECKING:
    from app.studio import Studio

DIVERSITY_LEVELS = ("low", "moderate", "high")
TABLE_ALGOS = ("gail", "ppo", "bc", "td3")
"""Table I's algorithms, in its order."""
RUN_FIELDS = (*REQUEST_FIELDS, "total_timesteps")
"""What each run's request gives beside its config (`worker.experiments.queue_runs`): not
for `train_overrides` to set."""


@dataclass(frozen=True)
class ExperimentConfig:
    task: str = "base"
    shot: str = "dolly_in"
    """The move every run learns (robot.shots), from demos of it."""
    total_timesteps: int = 1_000_000
    """Per run (the paper: 1M). BC trains for its epochs instead."""
    seeds: int = 3
    demos_per_level: int = 25
    algos: tuple[str, ...] = TABLE_ALGOS
    diversity: tuple[str, ...] = DIVERSITY_LEVELS
    """GAIL's learning curves at these levels (Table I uses high)."""
    eval_episodes: int = 100
    train_overrides: dict[str, Any] = field(default_factory=dict)
    """Any TrainConfig fields for every run (e.g. {"gail": {"bc_warm_start_epochs": 10}})."""
    algo_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    """TrainConfig fields for one algorithm's runs only (e.g. {"td3": {"total_timesteps":
    100_000}}: TD3's budget where the others run the preset's)."""
    preset: str | None = None
    """A one-click preset (`TRAIN_PRESETS`) for every run instead of
    `total_timesteps`: the runs are then the jobs the Train page's button queues."""

    @property
    def name(self) -> str:
        """What its files and datasets are named after: the task for the paper's dolly-in
        (as before the shots), `<shot>_<task>` for another shot."""
        return self.task if self.shot == "dolly_in" else f"{self.shot}_{self.task}"

    def __post_init__(self) -> None:
        from robot.shots import get_shot

        get_shot(self.shot).validate_task(self.task)
        unknown = set(self.algo_overrides) - set(TABLE_ALGOS)
        if unknown:
            raise ValueError(f"algo_overrides for unknown algorithms {sorted(unknown)}")
        if self.preset is not None:
            if self.preset not in TRAIN_PRESETS:
                raise ValueError(f"unknown preset {self.preset!r}; choose one of {', '.join(TRAIN_PRESETS)}")
            steps = TRAIN_PRESETS[self.preset]["total_timesteps"]
            object.__setattr__(self, "total_timesteps", steps)  # what the report says it ran


class ExperimentJobConfig(BaseModel):
    """An experiment job's `config`: ExperimentConfig's fields with ranges, but the command
    line's own `algo_overrides` and `preset` (a test checks the two agree)."""

    model_config = ConfigDict(extra="forbid")  # and validated strictly (`_parse`): "8" is no integer

    task: Literal["base", "full"] = "base"
    shot: Shot = "dolly_in"
    total_timesteps: int = Field(default=1_000_000, ge=1, le=MAX_TIMESTEPS)
    seeds: int = Field(default=3, ge=1, le=100)
    demos_per_level: int = Field(default=25, ge=1, le=1000)
    algos: tuple[Literal["gail", "ppo", "bc", "td3"], ...] = Field(
        default=("gail", "ppo", "bc", "td3"), min_length=1, max_length=4
    )
    diversity: tuple[Literal["low", "moderate", "high"], ...] = Field(default=("low", "moderate", "high"), max_length=3)
    eval_episodes: int = Field(default=100, ge=1, le=100_000)
    train_overrides: dict[str, Any] = Field(default_factory=dict)
    """TrainConfig fields for every run, checked as a train job's `config`."""


def _parse(request: JobRequestBody) -> ExperimentJobConfig:
    return ExperimentJobConfig.model_validate_json(json.dumps(request.config), strict=True)


def request_errors(request: JobRequestBody) -> list[InitErrorDetails]:
    """The validation errors of an experiment request, located from the request's root:
    its `config`'s, and its `train_overrides`' as a train config of the experiment's task."""
    try:
        experiment = _parse(request)
    except ValidationError as error:
        return located(error, ("config",))
    per_run = [name for name in RUN_FIELDS if name in experiment.train_overrides]
    if per_run:
        return [
            request_error(("config", "train_overrides", name), f"an experiment sets each run's {name} itself")
            for name in per_run
        ]
    task = request.task or experiment.task
    overrides = {**experiment.train_overrides, "algo": "ppo", "task": task, "dataset_version": None}
    return located(train_errors(overrides), ("config", "train_overrides"))


def prepare(studio: Studio, request: JobRequestBody) -> dict[str, Any]:
    """The config the job stores: the fields the request gave, the request's `task` over
    its config's (nothing to check against the library: the job builds its own)."""
    given = _parse(request)
    values = given.model_dump(include=set(request.config))
    if request.task is not None:
        values["task"] = request.task
    return asdict(ExperimentConfig(**values))
