"""Eval jobs: a registered policy, or the scripted expert of a task, evaluated on the
evaluation's episodes (worker.jobs runs it).

The kind's whole contract, in the order a request meets it: its config
(`EvalJobConfig`: the request's `config`), its validation (`request_errors`, strict as
every job config's) and its submission (`prepare`: the policy looked up in the registry,
or the expert's shot checked against the task; `app.jobs.submit` queues it).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError
from pydantic_core import InitErrorDetails

from app.jobs.fields import Shot
from app.jobs.request import JobRequestBody, located
from app.jobs.scoring import EvalConfig
from app.library.errors import NotFoundError
from app.library.policies import PolicyNotFoundError

if TYPE_CHECKING:
    from app.studio import Studio


def _operator(name: str) -> str:
    from robot.expert import OPERATORS  # here: robot pulls gymnasium in

    if name not in OPERATORS:
        raise ValueError(f"{name[:64]!r} is not one of {', '.join(OPERATORS)}")
    return name


class EvalJobConfig(BaseModel):
    """An evaluation job's `config`."""

    model_config = ConfigDict(extra="forbid")  # and validated strictly (`_parse`): "8" is no integer

    eval: EvalConfig = Field(default_factory=EvalConfig)
    dynamics: Literal["kinematic", "bullet"] = "kinematic"
    operator: Annotated[str, Field(max_length=32), AfterValidator(_operator)] = "steady"
    """The scripted expert's operator model (when no policy is evaluated)."""
    shot: Shot = "dolly_in"
    """The shot the scripted expert performs (when no policy is evaluated; a policy is
    evaluated on its own shot)."""


def _parse(request: JobRequestBody) -> EvalJobConfig:
    return EvalJobConfig.model_validate_json(json.dumps(request.config), strict=True)


def request_errors(request: JobRequestBody) -> list[InitErrorDetails]:
    """The validation errors of an eval request's `config`, located from the request's root."""
    try:
        _parse(request)
    except ValidationError as error:
        return located(error, ("config",))
    return []


def prepare(studio: Studio, request: JobRequestBody) -> dict[str, Any]:
    """The config the job stores: the policy's id and task (NotFoundError, 404, for an
    unknown policy), or the scripted expert's task, operator and shot (ValueError, 422,
    for a shot the task cannot film, or neither a policy nor a task)."""
    settings = _parse(request)
    config: dict[str, Any] = {"eval": asdict(settings.eval), "dynamics": settings.dynamics}
    if request.policy_id is not None:
        try:
            policy = studio.policies.get(request.policy_id)
        except PolicyNotFoundError as error:
            raise NotFoundError(str(error)) from None
        config.update(policy_id=policy.id, task=policy.task)
    elif request.task is not None:
        from robot.shots import get_shot

        get_shot(settings.shot).validate_task(request.task)  # ValueError: 422
        config.update(task=request.task, expert=True, operator=settings.operator, shot=settings.shot)
    else:
        raise ValueError("an eval job needs a policy_id, or a task to evaluate the scripted expert on")
    return config
