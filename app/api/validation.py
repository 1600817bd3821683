"""Input validation shared by every route: bad input answers 4xx before any route runs.

One ASGI middleware (`InputGate`) sees every HTTP request first (after the security
guard) and, from the route the request will reach:
- answers 404 (JSON) for an `/api/...` path no route serves, rather than letting the
  UI's static files answer it, and 405 with an `Allow` header that lists every method
  the path takes (Starlette lists only the first route's when several share a path);
- caps the body by what the route takes: `JSON_BODY_MAX_BYTES` of JSON, the upload limit
  (`DOLLY_MAX_UPLOAD_MB`, plus `FORM_OVERHEAD_BYTES`) for a form, `OTHER_BODY_MAX_BYTES`
  otherwise. A `Content-Length` over the cap is answered 413 at once; a chunked body is
  counted as it arrives and answered 413 the moment it passes the cap, before the form
  parser or the route sees more (nothing spools the rest to disk), and the connection is
  closed so that the client stops sending;
- parses a JSON body strictly (`app.api.strict_json`): NaN, Infinity, numbers beyond a
  float or 64 bits, NUL characters and lone surrogates answer 422 naming their path;
- refuses path and query parameters not written as their type (`app.api.parameters`): an
  integer as digits, a number as a finite decimal number, an integer within 64 bits, and
  no NUL characters in any.

Wrong types in a JSON body (`"4"` or `true` for a number, `0` for a boolean) are refused by
the route's own validation: every request body is a `app.models.RequestModel`, validated
strictly.

The 422 handler (`answer_invalid_input`) can always answer: a value that JSON cannot
hold (inf, nan, bytes, a lone surrogate) or that is too big to echo is replaced by a
description of it.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

from fastapi import FastAPI, Request, params
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute, RouteContext, iter_route_contexts
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import URL, Headers, QueryParams
from starlette.responses import JSONResponse, RedirectResponse
from starlette.routing import BaseRoute, Match, Mount
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.api.error_responses import document_error_responses
from app.api.parameters import parameter_errors, parameter_kinds
from app.api.strict_json import NotJSONError, refusals
from app.core.config import Settings

__all__ = ["InputGate", "answer_invalid_input", "document_error_responses", "install_input_validation"]

log = logging.getLogger("dolly.api")

KIB = 1024
MIB = 1024 * KIB
JSON_BODY_MAX_BYTES = 1 * MIB
"""The largest JSON body any route takes: a bulk request of 10,000 ids is about 80 KiB."""
FORM_OVERHEAD_BYTES = 1 * MIB
"""A form's body may exceed the upload limit by this much: its framing and other fields."""
OTHER_BODY_MAX_BYTES = 64 * KIB
"""Any other body (a route that takes none, or a type it does not read)."""
ECHO_MAX_BYTES = 1 * KIB
"""A 422 answer echoes a refused value up to this size as JSON; a bigger one is described."""
MAX_ERRORS = 100
"""A 422 answer lists at most this many errors (a body of 10,000 bad ids would list them all)."""


def install_input_validation(app: FastAPI, settings: Settings) -> None:
    """The middleware and the 422 handler that turn bad input into a 4xx before any route runs."""
    app.add_middleware(InputGate, routes_of=app, max_upload_bytes=settings.max_upload_bytes)
    app.add_exception_handler(RequestValidationError, answer_invalid_input)  # type: ignore[arg-type]


# -- what each route takes ---------------------------------------------------------------


class BodyKind(Enum):
    none = "none"
    json = "json"
    form = "form"


@dataclass(frozen=True)
class RouteInputs:
    body: BodyKind
    integer_query: frozenset[str]
    """Query parameters (their names as sent) that hold integers."""
    number_query: frozenset[str]
    """Query parameters that hold floats."""
    integer_path: frozenset[str]
    number_path: frozenset[str]


NO_INPUTS = RouteInputs(BodyKind.none, frozenset(), frozenset(), frozenset(), frozenset())


