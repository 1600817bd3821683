"""Bad input is a 4xx, never a 5xx: the cases a tester found, each through the real API.

Raw JSON text is sent where a body holds what `json.dumps` refuses (NaN, Infinity, 1e309).

Tests that are refused and change nothing ask the module's app (`module_client`) about the
module's one demo (`demo`): each checks that the demo, or the job queue, is as it was, so
a change that slipped through fails it. Tests whose requests succeed get a studio of their
own (`client`, `add_demo`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
from fastapi import FastAPI

from app.api.error_responses import PUBLIC_PATHS
from app.api.main import create_app
from app.api.validation import JSON_BODY_MAX_BYTES, install_input_validation
from app.models import TAGS_PER_DEMO_MAX
from tests.app.conftest import save_take
from tests.loopback import LoopbackClient

JSON = {"content-type": "application/json"}
NON_FINITE = ["NaN", "Infinity", "-Infinity", "1e309", "-1e309"]


def send(client, method: str, path: str, text: str):
    return client.request(method, path, content=text.encode(), headers=JSON)


def assert_refused(response, status: int, loc: list | None = None) -> None:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/json"
    detail = response.json()["detail"]
    if loc is not None:
        assert loc in [error["loc"] for error in detail], detail


def jobs_queued(client) -> int:
    return client.get("/api/jobs").json()["total"]


@pytest.fixture(scope="module")
def demo(module_studio, expert_takes):
    """The module's one demo, which refused requests must leave as it is."""
    return save_take(module_studio, expert_takes, tags=["kept"], notes="kept", operator="ana")


KEPT = (["kept"], "kept", "ana", False)
"""The module demo's tags, notes, operator and excluded flag."""


def kept(client, demo_id: int) -> tuple:
    after = client.get(f"/api/demos/{demo_id}").json()
    return (after["tags"], after["notes"], after["operator"], after["excluded"])


# -- non-finite numbers, huge integers, NUL characters ------------------------------------


@pytest.mark.parametrize("number", NON_FINITE)
def test_a_non_finite_number_in_a_json_field_answers_422_naming_the_field(module_client, demo, number):
    response = send(module_client, "PATCH", f"/api/demos/{demo.id}", f'{{"rating": {number}}}')
    assert_refused(response, 422, ["body", "rating"])
    assert response.json()["detail"][0]["input"] == number
    nested = send(module_client, "PUT", "/api/viewer/selection", f'{{"demo_ids": [1, {number}]}}')
    assert_refused(nested, 422, ["body", "demo_ids", 1])
    assert module_client.get(f"/api/demos/{demo.id}").json()["rating"] is None
    assert kept(module_client, demo.id) == KEPT


@pytest.mark.both_databases  # PostgreSQL refuses NUL characters in text: a 500 there before
def test_integers_beyond_64_bits_and_nul_characters_answer_422(module_client, demo):
    huge = "9" * 30
    assert_refused(
        send(module_client, "POST", "/api/demos/bulk/exclude", f'{{"ids": [{huge}]}}'), 422, ["body", "ids", 0]
    )
    assert_refused(
        send(module_client, "PATCH", f"/api/demos/{demo.id}", '{"notes": "a\\u0000b"}'), 422, ["body", "notes"]
    )
    lone_surrogate = send(module_client, "PATCH", f"/api/demos/{demo.id}", '{"operator": "\\ud800"}')
    assert_refused(lone_surrogate, 422, ["body", "operator"])
    assert_refused(module_client.get(f"/api/demos?offset={huge}"), 422, ["query", "offset"])
    assert_refused(module_client.get("/api/demos?operator=a%00b"), 422, ["query", "operator"])
    assert kept(module_client, demo.id) == KEPT


def test_a_float_query_parameter_refuses_nan_and_infinity(settings):
    """No route of the studio takes a float query parameter yet: the rule holds for any."""
    app = FastAPI()

    @app.get("/api/scale")
    def scale(factor: float = 1.0) -> dict[str, float]:
        return {"factor": factor}

    install_input_validation(app, settings)
    with LoopbackClient(app) as client:
        assert client.get("/api/scale?factor=2.5").json() == {"factor": 2.5}
        for text in ("nan", "inf", "-Infinity", "1e309"):
            assert_refused(client.get(f"/api/scale?factor={text}"), 422, ["query", "factor"])


