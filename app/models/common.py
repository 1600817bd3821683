"""What the tables and the API share: UTC times, row ids, the lengths of text fields, and
the strict base of request bodies."""

from datetime import UTC, datetime
from typing import Annotated

from annotated_types import Ge, Le
from pydantic import BaseModel, ConfigDict, Strict

TAG_MAX_LENGTH = 64
TAGS_PER_DEMO_MAX = 50
"""Tags one demo may carry (the capture page's limit too); bulk requests add or remove at most as many."""
NOTES_MAX_LENGTH = 10_000
MAX_ROW_ID = 2**31 - 1
"""The largest id a row can have (PostgreSQL's INTEGER): a bigger one names nothing."""
RowId = Annotated[int, Ge(1), Le(MAX_ROW_ID)]


def utc_now() -> datetime:
    return datetime.now(UTC)


class RequestModel(BaseModel):
    """The base of every model a request's JSON body is read into (the API's bodies and
    their nested parts): validated strictly, and no field it does not name.

    FastAPI validates a body in pydantic's Python mode, whose lax reading takes `"4"` and
    `true` for the integer 4 and 1, `0` for false and `["1"]` for a list of ids. Strict
    mode takes a number only for a number (an integer for a float too: JSON has one number
    type), a boolean only for a boolean, a string only for a string. What JSON can only
    write as text, an enum member or a time, is read from its text all the same: mark such
    a field's type `TextInJson` (`Annotated[RobotBackend, TextInJson]`; `IsoDatetime` is
    marked already). A test checks that every body model is one of these and that its
    enum and time fields take their JSON text.
    """

    model_config = ConfigDict(strict=True, extra="forbid")


TextInJson = Strict(False)
"""Marks a field of a `RequestModel` whose JSON form is text (an enum, a time): read from it."""
