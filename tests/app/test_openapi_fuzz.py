"""Property-based tests over the OpenAPI spec: no input gives a 5xx, a wrong type gives a 422,
a refused request writes nothing, and every answer is one the spec declares.

For every operation of `app.openapi()` and every field it takes (path and query
parameters, each field of its JSON body down to nested objects and list items, an
upload's file), a request is built from the spec with that one field mutated: NaN,
Infinity, -Infinity and 1e309 (as raw JSON text, since json.dumps refuses them), a string
of 100 KB, an array of 20,000 items, an integer beyond 64 bits, a NUL. Then each field
gets a value of each JSON type (null, `"4"`, `1`, `0.5`, `true`, a list, an object): one
its schema does not take (a string for a number, a boolean for a number, a number for a
boolean or a string, null for a field that is not nullable) answers 422 naming the
field, however lax pydantic would have been; and a numeric, boolean or date-time query or
path parameter written as another type (`true`, `0.5`, `12345`) answers 422. Then
hypothesis draws whole requests of such values for random operations (derandomized: the
same examples every run). Whatever comes in, the answer is below 500 and is one of the
operation's declared responses, and a 4xx leaves the demos, tags, datasets, jobs and
robots tables and the data folder as they were.

Nothing is skipped: the operations that would start long work or drive a robot answer
409 here (no robot is online and the 3D viewer is not running), and a job queued is only
a row (no worker runs). One studio serves the whole module.
"""

from __future__ import annotations

import json
import re
import shutil
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass, field, is_dataclass
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import text

from app.core.config import Settings
from app.models import DemoSource
from app.studio import Studio
from tests.app.conftest import api_on

ROOT = Path(__file__).resolve().parents[2]

RAW = "\x00raw:"
"""A JSON value marked to be sent as the raw text after the marker (json.dumps refuses NaN)."""
HUGE_STRING = "x" * 100_000
HUGE_ARRAY_ITEMS = 20_000
MUTATIONS: dict[str, Any] = {
    "NaN": RAW + "NaN",
    "Infinity": RAW + "Infinity",
    "-Infinity": RAW + "-Infinity",
    "1e309": RAW + "1e309",
    "beyond 64 bits": RAW + "9" * 30,
    "100 KB": HUGE_STRING,
    "20,000 items": ["x"] * HUGE_ARRAY_ITEMS,
    "a NUL": "a\x00b",
}
TYPED_VALUES: dict[str, Any] = {
    "null": None,
    "a numeric string": "4",
    "an integer": 1,
    "a fraction": 0.5,
    "a boolean": True,
    "a list": [1],
    "an object": {"a": 1},
}
"""One value of each JSON type: 1 and "4" are what lax parsing would read as true and 4."""
JSON_TYPE = {type(None): "null", str: "string", int: "integer", float: "number", bool: "boolean"}
JSON_TYPE |= {list: "array", dict: "object"}
WRONG_PARAMETERS = {"integer": ["true", "0.5", "1.0"], "number": ["true", "x"], "boolean": ["12345", "0.5"]}
WRONG_PARAMETERS["date-time"] = ["0.5", "12345", "true"]
"""Per parameter type: text written as another type."""
LONG_PARAMETER = "x" * 8_000
"""Path and query values are capped by the URL (uvicorn's h11 takes request lines of 16 KiB at most)."""
QUERY_MUTATIONS = ["nan", "inf", "-Infinity", "1e309", "9" * 30, "-1", "", "x", "a\x00b", LONG_PARAMETER]
COUNTED = {
    "demos": ("count(*)", "max(updated_at)"),
    "tags": ("count(*)",),
    "demo_tags": ("count(*)",),
    "datasets": ("count(*)",),
    "dataset_versions": ("count(*)",),
    "jobs": ("count(*)",),
    "robots": ("count(*)", "max(token_created_at)"),
}
"""What a refused request must leave as it was, per table."""
BASE_BODIES: dict[str, dict[str, Any]] = {
    # Bodies whose valid form the schema cannot tell (a choice between fields, checked by a
    # validator): the mutations then hit the field, not the missing choice.
    "POST /api/jobs": {"algo": "ppo", "task": "base"},
    "POST /api/datasets": {"name": "fuzz-2", "demo_ids": [1]},
    "PATCH /api/datasets/{dataset_id}": {"add": [2]},
}


def train_config_fields() -> list[tuple[str | int, ...]]:
    """A job's `config` is an open object in the spec; its fields are TrainConfig's."""
    from dataclasses import fields, is_dataclass

    from app.jobs.train import TrainConfig

    paths: list[tuple[str | int, ...]] = []
    for outer in fields(TrainConfig):
        paths.append(("config", outer.name))
        default = outer.default_factory() if callable(outer.default_factory) else None  # type: ignore[misc]
        if is_dataclass(default):
            paths += [("config", outer.name, inner.name) for inner in fields(default)]
    return paths


