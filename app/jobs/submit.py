"""Submitting jobs: what `POST /api/jobs` and `dolly train` accept, checked before queuing.

The common step of every kind. `JobRequest` is the request (`app.jobs.request`) checked
against its kind: each kind's module holds its config, its validation and its submission
(`app.jobs.train`, `.evaluate`, `.experiment`, `.improve`), so that a reader follows one
file. A request that exists is one whose fields and `config` fit its kind (a bad field is
a validation error naming it, `("config", "ppo", "learning_rate")`, before anything
else runs). `submit_job` then has the kind check what only the library knows (a dataset
version that exists and holds demos of the task, a known policy, an improve job's parent
and corrections) and queues the config the kind made. The server only queues; a worker
runs the job.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError, model_validator
from pydantic_core import InitErrorDetails

from app.jobs import evaluate, experiment, improve, train
from app.jobs.queue import JobQueue
from app.jobs.request import JobRequestBody
from app.models import Job, JobKind
from app.studio import Studio


@dataclass(frozen=True)
class Kind:
    """A job kind's two steps, from its module."""

    request_errors: Callable[[JobRequestBody], list[InitErrorDetails]]
    """The request's validation errors, located from its root (none: it fits the kind)."""
    prepare: Callable[[Studio, JobRequestBody], dict[str, Any]]
    """The config the job stores, once checked against the library (NotFoundError: 404,
    ConflictError: 409, ValueError: 422)."""


KINDS: dict[JobKind, Kind] = {
    JobKind.train: Kind(train.request_errors, train.prepare),
    JobKind.eval: Kind(evaluate.request_errors, evaluate.prepare),
    JobKind.experiment: Kind(experiment.request_errors, experiment.prepare),
    JobKind.improve: Kind(improve.request_errors, improve.prepare),
}


class JobRequest(JobRequestBody):
    """A job request whose fields and config fit its kind."""

    @model_validator(mode="after")
    def _config_fits_its_kind(self) -> JobRequest:
        errors = KINDS[JobKind(self.kind)].request_errors(self)
        if errors:
            raise ValidationError.from_exception_data(type(self).__name__, errors)
        return self


def submit_job(studio: Studio, request: JobRequest) -> Job:
    """Check `request` against the library and queue it (nothing is queued if a check fails)."""
    kind = JobKind(request.kind)
    config = KINDS[kind].prepare(studio, request)
    return JobQueue(studio.db).submit(kind, config)
