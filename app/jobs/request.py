"""What a job request holds (the body of `POST /api/jobs`, and what `dolly train` and the
experiments send in-process), and the errors its checks answer with.

The request's own fields are parsed strictly, as every job config is: `"1"` or `true` is
no id, `"8"` no seed. Each kind's module (`app.jobs.train`, `.evaluate`, `.experiment`,
`.improve`) checks the fields it takes and its `config`; `app.jobs.submit.JobRequest`
runs the kind's checks, so a request that exists is one whose config fits its kind.
"""

from __future__ import annotations

import json
from typing import Any, Literal

from pydantic import Field, ValidationError, field_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from app.jobs.fields import MAX_ID
from app.models import RequestModel

CONFIG_MAX_BYTES = 64 * 1024
"""A job's `config` as JSON: the largest real one (an experiment's overrides) is under 2 KiB."""


class JobRequestBody(RequestModel):
    """The fields of a job request, each checked on its own (`app.jobs.submit.JobRequest`
    checks them together, against the kind). Strict, as every request body (`RequestModel`):
    a wrongly typed field is a 422 naming it, never a job queued on a guess ("1" read as
    policy 1, `true` as seed 1); an integer is still a float."""

    kind: Literal["train", "eval", "experiment", "improve"] = "train"
    algo: Literal["gail", "ppo", "bc", "td3"] | None = None
    task: Literal["base", "full"] | None = None
    dataset_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    """A dataset version id: the demonstrations of GAIL and BC; for kind improve, the
    corrected rollouts."""
    total_timesteps: int | None = Field(default=None, ge=1, le=100_000_000)
    seed: int = Field(default=0, ge=0, le=MAX_ID)
    preset: Literal["quick", "paper"] | None = None
    """quick: 200k steps; paper: 1M steps (the paper runs three seeds). GAIL frames every shot at
    both in both tasks (docs/results.md)."""
    config: dict[str, Any] = Field(default_factory=dict)
    """The kind's config, at most 64 KiB of JSON. train: any other field of
    app.jobs.train.TrainConfig (nested ones as objects); eval: `eval`, `dynamics`,
    `operator`, `shot` (app.jobs.evaluate.EvalJobConfig); experiment: the fields of
    app.jobs.experiment.ExperimentConfig; improve: `method` ("bc" or "gail"),
    `base_dataset_version_id`, `bc`, `gail_timesteps`, `eval`, `torch_threads`
    (app.jobs.improve.ImproveConfig)."""
    policy_id: int | None = Field(default=None, ge=1, le=MAX_ID)
    """For kind eval: the policy to evaluate (none: the scripted expert of `task`); for kind
    improve: the policy the person corrected."""

    @field_validator("config")
    @classmethod
    def _small(cls, config: dict[str, Any]) -> dict[str, Any]:
        size = len(json.dumps(config, default=str).encode("utf-8"))
        if size > CONFIG_MAX_BYTES:
            raise ValueError(f"the config is {size} bytes of JSON; at most {CONFIG_MAX_BYTES}")
        return config


# -- the errors of a request's checks, located from the request's root --------------------


def request_error(loc: tuple[str | int, ...], message: str, kind: str = "job_request") -> InitErrorDetails:
    """A validation error at `loc` (`("config", "method")`) that says `message`."""
    return InitErrorDetails(type=PydanticCustomError(kind, message), loc=loc, input=None)


def with_loc(item: Any, loc: tuple[str | int, ...]) -> InitErrorDetails:
    """A pydantic error as the details of a new one at `loc` (its message kept as it was)."""
    return InitErrorDetails(type=PydanticCustomError(item["type"], item["msg"]), loc=loc, input=item["input"])


def located(error: ValidationError | None, prefix: tuple[str | int, ...]) -> list[InitErrorDetails]:
    """The errors of a part of the request (its `config`), located from the request's root."""
    if error is None:
        return []
    return [with_loc(item, (*prefix, *item["loc"])) for item in error.errors()]
