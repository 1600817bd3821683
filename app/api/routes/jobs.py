"""/api/jobs: queue training and evaluation jobs, follow them, cancel them.

The server only queues and reads: a `dolly worker` process claims and runs the jobs.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Query, status
from pydantic import BaseModel

from app.api.deps import StudioDep
from app.api.error_responses import conflict, not_found
from app.jobs.queue import JobConflictError, JobNotFoundError, JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.models import MAX_ROW_ID, Job, JobPhase

router = APIRouter(prefix="/jobs", tags=["jobs"])

JobId = Annotated[int, Path(ge=1, le=MAX_ROW_ID, description="a job's id")]
Offset = Annotated[int, Query(ge=0, le=MAX_ROW_ID)]


class JobPublic(BaseModel):
    id: int
    kind: str
    status: str
    progress: float
    timesteps_done: int
    config: dict[str, Any]
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    heartbeat_at: datetime | None
    worker_id: str | None
    attempts: int
    cancel_requested: bool
    error: str | None
    """Why the job failed, in one sentence; the traceback is in its log (at debug level)."""
    artifacts: dict[str, Any]
    policy_id: int | None
    phase: JobPhase | None = None
    """What the job is doing now (or was doing when it ended): loading demos, training,
    exporting, evaluating k of N episodes..."""


class JobList(BaseModel):
    items: list[JobPublic]
    total: int


class MetricPoint(BaseModel):
    timesteps: int
    values: dict[str, float]
    created_at: datetime


class JobMetrics(BaseModel):
    job_id: int
    points: list[MetricPoint]


class LogLine(BaseModel):
    id: int
    created_at: datetime
    level: str
    message: str


def _public(job: Job) -> JobPublic:
    return JobPublic.model_validate(job, from_attributes=True)


def _queue(studio: Any) -> JobQueue:
    return JobQueue(studio.db)


@router.post(
    "",
    response_model=JobPublic,
    status_code=status.HTTP_201_CREATED,
    responses=not_found("the dataset version or the policy does not exist.")
    | conflict("the dataset version holds demos of another task, or its demos changed since it was made."),
)
def create_job(studio: StudioDep, request: JobRequest) -> JobPublic:
    """Queue a job. A bad config (422, naming each bad field of `config` by its path), an
    unknown dataset version or policy (404) or a task the dataset's demos do not match
    (409) answers 4xx, and nothing is queued.

    `kind` "improve" learns from a person's corrections of policy `policy_id` (HG-DAgger):
    `dataset_version` is the corrected rollouts' version, `config` holds `method` ("bc" or
    "gail"), `base_dataset_version_id` (default: the parent's own demos) and the learner's
    settings (app.jobs.improve.ImproveConfig). A GAIL fine-tune of a policy that is not
    GAIL's or BC's, or a dataset version with no takeover in it (takes alone, or rollouts
    nobody took over), answer 422."""
    try:
        job = submit_job(studio, request)
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from error
    return _public(job)


@router.get("", response_model=JobList)
def list_jobs(
    studio: StudioDep,
    status_filter: Annotated[
        str | None, Query(alias="status", pattern="^(queued|running|succeeded|failed|cancelled)$")
    ] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Offset = 0,
) -> JobList:
    jobs, total = _queue(studio).page(status_filter, limit, offset)
    return JobList(items=[_public(j) for j in jobs], total=total)


@router.get("/{job_id}", response_model=JobPublic)
def get_job(studio: StudioDep, job_id: JobId) -> JobPublic:
    try:
        return _public(_queue(studio).get(job_id))
    except JobNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error


@router.get("/{job_id}/metrics", response_model=JobMetrics)
def get_metrics(studio: StudioDep, job_id: JobId) -> JobMetrics:
    """The learning curve: mean return, success rate, fps and (GAIL) discriminator loss and accuracy."""
    try:
        points = _queue(studio).metrics(job_id)
    except JobNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    return JobMetrics(job_id=job_id, points=[MetricPoint.model_validate(p, from_attributes=True) for p in points])


@router.get("/{job_id}/logs", response_model=list[LogLine])
def get_logs(studio: StudioDep, job_id: JobId, after: Offset = 0) -> list[LogLine]:
    """The job's log, oldest first; `after` returns only lines after that id (for following it)."""
    try:
        return [LogLine.model_validate(line, from_attributes=True) for line in _queue(studio).logs(job_id, after)]
    except JobNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error


@router.post("/{job_id}/cancel", response_model=JobPublic, responses=conflict("the job has finished already."))
def cancel_job(studio: StudioDep, job_id: JobId) -> JobPublic:
    """A queued job is cancelled at once; a running one stops at its worker's next check."""
    try:
        return _public(_queue(studio).cancel(job_id))
    except JobNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except JobConflictError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, str(error)) from error
