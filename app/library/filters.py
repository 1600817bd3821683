"""The demo filter: one definition for `GET /api/demos`, dataset filters and the CLI."""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Annotated, Any

from pydantic import Field, field_validator, model_validator
from sqlalchemy import ColumnElement, and_, func, or_, select, true
from sqlmodel import col

from app.models import MAX_ROW_ID, Demo, DemoTagLink, IsoDatetime, RequestModel, ShotName, Tag, TextInJson

SORT_FIELDS = (
    "created_at",
    "id",
    "rating",
    "length",
    "duration_s",
    "final_area_error",
    "final_x_error",
    "final_y_error",
    "path_length_m",
    "jerk",
    "intervention_share",
)
"""Sortable fields; prefix with '-' for descending (`-created_at` is the default)."""


class TagMode(StrEnum):
    any = "any"
    all = "all"


class DemoFilter(RequestModel):
    """Which demos: every field narrows the selection; None means 'any'. Strict, as a
    body's part (a dataset's filter); `GET /api/demos` reads it from the query laxly."""

    task: str | None = Field(default=None, pattern="^(base|full)$")
    shot: Annotated[ShotName, TextInJson] | None = Field(
        default=None, description="the move: dolly_in, dolly_out, truck_left, ..."
    )
    tag: list[str] = Field(default_factory=list, description="repeatable")
    tag_mode: Annotated[TagMode, TextInJson] = TagMode.any
    start: str | None = None
    operator: str | None = None
    rating_min: int | None = Field(default=None, ge=1, le=5)
    rating_max: int | None = Field(default=None, ge=1, le=5)
    success: bool | None = None
    outlier: bool | None = None
    excluded: bool | None = None
    status: str | None = Field(default=None, pattern="^(recording|incomplete|saved)$")
    source: str | None = None
    created_after: IsoDatetime | None = Field(default=None, description="an ISO 8601 date or date and time")
    created_before: IsoDatetime | None = Field(default=None, description="an ISO 8601 date or date and time")
    corrected: bool | None = Field(
        default=None,
        description="true: policy rollouts the person took over at least once; false: every other demo",
    )
    policy_id: int | None = Field(default=None, ge=1, le=MAX_ROW_ID, description="rollouts of this policy")
    q: str | None = Field(default=None, max_length=200, description="text in the notes")
    trash: bool = Field(default=False, description="list the trash instead of the library")

    @field_validator("created_after", "created_before")
    @classmethod
    def _as_utc(cls, value: datetime | None) -> datetime | None:
        """Times without a zone are taken as UTC, the zone everything is stored in."""
        if value is not None and value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value

    @model_validator(mode="after")
    def _ranges(self) -> DemoFilter:
        if self.rating_min and self.rating_max and self.rating_min > self.rating_max:
            raise ValueError("rating_min must not exceed rating_max")
        if self.created_after and self.created_before and self.created_after > self.created_before:
            raise ValueError("created_after must not be later than created_before")
        return self

    def conditions(self) -> list[ColumnElement[bool]]:
        """SQL conditions on `Demo` for this filter."""
        where: list[ColumnElement[bool]] = [
            col(Demo.deleted_at).is_not(None) if self.trash else col(Demo.deleted_at).is_(None)
        ]
        equal: dict[str, Any] = {
            "task": self.task,
            "shot": None if self.shot is None else self.shot.value,
            "start": self.start,
            "operator": self.operator,
            "success": self.success,
            "outlier": self.outlier,
            "excluded": self.excluded,
            "status": self.status,
            "source": self.source,
            "policy_id": self.policy_id,
        }
        for name, value in equal.items():
            if value is not None:
                where.append(getattr(Demo, name) == value)
        if self.corrected is not None:
            share = col(Demo.intervention_share)
            where.append(share > 0 if self.corrected else or_(share.is_(None), share == 0))
        if self.rating_min is not None:
            where.append(col(Demo.rating) >= self.rating_min)
        if self.rating_max is not None:
            where.append(col(Demo.rating) <= self.rating_max)
        if self.created_after is not None:
            where.append(col(Demo.created_at) >= self.created_after)
        if self.created_before is not None:
            where.append(col(Demo.created_at) <= self.created_before)
        if self.q:
            where.append(func.lower(col(Demo.notes)).contains(self.q.lower(), autoescape=True))
        if self.tag:
            tagged = (
                select(col(DemoTagLink.demo_id))
                .join(Tag, col(Tag.id) == col(DemoTagLink.tag_id))
                .where(col(Tag.name).in_(self.tag))
                .group_by(col(DemoTagLink.demo_id))
            )
            if self.tag_mode == TagMode.all:
                tagged = tagged.having(func.count(func.distinct(col(Tag.name))) == len(set(self.tag)))
            where.append(col(Demo.id).in_(tagged))
        return where


def order_by(sort: str) -> list[Any]:
    """ORDER BY clauses for a sort spec like `-created_at`; ties broken by id."""
    descending = sort.startswith("-")
    name = sort.lstrip("-")
    if name not in SORT_FIELDS:
        raise ValueError(f"cannot sort by {name!r}; choose one of {', '.join(SORT_FIELDS)}")
    column = col(getattr(Demo, name))
    primary = column.desc().nulls_last() if descending else column.asc().nulls_last()
    tie = col(Demo.id).desc() if descending else col(Demo.id).asc()
    return [primary, tie] if name != "id" else [primary]


def combine(conditions: list[ColumnElement[bool]]) -> ColumnElement[bool]:
    return and_(true(), *conditions)
