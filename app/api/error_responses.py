"""The 4xx answers of the API, as the OpenAPI spec documents them.

`document_error_responses(app)` runs once every route is included; the spec then says,
for each operation, what it really answers (a route's own declaration of a code wins):
- 401 and 403 on every route but the public ones (`PUBLIC_PATHS`); the agent's file
  routes answer 401 for a missing or wrong robot token;
- 404 on every route with an id in its path;
- 413 on every route that takes a body (`app.api.validation` caps them);
- 422 on every route that validates a parameter or a body.
409 (a `ConflictError`, a state that refuses the change) and 507 (`STORAGE_FAILED`) are
declared by the routes themselves, which know when they answer them; `conflict(...)`
and `not_found(...)` build those declarations. Every error answer has a body: `ErrorDetail`
(`{"detail": "..."}`), or `InvalidInput` for a 422, also where a route declared only a
description.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import FastAPI, status
from pydantic import BaseModel

Responses = dict[int | str, dict[str, Any]]

PUBLIC_PATHS = frozenset({"/api/health", "/api/auth/login", "/api/auth/logout", "/api/auth/me", "/api/auth/link"})
"""Routes anyone may call: no credentials needed, so no 401 or 403."""
ROBOT_TOKEN_PATHS = frozenset({"/api/robots/{robot_id}/policy/onnx", "/api/robots/{robot_id}/policy/contract"})
"""Routes for a robot's agent: they take the robot's token, not a user's."""


class ErrorDetail(BaseModel):
    """The body of every error answer but a validation error's."""

    detail: str
    """What went wrong, for the user."""


class InvalidField(BaseModel):
    """One input that failed validation (FastAPI's and pydantic's terms)."""

    type: str
    """What kind of failure: `int_parsing`, `missing`, `finite_number`, `string_too_long`, ..."""
    loc: list[str | int]
    """Where: `body`, `query`, `path` or `header`, then the field's path (keys and list indexes)."""
    msg: str
    input: Any = None
    """The value sent, or a description of it when it cannot or should not be echoed (NaN,
    bytes, a string of a million characters)."""
    ctx: dict[str, Any] | None = None
    """The constraint that failed, e.g. `{"le": 5}`."""


class InvalidInput(BaseModel):
    """The body of a 422."""

    detail: list[InvalidField] | str
    """Each invalid field (at most 100), or one sentence for an input refused whole (an
    upload that is not an imitation dataset, a job its dataset cannot train)."""


def _error(code: int, description: str, model: type[BaseModel] = ErrorDetail) -> Responses:
    return {code: {"model": model, "description": description}}


UNAUTHORISED = _error(
    status.HTTP_401_UNAUTHORIZED,
    "Unauthorized: no session and no API token (`Authorization: Bearer ...`), or one that expired or was revoked.",
)
ROBOT_UNAUTHORISED = _error(
    status.HTTP_401_UNAUTHORIZED,
    "Unauthorized: a missing, wrong or revoked robot token (`Authorization: Bearer <the robot's token>`).",
)
FORBIDDEN = _error(
    status.HTTP_403_FORBIDDEN,
    "Forbidden: the session's or token's role is below what this route needs, or the request comes from an "
    "origin or a Host the studio does not serve.",
)
NOT_FOUND = _error(status.HTTP_404_NOT_FOUND, "Not Found: the path names something that does not exist.")
TOO_LARGE = _error(
    status.HTTP_413_CONTENT_TOO_LARGE,
    "Content Too Large: the body is over this route's limit (1 MiB of JSON; an upload: `DOLLY_MAX_UPLOAD_MB`); "
    "refused as soon as it passes the limit, and the connection closes.",
)
INVALID = _error(
    status.HTTP_422_UNPROCESSABLE_CONTENT,
    "Unprocessable Content: a parameter or the body is invalid (a wrong type, out of range, NaN or Infinity, "
    "too long); `detail` names each field.",
    InvalidInput,
)


