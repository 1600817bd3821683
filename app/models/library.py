"""The library's tables: demos, their tags, datasets and their frozen versions."""

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, Column, UniqueConstraint
from sqlmodel import Field, Relationship, SQLModel

from app.models.common import NOTES_MAX_LENGTH, TAG_MAX_LENGTH, utc_now


class DemoStatus(StrEnum):
    recording = "recording"
    """Being recorded now; flushed to its partial file every second."""
    incomplete = "incomplete"
    """Its recorder died mid-take; the partial recording can be kept or discarded."""
    saved = "saved"


class DemoSource(StrEnum):
    teleop = "teleop"
    synthetic = "synthetic"
    imported = "imported"


class ShotName(StrEnum):
    """The shots a demo or a policy performs: `robot.shots.SHOT_NAMES`, as the API's enum
    (a test checks the two agree). Trucks and the arc need Full control (`robot.shots.SHOTS`)."""

    dolly_in = "dolly_in"
    dolly_out = "dolly_out"
    truck_left = "truck_left"
    truck_right = "truck_right"
    arc = "arc"
    follow = "follow"


DEFAULT_SHOT = ShotName.dolly_in.value
"""The shot of every demo and policy from before shots (and of imports that name none)."""
SHOT_MAX_LENGTH = 16


class DemoTagLink(SQLModel, table=True):
    __tablename__ = "demo_tags"

    demo_id: int = Field(foreign_key="demos.id", primary_key=True, ondelete="CASCADE")
    tag_id: int = Field(foreign_key="tags.id", primary_key=True, ondelete="CASCADE", index=True)


class Tag(SQLModel, table=True):
    __tablename__ = "tags"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=TAG_MAX_LENGTH, unique=True, index=True)
    demos: list["Demo"] = Relationship(back_populates="tags", link_model=DemoTagLink)


class DemoQuality(SQLModel):
    """What the studio computes from a demo's file when it is saved (`app.library.quality`):
    quality metrics, and a policy rollout's intervention share and policy."""

    length: int = 0
    """Control steps (actions)."""
    duration_s: float = 0.0
    success: bool = False
    final_area_error: float | None = None
    final_x_error: float | None = None
    final_y_error: float | None = None
    path_length_m: float = 0.0
    jerk: float = 0.0
    """Mean squared jerk of the normalised actions, averaged over action fields (1/s^3)^2."""
    jerk_per_action: dict[str, float] = Field(default_factory=dict, sa_column=Column(JSON, nullable=False))
    outlier: bool = Field(default=False, index=True)
    outlier_reasons: list[str] = Field(default_factory=list, sa_column=Column(JSON, nullable=False))
    intervention_share: float | None = Field(default=None, index=True)
    """A policy rollout: the share of its steps the person drove (took over); None for a take."""
    policy_id: int | None = Field(default=None, index=True)
    """A policy rollout: the policy that drove it (from the file's meta)."""


class DemoCuration(SQLModel):
    """What a user edits."""

    rating: int | None = Field(default=None, ge=1, le=5, index=True)
    notes: str = Field(default="", max_length=NOTES_MAX_LENGTH)
    excluded: bool = Field(default=False, index=True)
    operator: str = Field(default="", max_length=TAG_MAX_LENGTH, index=True)


class Demo(DemoQuality, DemoCuration, table=True):
    __tablename__ = "demos"

    id: int | None = Field(default=None, primary_key=True)
    task: str = Field(index=True, max_length=8)
    shot: str = Field(default=DEFAULT_SHOT, index=True, max_length=SHOT_MAX_LENGTH)
    """The move the take performs (`ShotName`); a shot's targets are what its quality is measured against."""
    start: str = Field(default="random", index=True, max_length=16)
    source: str = Field(default=DemoSource.teleop.value, max_length=16)
    status: str = Field(default=DemoStatus.recording.value, index=True, max_length=16)
    created_at: datetime = Field(default_factory=utc_now, index=True)
    updated_at: datetime = Field(default_factory=utc_now)
    deleted_at: datetime | None = Field(default=None, index=True)
    """Set while the demo is in the trash."""
    file_path: str = Field(default="", max_length=255)
    """Relative to the data folder."""
    sha256: str = Field(default="", max_length=64)
    size_bytes: int = 0
    recorder_pid: int | None = None
    recorder_host: str | None = Field(default=None, max_length=255)
    tags: list[Tag] = Relationship(back_populates="demos", link_model=DemoTagLink)


class Dataset(SQLModel, table=True):
    __tablename__ = "datasets"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=128, unique=True, index=True)
    description: str = Field(default="", max_length=NOTES_MAX_LENGTH)
    created_at: datetime = Field(default_factory=utc_now)
    versions: list["DatasetVersion"] = Relationship(
        back_populates="dataset", sa_relationship_kwargs={"order_by": "DatasetVersion.number"}
    )


class DatasetVersion(SQLModel, table=True):
    """An immutable, frozen selection of demos. Rows are only ever inserted."""

    __tablename__ = "dataset_versions"
    __table_args__ = (UniqueConstraint("dataset_id", "number"),)

    id: int | None = Field(default=None, primary_key=True)
    dataset_id: int = Field(foreign_key="datasets.id", index=True, ondelete="CASCADE")
    number: int
    """1 for the first version of a dataset, then 2, 3, ..."""
    demo_ids: list[int] = Field(sa_column=Column(JSON, nullable=False))
    content_hash: str = Field(max_length=64)
    """sha256 over the demo ids and their files' sha256s: equal hashes, equal data."""
    filter: dict[str, Any] | None = Field(default=None, sa_column=Column(JSON, nullable=True))
    """The filter the selection came from, if it came from one."""
    note: str = Field(default="", max_length=NOTES_MAX_LENGTH)
    created_at: datetime = Field(default_factory=utc_now)
    dataset: Dataset = Relationship(back_populates="versions")
