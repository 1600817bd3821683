"""Strict JSON: what a request body may hold before any route sees it.

Python's `json.loads` accepts what JSON does not (`NaN`, `Infinity`, `-Infinity`), turns
`1e309` into `inf`, and builds integers of any size; pydantic then passes non-finite
floats on (unless a field says otherwise) and no database column holds a 100-digit
integer, a NUL character (PostgreSQL refuses it in text) or a lone UTF-16 surrogate
(no UTF-8 encoder takes it). `refusals(body)` parses a body and names every such value
by its path, so that the request is refused (422) before it reaches a route, whatever
the route's model says.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
"""The widest integer a database column holds (BIGINT); nothing in the studio needs more."""
MAX_REFUSALS = 20
"""At most this many bad values are named in one answer."""
_SUSPECT_STRING = re.compile(rb"\\u(?:0000|[dD][89abAB]|[dD][c-fC-F])")
"""The escapes of a NUL or a surrogate: only a body holding one needs its strings walked."""


@dataclass(frozen=True)
class Refusal:
    """A value the body must not hold, in FastAPI's validation error terms."""

    loc: tuple[str | int, ...]
    """Where it is, from the body's root (a key or a list index per level)."""
    type: str
    msg: str
    input: str
    """What was sent, described in JSON-safe words (the value itself may not be JSON)."""

    def as_error(self) -> dict[str, Any]:
        return {"type": self.type, "loc": ["body", *self.loc], "msg": self.msg, "input": self.input}


class NotJSONError(ValueError):
    """Not JSON at all (a syntax error): the route's own parser answers that."""


@dataclass(frozen=True)
class _Refused:
    """What the parser hooks put in place of a value JSON or the studio cannot hold."""

    type: str
    msg: str
    text: str


def _constant(text: str) -> _Refused:
    return _Refused("finite_number", "Input should be a finite number (JSON has no NaN or Infinity)", text)


def _float(text: str) -> float | _Refused:
    value = float(text)
    if math.isinf(value):
        return _Refused("finite_number", "Input should be a finite number (beyond a 64-bit float)", text)
    return value


def _int(text: str) -> int | _Refused:
    digits = len(text) - text.startswith("-")
    if digits <= 18:  # the common case, always in range
        return int(text)
    value = int(text) if digits <= 20 else None  # int() of thousands of digits is slow, then refused
    if value is None or not INT64_MIN <= value <= INT64_MAX:
        shown = text if digits <= 40 else f"an integer of {digits} digits"
        return _Refused("int_too_big", "Input should be an integer that fits in 64 bits", shown)
    return value


def _string_problem(text: str) -> str | None:
    if text.isascii():
        if "\x00" in text:
            return "Input should not contain a NUL character (\\u0000)"
        return None
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return "Input should be valid Unicode (it holds a lone UTF-16 surrogate)"
    return "Input should not contain a NUL character (\\u0000)" if "\x00" in text else None


def _describe_string(text: str) -> str:
    shown = text.replace("\x00", "\\u0000").encode("utf-8", "backslashreplace").decode("utf-8")
    return shown if len(shown) <= 64 else f"a string of {len(text)} characters"


def refusals(body: bytes) -> list[Refusal]:
    """The values of the JSON document `body` that must be refused, with their paths.

    Raises NotJSONError when `body` is no JSON document at all (including bytes that are
    not UTF-8 and nesting too deep to parse).
    """
    refused: list[_Refused] = []  # what the hooks put in the document, if anything

    def noted(value: Any) -> Any:
        if isinstance(value, _Refused):
            refused.append(value)
        return value

    def constant(text: str) -> Any:
        return noted(_constant(text))

    def number(text: str) -> Any:
        return noted(_float(text))

    def integer(text: str) -> Any:
        return noted(_int(text))

    try:
        document = json.loads(body, parse_constant=constant, parse_float=number, parse_int=integer)
    except RecursionError as error:
        raise NotJSONError("the JSON is nested too deeply") from error
    except UnicodeDecodeError as error:
        raise NotJSONError("the body is not UTF-8 text") from error
    except json.JSONDecodeError as error:
        raise NotJSONError(str(error)) from error
    if not refused and not _SUSPECT_STRING.search(body):
        return []
    return _walk(document)


def _walk(document: Any) -> list[Refusal]:
    """Every refused value of a parsed document, depth first (iterative: no recursion limit)."""
    result: list[Refusal] = []
    pending: list[tuple[Any, tuple[str | int, ...]]] = [(document, ())]
    while pending and len(result) < MAX_REFUSALS:
        value, path = pending.pop()
        if isinstance(value, _Refused):
            result.append(Refusal(path, value.type, value.msg, value.text))
        elif isinstance(value, str):
            problem = _string_problem(value)
            if problem:
                result.append(Refusal(path, "string_unsupported", problem, _describe_string(value)))
        elif isinstance(value, dict):
            for key, item in reversed(value.items()):
                problem = _string_problem(key)
                if problem:  # named by a description: the key itself cannot be answered
                    key = _describe_string(key)
                    result.append(Refusal((*path, key), "string_unsupported", problem, "an object key"))
                pending.append((item, (*path, key)))
        elif isinstance(value, list):
            pending.extend((item, (*path, index)) for index, item in reversed(list(enumerate(value))))
    return result
