"""The API's request and answer models of the library (demos, bulk changes, datasets)."""

import re
from datetime import datetime
from typing import Annotated, Any

from pydantic import BeforeValidator, Field, StringConstraints, field_validator
from pydantic_core import PydanticCustomError
from sqlmodel import SQLModel

from app.models.common import NOTES_MAX_LENGTH, TAG_MAX_LENGTH, TAGS_PER_DEMO_MAX, RequestModel, RowId, TextInJson
from app.models.library import DemoCuration, DemoQuality, ShotName


class OutlierPeers(SQLModel):
    """What a demo's outlier verdict compared it with (`app.library.outliers`): the saved demos, not
    in the trash, of its task, shot and source, and of its operator when operators are compared
    apart (`DOLLY_OUTLIERS_BY_OPERATOR`)."""

    task: str
    shot: ShotName = ShotName.dolly_in
    source: str
    """`teleop` (a person's takes), `synthetic` (the scripted expert's) or `imported`."""
    operator: str | None = None
    """Set only when takes are compared with the same operator's alone."""
    count: int
    """Demos in the group, this one included."""
    needed: int
    """Demos a group needs before any of them is flagged: with fewer, nothing is."""


class DemoPublic(DemoQuality, DemoCuration):
    id: int
    task: str
    shot: ShotName
    start: str
    source: str
    status: str
    created_at: datetime
    updated_at: datetime
    deleted_at: datetime | None
    sha256: str
    size_bytes: int
    tags: list[str]
    outlier_peers: OutlierPeers | None = None
    """The demos the outlier verdict compared this one with; None for a demo not judged (not
    saved, or in the trash)."""


class DemoList(SQLModel):
    items: list[DemoPublic]
    total: int


TagName = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=TAG_MAX_LENGTH)]
"""A tag: 1 to 64 characters once the spaces around it are stripped (the spec says so too)."""


def _unique_tags(tags: list[str] | None) -> list[str] | None:
    """Each tag once, in the order first given."""
    return None if tags is None else list(dict.fromkeys(tags))


_NUMBER = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*")


def _not_a_number(value: Any) -> Any:
    """pydantic reads a number, or a string of one, as a Unix time (`0.5` is 1970-01-01T00:00:00.5):
    a client that sent one meant something else."""
    if isinstance(value, bool | int | float) or (isinstance(value, str) and _NUMBER.fullmatch(value)):
        raise PydanticCustomError(
            "datetime_from_number",
            "Input should be an ISO 8601 date or date and time (2024-05-01 or 2024-05-01T12:00:00Z), not a number",
        )
    return value


IsoDatetime = Annotated[datetime, TextInJson, BeforeValidator(_not_a_number)]
"""A time given as ISO 8601 text (a date, or a date and time); a number is refused, not read as Unix time."""


def _absent_leaves_it(schema: dict[str, Any]) -> None:
    schema.pop("default", None)  # not null: a field left out is left as it is


def patch_field(**constraints: Any) -> Any:
    """A field of a PATCH body: left out, the value stays as it is. Its default (None) is
    never validated, but a null sent is, so a field whose type is not nullable refuses it
    (422) instead of writing NULL into a NOT NULL column."""
    return Field(default=None, json_schema_extra=_absent_leaves_it, **constraints)


class DemoUpdate(RequestModel):
    """PATCH /api/demos/{id}: only the fields given change. Only `rating` may be null (no rating)."""

    tags: list[TagName] = patch_field(max_length=TAGS_PER_DEMO_MAX)
    """The whole new list (at most 50, each 1 to 64 characters)."""
    rating: int | None = patch_field(ge=1, le=5)
    notes: str = patch_field(max_length=NOTES_MAX_LENGTH)
    excluded: bool = patch_field()
    operator: str = patch_field(max_length=TAG_MAX_LENGTH)

    _tags = field_validator("tags")(_unique_tags)


class BulkTagRequest(RequestModel):
    """Remove `remove`, then add `add`; a demo may end with at most 50 tags (409 otherwise)."""

    ids: list[RowId] = Field(min_length=1, max_length=10_000)
    add: list[TagName] = Field(default_factory=list, max_length=TAGS_PER_DEMO_MAX)
    remove: list[TagName] = Field(default_factory=list, max_length=TAGS_PER_DEMO_MAX)

    _add = field_validator("add", "remove")(_unique_tags)


class BulkExcludeRequest(RequestModel):
    ids: list[RowId] = Field(min_length=1, max_length=10_000)
    excluded: bool = True


class BulkResult(SQLModel):
    updated: int


class DatasetVersionPublic(SQLModel):
    id: int
    dataset_id: int
    number: int
    demo_ids: list[int]
    content_hash: str
    filter: dict[str, Any] | None
    note: str
    created_at: datetime


class DatasetPublic(SQLModel):
    id: int
    name: str
    description: str
    created_at: datetime
    version_id: int
    """The newest version."""
    version: int
    demo_count: int
    versions: int
    tasks: list[str]
    """The tasks of the newest version's demos (one, for a dataset to train on)."""
    shots: list[ShotName]
    """The shots of the newest version's demos: more than one when the dataset mixes shots."""


class DatasetList(SQLModel):
    items: list[DatasetPublic]
    total: int