CONFIG_MUTATIONS = ["NaN", "1e309", "100 KB"]


@dataclass
class Operation:
    method: str
    path: str
    spec: dict[str, Any] = field(repr=False)
    parameters: list[dict[str, Any]] = field(default_factory=list, repr=False)
    body: dict[str, Any] | None = field(default=None, repr=False)
    """The JSON body's schema, if it takes one."""
    form: bool = False

    @property
    def name(self) -> str:
        return f"{self.method.upper()} {self.path}"


class Spec:
    """The spec's operations, and example values built from its schemas."""

    def __init__(self, document: dict[str, Any], ids: dict[str, int]) -> None:
        self.document = document
        self.ids = ids
        self.operations: list[Operation] = []
        for path, entries in document["paths"].items():
            for method, operation in entries.items():
                content = operation.get("requestBody", {}).get("content", {})
                self.operations.append(
                    Operation(
                        method,
                        path,
                        operation,
                        operation.get("parameters", []),
                        content.get("application/json", {}).get("schema"),
                        "multipart/form-data" in content,
                    )
                )
        # Writes that remove what later requests use go last (a 2xx may delete a robot).
        self.operations.sort(key=lambda op: (op.method == "delete" or op.path.endswith("/purge"), op.name))

    def resolve(self, schema: dict[str, Any]) -> dict[str, Any]:
        while "$ref" in schema:
            schema = self.document["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
        if "anyOf" in schema:
            options = [option for option in schema["anyOf"] if option.get("type") != "null"]
            return self.resolve(options[0]) if options else schema
        return schema

    def example(self, schema: dict[str, Any], name: str = "") -> Any:
        """A value the schema likely accepts (ids: ones that exist)."""
        schema = self.resolve(schema)
        if "default" in schema and schema["default"] is not None:
            return schema["default"]
        if "enum" in schema:
            return schema["enum"][0]
        kind = schema.get("type")
        if kind == "integer":
            singular = name.removesuffix("s")
            return self.ids.get(singular, self.ids.get(name, max(int(schema.get("minimum", 1)), 1)))
        if kind == "number":
            return float(schema.get("minimum", 0)) + 1.0 if "maximum" not in schema else float(schema["maximum"])
        if kind == "boolean":
            return False
        if kind == "string":
            choices = re.fullmatch(r"\^\(?-?\(?([\w|]+)\)?\$", schema.get("pattern", ""))
            if choices:
                return choices.group(1).split("|")[0]
            if schema.get("format") == "date-time":
                return "2024-01-01T00:00:00Z"
            return "a" * max(int(schema.get("minLength", 1)), 1)
        if kind == "array":
            return [self.example(schema.get("items", {}), name) for _ in range(int(schema.get("minItems", 1)))]
        if kind == "object" or "properties" in schema:
            required = schema.get("required", [])
            return {
                key: self.example(value, key) for key, value in schema.get("properties", {}).items() if key in required
            }
        return "a"

    def fields(self, schema: dict[str, Any], depth: int = 0) -> Iterator[tuple[str | int, ...]]:
        """Paths of the fields of a body schema, nested objects and first items included."""
        schema = self.resolve(schema)
        for key, value in schema.get("properties", {}).items():
            yield (key,)
            if depth < 2:
                inner = self.resolve(value)
                for path in self.fields(inner, depth + 1):
                    yield (key, *path)
                if inner.get("type") == "array":
                    items = self.resolve(inner.get("items", {}))
                    if "properties" not in items:
                        yield (key, 0)  # a list of scalars: `"demo_ids": ["1"]`
                    for path in self.fields(items, depth + 1):
                        yield (key, 0, *path)

    def schema_at(self, schema: dict[str, Any], path: tuple[str | int, ...]) -> dict[str, Any]:
        """The schema of the field at `path` of a body of `schema` (unresolved: its anyOf kept)."""
        for key in path:
            schema = self.resolve(schema)
            schema = schema.get("items", {}) if isinstance(key, int) else schema.get("properties", {}).get(key, {})
        return schema

    def json_types(self, schema: dict[str, Any]) -> set[str] | None:
        """The JSON types a schema takes ("integer" within "number"), or None for any."""
        while "$ref" in schema:
            schema = self.document["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
        if "anyOf" in schema:
            kinds = [self.json_types(option) for option in schema["anyOf"]]
            return None if None in kinds else set().union(*kinds)  # type: ignore[arg-type]
        if "enum" in schema:
            return {JSON_TYPE[type(value)] for value in schema["enum"]}
        kind = schema.get("type")
        if kind is None:
            return {"object"} if "properties" in schema else None
        return {kind, "integer"} if kind == "number" else {kind}

    def body(self, operation: Operation) -> Any:
        assert operation.body is not None
        return BASE_BODIES.get(operation.name) or self.example(operation.body)

    def path_of(self, operation: Operation, overrides: dict[str, str] | None = None) -> str:
        path = operation.path
        for parameter in operation.parameters:
            if parameter["in"] == "path":
                name = parameter["name"]
                value = (overrides or {}).get(name, str(self.ids.get(name.removesuffix("_id"), 1)))
                path = path.replace("{" + name + "}", _quote(value))
        return path


def _quote(value: str) -> str:
    from urllib.parse import quote

    return quote(value, safe="")


def set_at(document: Any, path: tuple[str | int, ...], value: Any) -> Any:
    """`document` with the value at `path` replaced (objects and lists made as needed)."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(head, int):
        items = list(document) if isinstance(document, list) else []
        items = items or [None]
        items[0] = set_at(items[0], rest, value)
        return items
    container = dict(document) if isinstance(document, dict) else {}
    container[head] = set_at(container.get(head), rest, value)
    return container


def encode(document: Any) -> bytes:
    """JSON text, with the RAW-marked strings written as the raw text they carry."""
    raws: list[str] = []

    def mark(value: Any) -> Any:
        if isinstance(value, str) and value.startswith(RAW):
            raws.append(value.removeprefix(RAW))
            return f"__raw_{len(raws) - 1}__"
        if isinstance(value, dict):
            return {key: mark(item) for key, item in value.items()}
        if isinstance(value, list):
            return [mark(item) for item in value]
        return value

    text_ = json.dumps(mark(document))
    for index, raw in enumerate(raws):
        text_ = text_.replace(f'"__raw_{index}__"', raw)
    return text_.encode()


# -- the studio under test -----------------------------------------------------------------


@pytest.fixture(scope="module")
def studio_under_test(tmp_path_factory, sqlite_template, expert_takes):
    """One studio for the module, with something behind every path id: demos, a dataset, a
    job, a robot. The tests only add to it what a 2xx of theirs writes."""
    data_dir = tmp_path_factory.mktemp("fuzz") / "data"
    data_dir.mkdir()
    shutil.copyfile(sqlite_template, data_dir / "studio.db")
    studio = Studio(Settings(data_dir=data_dir))
    takes = expert_takes["base"]
    demos = [
        studio.library.add(take, "base", start=take.meta["start"], operator="steady", source=DemoSource.synthetic)
        for take in takes[:3]
    ]
    with api_on(studio) as client:
        dataset = client.post("/api/datasets", json={"name": "fuzz", "demo_ids": [d.id for d in demos]}).json()
        job = client.post("/api/jobs", json={"algo": "ppo", "task": "base"}).json()
        robot = client.post("/api/robots", json={"name": "fuzzbot", "backend": "twin"}).json()
        ids = {
            "demo": demos[0].id,
            "id": demos[0].id,
            "dataset": dataset["id"],
            "version": dataset["version_id"],
            "dataset_version": dataset["version_id"],
            "job": job["id"],
            "robot": robot["id"],
        }
        yield client, studio, Spec(client.get("/openapi.json").json(), ids)
    studio.close()


def snapshot(studio) -> tuple[Any, ...]:
    columns = ", ".join(f"(SELECT {what} FROM {table})" for table, whats in COUNTED.items() for what in whats)
    with studio.db.engine.connect() as connection:
        rows = tuple(connection.execute(text(f"SELECT {columns}")).one())
    root = studio.settings.data_dir
    files = frozenset(
        (str(path.relative_to(root)), path.stat().st_size)
        for path in root.rglob("*")
        if path.is_file() and not path.name.startswith("studio.db")
    )
    return rows, files


class Checker:
    """Sends requests and checks each answer: below 500 and declared in the spec; a 4xx
    wrote nothing and is JSON."""

    def __init__(self, client, studio) -> None:
        self.client = client
        self.studio = studio
        self.state = snapshot(studio)
        self.sent = 0

    def check(
        self,
        what: str,
        operation: Operation,
        path: str,
        refused: bool = False,
        wrong_at: tuple[str | int, ...] | None = None,
        **request: Any,
    ) -> None:
        """`refused`: the request holds a value no route may take (NaN in JSON, say): a 4xx.
        `wrong_at`: the location (`body`, `query` or `path`, then the field) of a wrongly
        typed value: a 422 that names it."""
        response = self.client.request(operation.method.upper(), path, follow_redirects=False, **request)
        self.sent += 1
        answer = f"{what}: {response.status_code} {response.text[:500]}"
        assert response.status_code < 500, answer
        assert not refused or 400 <= response.status_code < 500, answer
        declared = operation.spec["responses"]
        # 307: an empty path id made the path another route's, which the answer redirects to.
        undeclared = response.status_code != 307 and str(response.status_code) not in declared
        assert not undeclared, f"{answer}\nnot in the spec's {sorted(declared)}"
        if wrong_at is not None:
            assert response.status_code == 422, answer
            named = [tuple(error["loc"][: len(wrong_at)]) for error in response.json()["detail"]]
            assert wrong_at in named, answer
        after = snapshot(self.studio)
        if 400 <= response.status_code < 500:
            assert after == self.state, f"{what}: {response.status_code} but it wrote: {self.state} -> {after}"
            assert response.headers["content-type"].startswith("application/json"), what
        self.state = after


def request_for(spec: Spec, operation: Operation, body: Any = None, query: Any = None, path: str | None = None):
    request: dict[str, Any] = {"params": query or {}}
    if operation.body is not None:
        request["content"] = encode(spec.body(operation) if body is None else body)
        request["headers"] = {"content-type": "application/json"}
    if operation.form:
        request["files"] = {"file": ("demos.zip", b"not a zip", "application/zip")}
    return path or spec.path_of(operation), request


def test_every_field_of_every_operation_survives_every_mutation(studio_under_test):
    client, studio, spec = studio_under_test
    checker = Checker(client, studio)
    for operation in spec.operations:
        for parameter in operation.parameters:
            name, where = parameter["name"], parameter["in"]
            for value in QUERY_MUTATIONS:
                what = f"{operation.name} {where} {name}={value[:20]!r}"
                if where == "path":
                    path, request = request_for(spec, operation, path=spec.path_of(operation, {name: value}))
                elif where == "query":
                    path, request = request_for(spec, operation, query={name: value})
                    request["refused"] = "\x00" in value or (
                        value in ("nan", "inf", "-Infinity", "1e309") and '"number"' in json.dumps(parameter["schema"])
                    )
                elif where == "header" and "\x00" not in value:
                    path, request = request_for(spec, operation)
                    request["headers"] = {**request.get("headers", {}), name: value}
                else:
                    continue
                checker.check(what, operation, path, **request)
            if parameter["schema"].get("type") == "array" or "array" in json.dumps(parameter["schema"]):
                path, request = request_for(spec, operation, query=[(name, "x")] * 2_000)
                checker.check(f"{operation.name} {name} x 2000", operation, path, **request)
        if operation.body is not None:
            base = spec.body(operation)
            mutated = [(path, list(MUTATIONS)) for path in [(), *spec.fields(operation.body)]]
            if operation.name == "POST /api/jobs":
                mutated += [(path, CONFIG_MUTATIONS) for path in train_config_fields()]
            for field_path, labels in mutated:
                for label in labels:
                    value = MUTATIONS[label]
                    path, request = request_for(spec, operation, body=set_at(base, field_path, value))
                    refused = isinstance(value, str) and (value.startswith(RAW) or "\x00" in value)
                    what = f"{operation.name} body {field_path} = {label}"
                    checker.check(what, operation, path, refused=refused, **request)
        if operation.form:
            for content in (b"", b"PK\x03\x04" + b"\x00" * 100, HUGE_STRING.encode()):
                path, request = request_for(spec, operation)
                request["files"] = {"file": ("demos.zip", content, "application/zip")}
                checker.check(f"{operation.name} file of {len(content)} bytes", operation, path, **request)
            path, request = request_for(spec, operation)
            request.pop("files")
            checker.check(f"{operation.name} without its file", operation, path, **request)
    assert checker.sent > 1000  # the sweep really ran


def _committed_operations() -> list[Any]:
    """The operations of the committed spec (a test checks it is the code's), one test each;
    the jobs' config fields are a case of their own."""
    document = json.loads((ROOT / "frontend" / "openapi.json").read_text())
    names = [f"{method.upper()} {path}" for path, entries in document["paths"].items() for method in entries]
    cases: list[Any] = [pytest.param(name, False, id=name) for name in sorted(names)]
    if "POST /api/jobs" in names:
        cases.append(pytest.param("POST /api/jobs", True, id="POST /api/jobs config"))
    return cases


@pytest.mark.parametrize(("name", "job_config"), _committed_operations())
def test_a_wrongly_typed_value_answers_422_and_changes_nothing(studio_under_test, name, job_config):
    """Each body field, numeric, boolean or date-time parameter, given each other JSON type."""
    client, studio, spec = studio_under_test
    operation = next((op for op in spec.operations if op.name == name), None)
    assert operation is not None, f"{name} is not in the code's spec: run `make openapi`"
    checker = Checker(client, studio)
    for parameter in operation.parameters if not job_config else []:
        where = parameter["in"]
        for value in WRONG_PARAMETERS.get(_parameter_kind(parameter["schema"]), []) if where != "header" else []:
            if where == "path":
                path, request = request_for(spec, operation, path=spec.path_of(operation, {parameter["name"]: value}))
            else:
                path, request = request_for(spec, operation, query={parameter["name"]: value})
            what = f"{name} {where} {parameter['name']}={value!r}"
            checker.check(what, operation, path, wrong_at=(where, parameter["name"]), **request)
    if operation.body is None:
        return
    base = spec.body(operation)
    paths = train_config_fields() if job_config else list(spec.fields(operation.body))
    for field_path in paths:
        schema = spec.schema_at(operation.body, field_path)
        takes = _config_json_types(field_path) if job_config else spec.json_types(schema)
        for label, value in TYPED_VALUES.items():
            wrong = takes is not None and JSON_TYPE[type(value)] not in takes
            path, request = request_for(spec, operation, body=set_at(base, field_path, value))
            wrong_at = ("body", *field_path) if wrong else None
            checker.check(f"{name} body {field_path} = {label}", operation, path, wrong_at=wrong_at, **request)


def _parameter_kind(schema: dict[str, Any]) -> str:
    """`integer`, `number`, `boolean`, `date-time`, ... of a parameter that takes one type (or null)."""
    options = [option for option in schema.get("anyOf", [schema]) if option.get("type") != "null"]
    if len(options) != 1:
        return ""
    return "date-time" if options[0].get("format") == "date-time" else str(options[0].get("type", ""))


def _config_json_types(path: tuple[str | int, ...]) -> set[str] | None:
    """The JSON types a job config's field takes (its fields are TrainConfig's, not the spec's)."""
    from app.jobs.train import TrainConfig

    hint: Any = TrainConfig
    for key in path[1:]:
        hint = typing.get_type_hints(hint)[str(key)]
    return _hint_json_types(hint)


def _hint_json_types(hint: Any) -> set[str] | None:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        kinds = [_hint_json_types(arg) for arg in typing.get_args(hint)]
        return None if None in kinds else set().union(*kinds)  # type: ignore[arg-type]
    if origin is typing.Literal:
        return {JSON_TYPE[type(arg)] for arg in typing.get_args(hint)}
    simple = {bool: {"boolean"}, int: {"integer"}, float: {"number", "integer"}, str: {"string"}}
    simple |= {type(None): {"null"}}
    if hint in simple:
        return simple[hint]
    if origin in (list, tuple) or hint in (list, tuple):
        return {"array"}
    if origin is dict or hint is dict or is_dataclass(hint):
        return {"object"}
    return None


def json_values() -> st.SearchStrategy[Any]:
    """Any JSON value, and the values JSON has not (NaN, Infinity, 1e309, huge integers)."""
    scalars = st.one_of(
        st.none(),
        st.booleans(),
        st.integers(min_value=-(2**70), max_value=2**70),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([RAW + "1e309", RAW + "-1e400", RAW + "NaN", "", HUGE_STRING, "a\x00b", "\ud800"]),
        st.text(max_size=20),
    )
    return st.recursive(
        scalars,
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
        max_leaves=8,
    )


@settings(
    max_examples=100,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_random_requests_built_from_the_spec_never_answer_5xx(studio_under_test, data):
    client, studio, spec = studio_under_test
    checker = Checker(client, studio)
    operation = data.draw(st.sampled_from([op for op in spec.operations if op.method != "delete"]), "operation")
    query = {
        parameter["name"]: data.draw(st.sampled_from(QUERY_MUTATIONS) | st.text(max_size=12), parameter["name"])
        for parameter in operation.parameters
        if parameter["in"] == "query" and data.draw(st.booleans())
    }
    body = None
    if operation.body is not None:
        body = spec.body(operation)
        for field_path in data.draw(
            st.lists(st.sampled_from([(), *spec.fields(operation.body)]), max_size=3), "fields"
        ):
            body = set_at(body, field_path, data.draw(json_values(), str(field_path)))
    path, request = request_for(spec, operation, body=body, query=query)
    checker.check(operation.name, operation, path, **request)
