"""Path and query parameters written as their type, before any route reads them.

Parameters are text, and pydantic's lax mode (FastAPI's for parameters) reads `1.0`,
`1_000` and ` 1 ` as the integer 1 and `1_0` as the number 10. `parameter_errors` refuses
an integer parameter not written as one (digits, a minus first), a number not written as
a decimal number or not finite, an integer beyond 64 bits (no column holds it), and NUL
characters in any parameter. Booleans are pydantic's (`true`, `false`, `1`, `0`, `yes`,
`no`, ...: anything else is refused), and a time is an `app.models.IsoDatetime`, which
refuses a number rather than read it as a Unix time.
"""

from __future__ import annotations

import math
import re
import types
import typing
from collections.abc import Iterable, Iterator
from typing import Any

from fastapi.dependencies.models import Dependant
from pydantic import BaseModel

from app.api.strict_json import INT64_MAX, INT64_MIN

__all__ = ["parameter_errors", "parameter_kinds"]

MAX_ERRORS = 100
"""An answer lists at most this many errors."""


# -- path and query parameters -------------------------------------------------------------


def parameter_kinds(dependant: Dependant, where: str) -> tuple[frozenset[str], frozenset[str]]:
    """The names (as sent) of a route's `where` ("query" or "path") parameters that hold
    integers, and those that hold numbers (floats), its dependencies' included."""
    integers, numbers = set(), set()
    for name, annotation in _parameters(dependant, where):
        kind = _number_kind(annotation)
        if kind == "number":
            numbers.add(name)
        elif kind == "integer":
            integers.add(name)
    return frozenset(integers), frozenset(numbers)


def _parameters(dependant: Dependant, where: str) -> Iterator[tuple[str, Any]]:
    """(name as sent, annotation) of every parameter, those of a query model included."""
    pending = [dependant]
    while pending:
        current = pending.pop()
        pending.extend(current.dependencies)
        for field in current.query_params if where == "query" else current.path_params:
            annotation = field.field_info.annotation
            model = _unwrap_annotated(annotation)
            if isinstance(model, type) and issubclass(model, BaseModel):
                for name, info in model.model_fields.items():
                    yield info.alias or name, info.annotation
            else:
                yield field.alias, annotation


def _unwrap_annotated(annotation: Any) -> Any:
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _number_kind(annotation: Any) -> str | None:
    """ "integer" or "number" if `annotation` takes only that (or None, or a list of it), else None:
    a parameter that also takes text is left to pydantic."""
    kinds = _kinds(annotation) - {"none"}
    if kinds == {"integer"}:
        return "integer"
    if kinds and kinds <= {"integer", "number"}:
        return "number"
    return None


def _kinds(annotation: Any) -> set[str]:
    annotation = _unwrap_annotated(annotation)
    if annotation is type(None):
        return {"none"}
    if annotation is float:
        return {"number"}
    if annotation is int:
        return {"integer"}
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType, list, tuple, set, frozenset):
        return set().union(*(_kinds(arg) for arg in typing.get_args(annotation) if arg is not Ellipsis))
    return {"other"}


_INTEGER = re.compile(r"-?\d+")
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def parameter_errors(
    where: str, values: Iterable[tuple[str, str]], integers: frozenset[str], numbers: frozenset[str]
) -> list[dict[str, Any]]:
    """FastAPI's errors for the `where` ("query" or "path") parameters given as (name, text)."""
    errors: list[dict[str, Any]] = []

    def refuse(name: str, kind: str, msg: str, shown: str) -> None:
        errors.append({"type": kind, "loc": [where, name.replace("\x00", "\\u0000")], "msg": msg, "input": shown})

    for name, value in values:
        shown = value if len(value) <= 64 else f"a string of {len(value)} characters"
        if "\x00" in name or "\x00" in value:
            refuse(
                name, "string_unsupported", "Input should not contain a NUL character", shown.replace("\x00", "\\u0000")
            )
        elif name in integers and not _INTEGER.fullmatch(value):
            refuse(name, "int_parsing", "Input should be a valid integer, written as digits (a minus first)", shown)
        elif name in integers and (len(value.lstrip("-")) > 19 or not INT64_MIN <= int(value) <= INT64_MAX):
            shown = value if len(value) <= 40 else f"an integer of {len(value.lstrip('-'))} digits"
            refuse(name, "int_too_big", "Input should be an integer that fits in 64 bits", shown)
        elif name in numbers and not _NUMBER.fullmatch(value):
            refuse(name, "float_parsing", "Input should be a valid number, written as a decimal number", shown)
        elif name in numbers and not math.isfinite(float(value)):
            refuse(name, "finite_number", "Input should be a finite number", shown)
    return errors[:MAX_ERRORS]