def test_an_input_that_cannot_be_echoed_is_described_not_a_500(module_client):
    """Bytes that are not UTF-8, where a JSON body was expected: FastAPI's 422 handler
    tried to echo them and failed."""
    response = module_client.post(
        "/api/demos/bulk/tags", content=b"\xff\xfe\x00", headers={"content-type": "text/plain"}
    )
    assert_refused(response, 422, ["body"])
    assert response.json()["detail"][0]["input"] == "3 bytes"


# -- wrong types: no string read as a number, no boolean as a number, no number as a boolean


def test_wrongly_typed_fields_answer_422_and_change_nothing(client, add_demo):
    """The cases a tester found: each was read as another type (true as 1, "4" as 4, 0 as false)."""
    demo = add_demo(rating=2)
    for body, loc in (
        ({"rating": True}, ["rating"]),
        ({"rating": "4"}, ["rating"]),
        ({"excluded": 0}, ["excluded"]),
        ({"tags": [4]}, ["tags", 0]),
    ):
        assert_refused(client.patch(f"/api/demos/{demo.id}", json=body), 422, ["body", *loc])
    assert_refused(client.post("/api/demos/bulk/exclude", json={"ids": [demo.id], "excluded": 0}), 422)
    assert_refused(client.post("/api/demos/bulk/exclude", json={"ids": [str(demo.id)]}), 422, ["body", "ids", 0])
    assert_refused(client.put("/api/viewer/playback", json={"demo_ids": ["1"]}), 422, ["body", "demo_ids", 0])
    assert_refused(client.post("/api/robots", json={"name": "r", "backend": "twin", "x": 1}), 422)
    after = client.get(f"/api/demos/{demo.id}").json()
    assert (after["rating"], after["excluded"], after["tags"]) == (2, False, [])
    # What JSON writes as text still reads: an enum's value, a float given as an integer.
    assert client.post("/api/robots", json={"name": "r", "backend": "ros2"}).status_code == 201
    assert client.patch(f"/api/demos/{demo.id}", json={"rating": 5, "excluded": True}).json()["rating"] == 5


def test_numbers_and_times_in_the_url_are_written_as_such(module_client, demo):
    for path in (f"/api/demos/{demo.id}.0", f"/api/demos/{demo.id}_0", "/api/demos/true"):
        assert_refused(module_client.get(path), 422, ["path", "demo_id"])
    for query, name in (("limit=1.0", "limit"), ("limit=true", "limit"), ("created_before=0.5", "created_before")):
        assert_refused(module_client.get(f"/api/demos?{query}"), 422, ["query", name])
    assert_refused(module_client.get("/api/demos?created_after=1700000000"), 422, ["query", "created_after"])
    assert module_client.get(f"/api/demos/{demo.id}").status_code == 200
    found = module_client.get("/api/demos?created_after=2000-01-01&created_before=2999-01-01T00:00:00Z&limit=5").json()
    assert found["total"] == 1


# -- nulls in fields that are not nullable ------------------------------------------------


@pytest.mark.both_databases
@pytest.mark.parametrize("field", ["excluded", "operator", "notes", "tags"])
def test_null_in_a_field_that_is_not_nullable_answers_422(module_client, demo, field):
    assert_refused(module_client.patch(f"/api/demos/{demo.id}", json={field: None}), 422, ["body", field])
    assert kept(module_client, demo.id) == KEPT


def test_null_rating_clears_the_rating(client, add_demo):
    demo = add_demo(rating=4)
    response = client.patch(f"/api/demos/{demo.id}", json={"rating": None})
    assert response.status_code == 200 and response.json()["rating"] is None


def test_the_spec_shows_patch_fields_as_optional_not_nullable(module_client):
    schema = module_client.get("/openapi.json").json()["components"]["schemas"]["DemoUpdate"]["properties"]
    assert schema["excluded"] == {"title": "Excluded", "type": "boolean"}
    assert {"type": "null"} in schema["rating"]["anyOf"]


# -- job configs ---------------------------------------------------------------------------

