"""The jobs' tables (jobs, their metrics and logs) and the registry of the policies they train."""

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, Column
from sqlmodel import Field, SQLModel

from app.models.common import utc_now
from app.models.library import DEFAULT_SHOT, SHOT_MAX_LENGTH


class JobKind(StrEnum):
    train = "train"
    eval = "eval"
    experiment = "experiment"
    improve = "improve"
    """Learn from a person's corrections of a policy (HG-DAgger): trains and registers a
    policy as a train job does, with the parent in its lineage (`app.jobs.improve.ImproveConfig`)."""


class JobStatus(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


FINISHED_STATUSES = (JobStatus.succeeded.value, JobStatus.failed.value, JobStatus.cancelled.value)


class JobPhaseName(StrEnum):
    """The phases of a job, in the order a train job goes through them."""

    loading_demos = "loading_demos"
    """Reading the dataset version's demonstrations (GAIL, BC)."""
    warm_start = "warm_start"
    """GAIL's BC warm start, and the evaluation of it alone (the ablation)."""
    training = "training"
    """The learner's steps: the job's `progress` and `timesteps_done` count them."""
    choosing = "choosing"
    """Scoring the last policy and keeping the best one the run passed through."""
    exporting = "exporting"
    """Saving the model, exporting it to ONNX and checking the export against it."""
    evaluating = "evaluating"
    """The evaluation episodes (a train job's, or an eval job's whole work)."""


class JobPhase(SQLModel):
    """What a running job is doing now, and how far along that is: stored as JSON in
    `Job.phase`, written by the worker (`worker.context.JobContext.phase`)."""

    name: JobPhaseName
    done: int
    """Of `total`, in `unit`s (episodes evaluated, demos loaded)."""
    total: int | None
    """None: the phase is not counted (training is, by the job's own progress)."""
    unit: str
    started_at: datetime
    """When the phase began (an ETA of the phase extrapolates from it)."""


class Job(SQLModel, table=True):
    """A unit of work for a worker: train a policy, evaluate one, or run an experiment."""

    __tablename__ = "jobs"

    id: int | None = Field(default=None, primary_key=True)
    kind: str = Field(index=True, max_length=16)
    config: dict[str, Any] = Field(sa_column=Column(JSON, nullable=False))
    """The job's frozen config (its kind's, as `app.jobs.train`), as JSON: enough to run it again."""
    status: str = Field(default=JobStatus.queued.value, index=True, max_length=16)
    progress: float = 0.0
    """0 to 1."""
    timesteps_done: int = 0
    created_at: datetime = Field(default_factory=utc_now, index=True)
    started_at: datetime | None = None
    finished_at: datetime | None = None
    heartbeat_at: datetime | None = None
    worker_id: str | None = Field(default=None, max_length=255)
    attempts: int = 0
    """How many times a worker started it (more than 1: it was resumed after a worker died)."""
    cancel_requested: bool = False
    error: str | None = Field(default=None, max_length=20_000)
    """Why it failed, in one sentence (`app.jobs.queue.failure_sentence`); the traceback is in
    its log, at debug level."""
    artifacts: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    policy_id: int | None = Field(default=None, index=True)
    phase: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON, nullable=True))
    """The phase it is in, or was in when it ended: a `JobPhase` as JSON; None before a
    worker starts it (and for jobs from before phases)."""


class JobMetric(SQLModel, table=True):
    """One point of a job's learning curves (one row per report, every few thousand steps)."""

    __tablename__ = "job_metrics"

    id: int | None = Field(default=None, primary_key=True)
    job_id: int = Field(foreign_key="jobs.id", index=True, ondelete="CASCADE")
    timesteps: int
    values: dict[str, float] = Field(sa_column=Column(JSON, nullable=False))
    created_at: datetime = Field(default_factory=utc_now)


class JobLog(SQLModel, table=True):
    __tablename__ = "job_logs"

    id: int | None = Field(default=None, primary_key=True)
    job_id: int = Field(foreign_key="jobs.id", index=True, ondelete="CASCADE")
    created_at: datetime = Field(default_factory=utc_now)
    level: str = Field(default="info", max_length=16)
    message: str = Field(max_length=20_000)


class Policy(SQLModel, table=True):
    """A trained policy with its evaluation and artifacts (SB3 zip, ONNX, contract)."""

    __tablename__ = "policies"

    id: int | None = Field(default=None, primary_key=True)
    algo: str = Field(index=True, max_length=16)
    task: str = Field(index=True, max_length=8)
    shot: str = Field(default=DEFAULT_SHOT, index=True, max_length=SHOT_MAX_LENGTH)
    """The move the policy performs (`ShotName`): a rollout of it runs this shot."""
    dataset_version_id: int | None = Field(default=None, index=True)
    job_id: int | None = Field(default=None, index=True)
    seed: int = 0
    total_timesteps: int = 0
    metrics: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    """The evaluation of DESIGN.md ("Evaluation"): per start group and overall."""
    artifacts: dict[str, Any] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    """File names (relative to the policy's folder) and their sha256s."""
    created_at: datetime = Field(default_factory=utc_now, index=True)
    parent_policy_id: int | None = Field(default=None, index=True)
    """The policy this one improves on (an improve job's), or None for one trained from
    scratch. No foreign key: deleting the parent leaves its children's record of it."""
    lineage: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON, nullable=True))
    """How an improved policy was made (`PolicyLineage`): its parent, the dataset versions
    it learned from (the base ones, then the corrections), the method and the steps each
    gave; None for a policy trained from scratch."""


class PolicyLineage(SQLModel):
    """`Policy.lineage`: what an improve job (one round of HG-DAgger) learned from."""

    parent_policy_id: int
    dataset_version_ids: list[int]
    """The base dataset versions (the parent's own demos), then last the corrected
    rollouts' version."""
    method: str
    """"bc" (from scratch on the aggregate) or "gail" (the parent's network trained on)."""
    corrected_steps: int
    """Transitions from the corrections' version: the steps the person drove in each
    corrected rollout, and every step of a demo there without intervention flags."""
    base_steps: int
    """Transitions from the base versions' demos (those not in the corrections' version)."""