def route_inputs(route: RouteContext) -> RouteInputs:
    """What an API route (as included: its router's dependencies too) takes."""
    body_field = route.body_field
    if body_field is None:
        body = BodyKind.none
    elif isinstance(body_field.field_info, params.Form):  # params.File is a Form too
        body = BodyKind.form
    else:
        body = BodyKind.json
    integer_query, number_query = parameter_kinds(route.dependant, "query")
    integer_path, number_path = parameter_kinds(route.dependant, "path")
    return RouteInputs(body, integer_query, number_query, integer_path, number_path)


# -- the middleware ----------------------------------------------------------------------


@dataclass(frozen=True)
class _Entry:
    """One route as the gate matches it (FastAPI's included routes, flattened)."""

    matches: Callable[[Scope], tuple[Match, Scope]]
    methods: frozenset[str]
    static: bool
    inputs: RouteInputs


class InputGate:
    """See the module's docstring. Added innermost of the middleware, before the routes."""

    def __init__(self, app: ASGIApp, routes_of: FastAPI, max_upload_bytes: int) -> None:
        self.app = app
        self.routes_of = routes_of
        self.max_upload_bytes = max_upload_bytes
        self._entries: list[_Entry] = []
        self._entries_of: list[int] = []
        """The ids of the router's routes the table was built from."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        route, path_params, allowed = self._route(scope)
        if route is None and allowed:
            await _answer(scope, send, headers, 405, "Method Not Allowed", {"Allow": ", ".join(sorted(allowed))})
            return
        if route is None and _is_api_path(scope["path"]):
            twin = self._twin(scope)
            if twin is None:
                await _answer(scope, send, headers, 404, "Not Found")
            else:  # as Starlette's router would, had the UI's files not caught the path first
                await RedirectResponse(url=str(URL(scope=twin)))(scope, _no_body, send)
            return
        inputs = route.inputs if route is not None else NO_INPUTS
        parameter_errors = _parameter_errors(scope, path_params, inputs)
        if parameter_errors:
            await _answer(scope, send, headers, 422, parameter_errors)
            return
        exchange = _Exchange(scope, receive, send, headers, self._body_cap(inputs.body))
        if exchange.declared_length is not None and exchange.declared_length > exchange.cap:
            await exchange.refuse_too_large()
            return
        if inputs.body is BodyKind.json and exchange.has_body:
            body = await exchange.read_all()
            if body is None:  # refused (413) or the client went away
                return
            if _is_json(headers.get("content-type")):
                errors = _json_errors(body)
                if errors:
                    await _answer(scope, send, headers, 422, errors, body_read=True)
                    return
            exchange.replay(body)
        try:
            await self.app(scope, exchange.receive, exchange.send)
        except Exception:
            if not exchange.answered:
                raise
            # The app failed after its body was cut off (its form parser saw the client
            # go away): the 413 is out, nothing else can be said.
            log.debug("%s %s after its 413", scope["method"], scope["path"], exc_info=True)

    def _table(self) -> list[_Entry]:
        """Every route, in the router's order; built again when routes are added (tests
        add some after the first request). Routes added to a router after it was
        included are not seen: the studio includes each once it is complete."""
        routes = self.routes_of.router.routes
        if [id(route) for route in routes] != self._entries_of:
            entries = []
            for context in iter_route_contexts(routes):
                original = context.original_route
                inputs = route_inputs(context) if isinstance(original, APIRoute) else NO_INPUTS
                methods = frozenset(context.methods or ())
                entries.append(_Entry(context.matches, methods, _is_static(original), inputs))
            self._entries, self._entries_of = entries, [id(route) for route in routes]
        return self._entries

    def _route(self, scope: Scope) -> tuple[_Entry | None, dict[str, str], set[str]]:
        """The route Starlette's router will run (None if none) and its path parameters,
        and the methods of the routes whose path matches when none takes this method."""
        allowed: set[str] = set()
        api = _is_api_path(scope["path"])
        for entry in self._table():
            if entry.static and api:
                continue  # the UI's files never answer for the API
            match, child = entry.matches(scope)
            if entry.static and match is Match.FULL and scope["method"] not in _READ:
                allowed |= _READ
                continue
            if match is Match.FULL:
                return entry, {str(k): str(v) for k, v in child.get("path_params", {}).items()}, set()
            if match is Match.PARTIAL:
                allowed |= entry.methods
        return None, {}, allowed

    def _twin(self, scope: Scope) -> Scope | None:
        """The scope of the path with(out) a trailing slash, if a route serves that one."""
        path = scope["path"]
        twin = {**scope, "path": path[:-1] if path.endswith("/") else path + "/"}
        for entry in self._table():
            if not entry.static and entry.matches(twin)[0] is not Match.NONE:
                return twin
        return None

    def _body_cap(self, body: BodyKind) -> int:
        if body is BodyKind.form:
            return self.max_upload_bytes + FORM_OVERHEAD_BYTES
        if body is BodyKind.json:
            return JSON_BODY_MAX_BYTES
        return OTHER_BODY_MAX_BYTES


_READ = frozenset({"GET", "HEAD"})


def _is_static(route: BaseRoute) -> bool:
    """The UI's files (`app.api.main` mounts them at `/`, after every other route)."""
    return isinstance(route, Mount) and isinstance(route.app, StaticFiles)