PPO = {"algo": "ppo", "task": "base"}


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        ({**PPO, "config": {"n_envs": "x"}}, ["body", "config", "n_envs"]),
        ({**PPO, "config": {"n_envs": 8.5}}, ["body", "config", "n_envs"]),
        ({**PPO, "config": {"n_envs": 10_000}}, ["body", "config", "n_envs"]),
        ({**PPO, "config": {"ppo": "x"}}, ["body", "config", "ppo"]),
        ({**PPO, "config": {"ppo": {"learning_rate": -1}}}, ["body", "config", "ppo", "learning_rate"]),
        ({**PPO, "config": {"ppo": {"net_arch": [64, "wide"]}}}, ["body", "config", "ppo", "net_arch", 1]),
        ({**PPO, "config": {"gail": {"generator_reward": "x" * 1000}}}, ["body", "config", "gail", "generator_reward"]),
        ({**PPO, "config": {"start": "P9"}}, ["body", "config", "start"]),
        ({**PPO, "config": {"eval": {"episodes": 0}}}, ["body", "config", "eval", "episodes"]),
        ({**PPO, "config": {"selection": {"every": 0}}}, ["body", "config", "selection", "every"]),
        ({**PPO, "config": {"selection": {"episodes": 1}}}, ["body", "config", "selection", "episodes"]),
        ({**PPO, "config": {"start": "x" * 1_000_000}}, ["body", "config"]),
        ({"kind": "experiment", "config": {"seeds": "x"}}, ["body", "config", "seeds"]),
        ({"kind": "experiment", "config": {"algos": ["sac"]}}, ["body", "config", "algos", 0]),
        (
            {"kind": "experiment", "config": {"train_overrides": {"ppo": {"n_epochs": 0}}}},
            ["body", "config", "train_overrides", "ppo", "n_epochs"],
        ),
        (
            {"kind": "eval", "task": "base", "config": {"eval": {"episodes": "x"}}},
            ["body", "config", "eval", "episodes"],
        ),
        ({"kind": "eval", "task": "base", "config": {"operator": "nobody"}}, ["body", "config", "operator"]),
    ],
)
def test_a_bad_job_config_field_answers_422_naming_it_and_queues_nothing(module_client, body, loc):
    assert_refused(module_client.post("/api/jobs", json=body), 422, loc)
    assert jobs_queued(module_client) == 0


@pytest.mark.parametrize(
    ("text", "loc"),
    [
        ('{"algo": "ppo", "task": "base", "config": {"ppo": {"learning_rate": NaN}}}', ["ppo", "learning_rate"]),
        ('{"algo": "ppo", "task": "base", "config": {"ppo": {"learning_rate": 1e999}}}', ["ppo", "learning_rate"]),
        ('{"algo": "ppo", "task": "base", "config": {"total_timesteps": NaN}}', ["total_timesteps"]),
        ('{"algo": "ppo", "task": "base", "config": {"td3": {"tau": -Infinity}}}', ["td3", "tau"]),
    ],
)
def test_a_non_finite_number_in_a_job_config_answers_422_and_queues_nothing(module_client, text, loc):
    assert_refused(send(module_client, "POST", "/api/jobs", text), 422, ["body", "config", *loc])
    assert jobs_queued(module_client) == 0


def test_a_good_config_is_queued_with_its_validated_values(client):
    response = client.post("/api/jobs", json={**PPO, "config": {"n_envs": 2, "ppo": {"net_arch": [32, 32]}}})
    assert response.status_code == 201, response.text
    config = response.json()["config"]
    assert config["n_envs"] == 2 and config["ppo"]["net_arch"] == [32, 32] and config["ppo"]["batch_size"] == 64
    assert jobs_queued(client) == 1


# -- tags ----------------------------------------------------------------------------------


@pytest.mark.both_databases
def test_more_than_50_tags_on_a_demo_are_refused(client, add_demo):
    demo = add_demo(tags=["kept"])
    many = [f"tag-{i}" for i in range(TAGS_PER_DEMO_MAX + 1)]
    assert_refused(client.patch(f"/api/demos/{demo.id}", json={"tags": many}), 422, ["body", "tags"])
    bulk = client.post("/api/demos/bulk/tags", json={"ids": [demo.id], "add": many})
    assert_refused(bulk, 422, ["body", "add"])
    # Within each request's cap, but past the demo's: the second half would make 51.
    half = TAGS_PER_DEMO_MAX // 2
    assert client.post("/api/demos/bulk/tags", json={"ids": [demo.id], "add": many[:half]}).status_code == 200
    over = client.post("/api/demos/bulk/tags", json={"ids": [demo.id], "add": many[half:TAGS_PER_DEMO_MAX]})
    assert over.status_code == 409 and f"demo {demo.id} would have 51 tags" in over.json()["detail"]
    assert len(client.get(f"/api/demos/{demo.id}").json()["tags"]) == half + 1