STORAGE_FAILED = _error(
    status.HTTP_507_INSUFFICIENT_STORAGE,
    "Insufficient Storage: the studio could not write to its storage (a full disk, a data folder that cannot "
    "be written, an S3 store that refused); `detail` names the key, the place and the reason. A save or import "
    "that fails so leaves no row and no file.",
)
"""The answer of the routes that write files (app.api.main maps `StorageError` to it)."""


def conflict(description: str) -> Responses:
    """A route's 409: `description` says which states refuse the request."""
    return _error(status.HTTP_409_CONFLICT, f"Conflict: {description}")


def not_found(description: str) -> Responses:
    """A route's 404 for something its body names (a path id's 404 is added for every route)."""
    return _error(status.HTTP_404_NOT_FOUND, f"Not Found: {description}")


def document_error_responses(app: FastAPI) -> None:
    """Add the 4xx answers each route gives to the OpenAPI spec (after the routes exist).

    The spec is amended as FastAPI generates it (`app.openapi`, FastAPI's documented way
    to extend it): what each operation takes (path ids, parameters, a body) is read off
    the operation itself, so a route added later is documented as truly as the others.
    """
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = generate()
            add_error_responses(schema)
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.openapi_schema = None


_METHODS = ("get", "put", "post", "delete", "options", "head", "patch", "trace")
_FASTAPI_422 = "#/components/schemas/HTTPValidationError"


def add_error_responses(schema: dict[str, Any]) -> None:
    """Amend an OpenAPI `schema` in place (see the module's docstring)."""
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    for model in (ErrorDetail, InvalidInput):
        model_schema = model.model_json_schema(ref_template="#/components/schemas/{model}", mode="serialization")
        components.update(model_schema.pop("$defs", {}))
        components[model.__name__] = model_schema
    for path, operations in schema.get("paths", {}).items():
        for method, operation in operations.items():
            if method in _METHODS:
                _amend(path, operation)
    used = json.dumps(schema["paths"])
    for name in ("HTTPValidationError", "ValidationError"):  # FastAPI's 422 models, replaced
        if f'"#/components/schemas/{name}"' not in used and f'"#/components/schemas/{name}"' not in json.dumps(
            {k: v for k, v in components.items() if k not in ("HTTPValidationError", "ValidationError")}
        ):
            components.pop(name, None)


def _amend(path: str, operation: dict[str, Any]) -> None:
    parameters = operation.get("parameters", [])
    takes_body = "requestBody" in operation
    added: Responses = {}
    if path in ROBOT_TOKEN_PATHS:
        added |= ROBOT_UNAUTHORISED | FORBIDDEN
    elif path not in PUBLIC_PATHS:
        added |= UNAUTHORISED | FORBIDDEN
    if any(parameter.get("in") == "path" for parameter in parameters):
        added |= NOT_FOUND
    if takes_body:
        added |= TOO_LARGE
    if parameters or takes_body:
        added |= INVALID
    responses = operation.setdefault("responses", {})
    current_422 = responses.get("422", {}).get("content", {}).get("application/json", {}).get("schema", {})
    if current_422.get("$ref") == _FASTAPI_422:
        del responses["422"]  # FastAPI's default: ours says the detail may be one sentence too
    for code, entry in responses.items():
        if code[0] in "45" and "content" not in entry:  # declared with a description only
            model = "InvalidInput" if code == "422" else "ErrorDetail"
            entry["content"] = {"application/json": {"schema": {"$ref": f"#/components/schemas/{model}"}}}
    for code, entry in added.items():
        if str(code) in responses:
            continue  # the route's own declaration
        model = entry["model"]
        responses[str(code)] = {
            "description": entry["description"],
            "content": {"application/json": {"schema": {"$ref": f"#/components/schemas/{model.__name__}"}}},
        }
    operation["responses"] = dict(sorted(responses.items()))