def _is_api_path(path: str) -> bool:
    return path == "/api" or path.startswith("/api/")


def _is_json(content_type: str | None) -> bool:
    """As FastAPI decides to parse a body as JSON: no type at all, or application/json or /*+json."""
    if not content_type:
        return True
    media = content_type.partition(";")[0].strip().lower()
    main, _, sub = media.partition("/")
    return main == "application" and (sub == "json" or sub.endswith("+json"))


def _json_errors(body: bytes) -> list[dict[str, Any]]:
    try:
        return [refusal.as_error() for refusal in refusals(body)]
    except NotJSONError as error:
        if isinstance(error.__cause__, json.JSONDecodeError):
            return []  # a syntax error: the route's own parser answers it (422 json_invalid)
        return [{"type": "json_invalid", "loc": ["body"], "msg": f"JSON decode error: {error}", "input": {}}]


def _parameter_errors(scope: Scope, path_params: dict[str, str], inputs: RouteInputs) -> list[dict[str, Any]]:
    query = QueryParams(scope["query_string"]).multi_items()
    errors = parameter_errors("path", path_params.items(), inputs.integer_path, inputs.number_path)
    return (errors + parameter_errors("query", query, inputs.integer_query, inputs.number_query))[:MAX_ERRORS]


class _Exchange:
    """One request's body as the app receives it (capped, or replayed) and its answer."""

    def __init__(self, scope: Scope, receive: Receive, send: Send, headers: Headers, cap: int) -> None:
        self.scope = scope
        self._receive = receive
        self._send = send
        self.headers = headers
        self.cap = cap
        length = headers.get("content-length")
        self.declared_length = int(length) if length is not None and length.strip().isdigit() else None
        self.has_body = bool(self.declared_length) or "transfer-encoding" in headers
        self.received = 0
        self.started = False
        self.answered = False
        """We answered (413) in the app's place: whatever the app sends after is dropped."""
        self._replay: bytes | None = None

    async def receive(self) -> Message:
        if self._replay is not None:
            body, self._replay = self._replay, None
            return {"type": "http.request", "body": body, "more_body": False}
        if self.answered:
            return {"type": "http.disconnect"}
        message = await self._receive()
        if message["type"] == "http.request":
            self.received += len(message.get("body", b""))
            if self.received > self.cap:
                await self.refuse_too_large()
                return {"type": "http.disconnect"}  # the app stops reading: its client "went away"
        return message

    async def send(self, message: Message) -> None:
        if self.answered:
            return
        if message["type"] == "http.response.start":
            self.started = True
        await self._send(message)

    async def read_all(self) -> bytes | None:
        """The whole body, or None when it was refused (413) or the client disconnected."""
        chunks: list[bytes] = []
        while True:
            message = await self.receive()
            if message["type"] != "http.request":
                return None
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                return b"".join(chunks)

    def replay(self, body: bytes) -> None:
        self._replay = body

    async def refuse_too_large(self) -> None:
        if self.started:
            return  # too late to answer: the app's response is under way
        self.answered = True
        limit = f"{self.cap / MIB:.1f} MiB" if self.cap >= MIB else f"{self.cap // KIB} KiB"
        # The rest of the body is not read: the connection closes (a client sending more
        # would otherwise have the server read and drop all of it to reuse the connection).
        response = JSONResponse(
            status_code=413,
            content={"detail": f"the request body is over {limit}, the limit of {self.scope['path']}"},
            headers={"Connection": "close"},
        )
        await response(self.scope, _no_body, self._send)