def test_import_tags_are_checked_before_the_upload_is_read(client):
    files = {"file": ("demos.zip", b"not read", "application/zip")}
    assert_refused(client.post("/api/demos/import", params={"tag": "x" * 65}, files=files), 422, ["query", "tag", 0])
    many = [("tag", f"t{i}") for i in range(TAGS_PER_DEMO_MAX)]
    assert_refused(client.post("/api/demos/import", params=many, files=files), 422, ["query", "tag"])
    assert client.get("/api/demos").json()["total"] == 0


# -- body limits ---------------------------------------------------------------------------


def test_a_json_body_over_1_mib_answers_413_declared_or_chunked(module_client):
    big = json.dumps({"ids": [1] * (JSON_BODY_MAX_BYTES // 3)}).encode()
    assert len(big) > JSON_BODY_MAX_BYTES
    declared = module_client.post("/api/demos/bulk/exclude", content=big, headers=JSON)
    assert_refused(declared, 413)
    assert "1.0 MiB" in declared.json()["detail"]

    def chunks() -> Iterator[bytes]:
        for start in range(0, len(big), 64 * 1024):
            yield big[start : start + 64 * 1024]

    assert_refused(module_client.post("/api/demos/bulk/exclude", content=chunks(), headers=JSON), 413)


def test_a_body_sent_to_a_route_that_takes_none_is_capped_small(module_client, demo):
    response = module_client.post(f"/api/demos/{demo.id}/restore", content=b"x" * (65 * 1024))
    assert_refused(response, 413)


# -- routing: 405 and 404 ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("PUT", "/api/demos/1", "DELETE, GET, PATCH"),
        ("POST", "/api/demos/1", "DELETE, GET, PATCH"),
        ("DELETE", "/api/datasets/1", "GET, PATCH"),
        ("PATCH", "/api/jobs", "GET, POST"),
        ("POST", "/api/health", "GET"),
    ],
)
def test_405_lists_every_method_the_path_takes(module_client, method, path, allow):
    response = module_client.request(method, path)
    assert_refused(response, 405)
    assert response.headers["allow"] == allow
    assert response.json() == {"detail": "Method Not Allowed"}


def test_an_unknown_api_path_answers_json_404_even_beside_the_ui(studio, tmp_path):
    ui = tmp_path / "ui"
    ui.mkdir()
    (ui / "index.html").write_text("<!doctype html><title>the UI</title>")
    (ui / "404.html").write_text("<!doctype html><title>a page</title>")
    app = create_app(studio.settings.model_copy(update={"frontend_dir": ui}))
    app.state.studio.close()
    app.state.studio = studio
    with LoopbackClient(app) as client:
        assert "the UI" in client.get("/").text
        for path in ("/api/nothing", "/api/demos/1/nothing", "/api", "/api/"):
            response = client.get(path)
            assert_refused(response, 404)
            assert response.json() == {"detail": "Not Found"}
        assert client.get("/api/demos/").status_code == 200  # redirected to /api/demos, as before
        assert client.post("/").headers["allow"] == "GET, HEAD"


# -- the spec tells the truth --------------------------------------------------------------


def test_the_spec_documents_the_4xx_each_operation_answers(module_client):
    spec = module_client.get("/openapi.json").json()
    error, invalid = "#/components/schemas/ErrorDetail", "#/components/schemas/InvalidInput"
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            name, responses = f"{method.upper()} {path}", operation["responses"]

            def model(code: str, responses=responses) -> str:
                return responses[code]["content"]["application/json"]["schema"]["$ref"]

            if path not in PUBLIC_PATHS:
                assert model("401") == model("403") == error, name
            parameters = operation.get("parameters", [])
            if any(parameter["in"] == "path" for parameter in parameters):
                assert model("404") == error, name
            if "requestBody" in operation:
                assert model("413") == error, name
            if parameters or "requestBody" in operation:
                assert model("422") == invalid, name
    demos = spec["paths"]["/api/demos/{demo_id}"]
    assert (
        "409" in demos["patch"]["responses"]
        and "409" in spec["paths"]["/api/demos/{demo_id}/purge"]["post"]["responses"]
    )
    assert "507" in spec["paths"]["/api/demos/import"]["post"]["responses"]
    assert "401" not in spec["paths"]["/api/health"]["get"]["responses"]
    robot_file = spec["paths"]["/api/robots/{robot_id}/policy/onnx"]["get"]["responses"]["401"]
    assert "robot token" in robot_file["description"]
    assert "HTTPValidationError" not in spec["components"]["schemas"]  # FastAPI's 422, replaced
