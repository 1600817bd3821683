"""The spec says what the server answers and what it takes: the 409s routes give, the
limits checked on input, and request bodies that are read strictly.

What a client (and the TypeScript generated from the spec) learns from the spec alone:
which conflicts an operation answers, and the lengths, patterns and ranges a field takes.
The fuzz tests (`test_openapi_fuzz.py`) check the other way round: that every answer the
server gives is one the spec declares.
"""

from __future__ import annotations

import shutil
import typing
from collections.abc import Iterator
from datetime import datetime
from enum import Enum
from typing import Annotated, Any

import pytest
from fastapi import FastAPI
from fastapi.routing import APIRoute, iter_route_contexts
from pydantic import BaseModel, ConfigDict, TypeAdapter

from app.api.main import create_app
from app.core.config import Settings
from app.models import RequestModel


@pytest.fixture(scope="module")
def app(tmp_path_factory, sqlite_template) -> Iterator[FastAPI]:
    data_dir = tmp_path_factory.mktemp("spec") / "data"
    data_dir.mkdir()
    shutil.copyfile(sqlite_template, data_dir / "studio.db")
    app = create_app(Settings(data_dir=data_dir))
    yield app
    app.state.studio.close()


@pytest.fixture(scope="module")
def spec(app) -> dict[str, Any]:
    return app.openapi()


def schema_of(spec: dict[str, Any], name: str) -> dict[str, Any]:
    return spec["components"]["schemas"][name]


def property_of(spec: dict[str, Any], model: str, field: str) -> dict[str, Any]:
    """A model's field, its nullable option dropped (`int | None` is an anyOf with null)."""
    schema = schema_of(spec, model)["properties"][field]
    options = [option for option in schema.get("anyOf", [schema]) if option.get("type") != "null"]
    assert len(options) == 1, schema
    return options[0]


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("post", "/api/robots"),
        ("post", "/api/robots/{robot_id}/estop"),
        ("post", "/api/robots/{robot_id}/run"),
        ("post", "/api/robots/{robot_id}/sim2real"),
        ("delete", "/api/robots/{robot_id}/sim2real"),
        ("post", "/api/robots/{robot_id}/deploy"),
        ("post", "/api/users"),
        ("patch", "/api/users/{user_id}"),
        ("delete", "/api/users/{user_id}"),
        ("put", "/api/viewer/rollouts"),
        ("put", "/api/viewer/playback"),
        ("patch", "/api/demos/{demo_id}"),
    ],
)
def test_the_409s_routes_answer_are_declared_with_what_refuses_them(spec, method, path):
    conflict = spec["paths"][path][method]["responses"]["409"]
    assert conflict["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/ErrorDetail"}
    assert len(conflict["description"]) > len("Conflict: "), "the description says which states refuse it"


def test_limits_checked_on_input_are_in_the_spec(spec):
    assert property_of(spec, "DemoUpdate", "rating").items() >= {"minimum": 1, "maximum": 5}.items()
    tag = {"type": "string", "minLength": 1, "maxLength": 64}
    assert property_of(spec, "DemoUpdate", "tags")["items"] == tag
    assert property_of(spec, "DemoUpdate", "tags")["maxItems"] == 50
    assert property_of(spec, "BulkTagRequest", "add")["items"] == tag
    assert property_of(spec, "BulkTagRequest", "remove")["items"] == tag
    assert property_of(spec, "RobotCreate", "name").items() >= {"minLength": 1, "maxLength": 64}.items()
    assert property_of(spec, "UserCreate", "password")["minLength"] == 8  # as accounts.check_password
    assert property_of(spec, "UserCreate", "name").items() >= {"minLength": 1, "maxLength": 64}.items()
    starts = property_of(spec, "RolloutRequest", "starts")["items"]["pattern"]
    assert "centre" in starts and "P1" in starts
    assert "centre" in property_of(spec, "PlaybackRollout", "start")["pattern"]
    demos = {parameter["name"]: parameter for parameter in spec["paths"]["/api/demos"]["get"]["parameters"]}
    created = [option for option in demos["created_before"]["schema"]["anyOf"] if option.get("type") == "string"]
    assert created == [{"type": "string", "format": "date-time"}]
    assert demos["rating_min"]["schema"]["anyOf"][0].items() >= {"minimum": 1, "maximum": 5}.items()


def body_models(app: FastAPI) -> dict[str, type[BaseModel]]:
    """Every model a JSON body of the API is read into, nested ones too, by name."""
    found: dict[str, type[BaseModel]] = {}
    pending: list[Any] = []
    for context in iter_route_contexts(app.router.routes):
        field = context.body_field if isinstance(context.original_route, APIRoute) else None
        if field is not None and "Body_" not in str(field.field_info.annotation):  # not an upload's form
            pending.append(field.field_info.annotation)
    while pending:
        annotation = pending.pop()
        if isinstance(annotation, type) and issubclass(annotation, BaseModel):
            if annotation.__name__ not in found:
                found[annotation.__name__] = annotation
                pending += [info.annotation for info in annotation.model_fields.values()]
        else:
            pending += list(typing.get_args(annotation))
    return found


def test_every_request_body_is_read_strictly(app):
    models = body_models(app)
    assert {"DemoUpdate", "DemoFilter", "RobotCreate", "PlaybackRollout", "DatasetChange"} <= set(models)
    assert {"JobRequest", "SignIn", "PasswordChange"} <= set(models)
    loose = [name for name, model in models.items() if not issubclass(model, RequestModel)]
    assert not loose, f"request bodies that are not an app.models.RequestModel: {loose}"


def _text_types(annotation: Any) -> Iterator[type]:
    """The enums and datetimes `annotation` holds (JSON writes them as text)."""
    if isinstance(annotation, type) and (issubclass(annotation, Enum) or annotation is datetime):
        yield annotation
    for argument in typing.get_args(annotation):
        yield from _text_types(argument)


def test_a_request_bodys_enums_and_times_read_their_json_text(app):
    """Strict mode takes an enum member or a datetime only as such, unless the field is
    marked `TextInJson`: a field that is not would refuse `"twin"` and every ISO time."""
    checked = []
    for model in body_models(app).values():
        if not issubclass(model, RequestModel):
            continue
        for name, info in model.model_fields.items():
            for kind in set(_text_types(info.annotation)):
                text = "2024-05-01T12:00:00Z" if kind is datetime else next(iter(kind)).value  # type: ignore[call-overload]
                typed = Annotated[info.annotation, *info.metadata] if info.metadata else info.annotation
                field = TypeAdapter(typed, config=ConfigDict(strict=True))
                field.validate_python(text)
                checked.append(f"{model.__name__}.{name}")
    assert {"RobotCreate.backend", "DemoFilter.shot", "DemoFilter.created_before", "UserCreate.role"} <= set(checked)