async def _no_body() -> Message:
    return {"type": "http.disconnect"}


async def _answer(
    scope: Scope,
    send: Send,
    headers: Headers,
    status: int,
    detail: str | list[dict[str, Any]],
    extra_headers: dict[str, str] | None = None,
    body_read: bool = False,
) -> None:
    """A JSON answer given before the app ran. If a body was sent and not read, the
    connection closes unless the body is small (the server reads and drops what is left)."""
    answer_headers = dict(extra_headers or {})
    if not body_read:
        length = headers.get("content-length")
        small = length is not None and length.strip().isdigit() and int(length) <= OTHER_BODY_MAX_BYTES
        if "transfer-encoding" in headers or (length is not None and not small):
            answer_headers["Connection"] = "close"
    response = JSONResponse(status_code=status, content={"detail": detail}, headers=answer_headers)
    await response(scope, _no_body, send)


# -- the 422 handler ---------------------------------------------------------------------


async def answer_invalid_input(request: Request, error: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 (`{"detail": [{type, loc, msg, input, ctx}, ...]}`), but always
    serialisable: what JSON cannot hold, or what is too big to echo, is described."""
    errors = [json_safe_error(item) for item in error.errors()[:MAX_ERRORS]]
    return JSONResponse(status_code=422, content={"detail": errors})


def json_safe_error(item: dict[str, Any]) -> dict[str, Any]:
    safe: dict[str, Any] = {
        "type": str(item.get("type", "value_error")),
        "loc": [part if isinstance(part, int) else _safe_text(str(part)) for part in item.get("loc", ())],
        "msg": _safe_text(str(item.get("msg", ""))),
    }
    if "input" in item:
        safe["input"] = json_safe_value(item["input"])
    context = item.get("ctx")
    if isinstance(context, dict):
        safe["ctx"] = {str(key): json_safe_value(value, scalar=True) for key, value in context.items()}
    return safe


def json_safe_value(value: Any, scalar: bool = False) -> Any:
    """`value` if it encodes to JSON within ECHO_MAX_BYTES, else a description of it.
    `scalar`: anything but a plain JSON scalar is given as its `str` (an exception in ctx)."""
    if scalar and not isinstance(value, str | int | float | bool | type(None)):
        value = str(value)
    try:
        encodable = jsonable_encoder(value)
        encoded = json.dumps(encodable, allow_nan=False, ensure_ascii=False).encode("utf-8")
    except (ValueError, TypeError, UnicodeError, RecursionError, OverflowError):
        return describe(value)
    return encodable if len(encoded) <= ECHO_MAX_BYTES else describe(value)


def describe(value: Any) -> str:
    """Words for a value that is not echoed."""
    if isinstance(value, float):
        return f"a number that is not finite ({value})" if not math.isfinite(value) else f"the number {value!r}"
    if isinstance(value, str):
        return f"a string of {len(value)} characters"
    if isinstance(value, bytes | bytearray):
        return f"{len(value)} bytes"
    if isinstance(value, dict):
        return f"an object of {len(value)} keys"
    if isinstance(value, list | tuple | set | frozenset):
        return f"a list of {len(value)} items"
    if isinstance(value, int):
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    return f"a value of type {type(value).__name__}"


def _safe_text(text: str) -> str:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        text = text.encode("utf-8", "backslashreplace").decode("utf-8")
    return text if len(text) <= 1000 else text[:1000] + "..."
