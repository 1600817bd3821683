"""/api/demos through FastAPI's TestClient on a real database (SQLite and PostgreSQL).

The module's seven demos are saved once (`library`); tests that only read, or are
refused, ask the module's app (`module_client`); tests that write get a copy of the
module's studio (`settings`), so each starts from the same seven.
"""

from __future__ import annotations

import io
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from app.library import demo_files
from app.models import DemoSource
from tests.app.conftest import save_take

pytestmark = pytest.mark.both_databases  # SQLite and PostgreSQL


def ids(response) -> list[int]:
    assert response.status_code == 200, response.text
    return [item["id"] for item in response.json()["items"]]


@pytest.fixture(scope="module")
def library(module_studio, expert_takes) -> list[int]:
    """Seven demos with distinct metadata to filter on, in the module's studio."""

    def add_demo(task: str, index: int, **metadata):
        return save_take(module_studio, expert_takes, task, index, **metadata)

    demos = [
        add_demo("base", 0, tags=["synthetic", "warm"], rating=5, notes="Lovely ease-out"),
        add_demo("base", 1, tags=["synthetic"], rating=3, operator="ana"),
        add_demo("base", 2, tags=["warm", "night"], rating=1, notes="wobbly start"),
        add_demo("full", 0, tags=["synthetic", "night"], rating=4),
        add_demo("full", 1, tags=["synthetic", "warm", "night"], operator="ana"),
        add_demo("full", 2, tags=[], rating=2, source=DemoSource.teleop),
        add_demo("base", 3, tags=["warm"]),
    ]
    return [d.id for d in demos]


@pytest.fixture
def settings(module_studio_copy, library):
    """A test's own studio (`studio`, `client`) starts as a copy of the module's seven demos."""
    return module_studio_copy


def test_list_answers_items_and_total_newest_first(module_client, library):
    response = module_client.get("/api/demos")
    body = response.json()
    assert body["total"] == 7
    assert [item["id"] for item in body["items"]] == sorted(library, reverse=True)
    item = body["items"][0]
    for key in (
        "task",
        "start",
        "operator",
        "tags",
        "rating",
        "success",
        "length",
        "duration_s",
        "final_area_error",
        "final_x_error",
        "final_y_error",
        "path_length_m",
        "jerk",
        "outlier",
    ):
        assert key in item
    assert "file_path" not in item


@pytest.mark.parametrize(
    "query, expected",
    [
        ("task=full", [3, 4, 5]),
        ("tag=night", [2, 3, 4]),
        ("tag=warm&tag=night", [0, 2, 3, 4, 6]),
        ("tag=warm&tag=night&tag_mode=all", [2, 4]),
        ("operator=ana", [1, 4]),
        ("rating_min=3", [0, 1, 3]),
        ("rating_min=2&rating_max=4", [1, 3, 5]),
        ("q=EASE", [0]),
        ("source=teleop", [5]),
        ("task=base&tag=synthetic", [0, 1]),
        ("start=P1", [0, 3, 6]),
        ("success=true", [0, 1, 2, 3, 4, 5, 6]),
        ("success=false", []),
    ],
)
def test_filters_narrow_the_list(module_client, library, query, expected):
    response = module_client.get(f"/api/demos?{query}&sort=id")
    assert ids(response) == [library[i] for i in expected]
    assert response.json()["total"] == len(expected)


def test_created_range_excluded_and_outlier_filters(client, library):
    now = datetime.now(UTC)
    assert len(ids(client.get("/api/demos", params={"created_after": (now - timedelta(hours=1)).isoformat()}))) == 7
    assert ids(client.get("/api/demos", params={"created_before": (now - timedelta(hours=1)).isoformat()})) == []
    client.patch(f"/api/demos/{library[2]}", json={"excluded": True})
    assert ids(client.get("/api/demos?excluded=true")) == [library[2]]
    assert library[2] not in ids(client.get("/api/demos?excluded=false&limit=100"))
    assert ids(client.get("/api/demos?outlier=true")) == []  # seven similar expert takes


def test_sort_and_pagination(module_client, library):
    lengths = [item["length"] for item in module_client.get("/api/demos?sort=length&limit=100").json()["items"]]
    assert lengths == sorted(lengths)
    ratings = [item["rating"] for item in module_client.get("/api/demos?sort=-rating").json()["items"]]
    assert ratings[:5] == [5, 4, 3, 2, 1] and ratings[5:] == [None, None]  # unrated last
    page_one = ids(module_client.get("/api/demos?sort=id&limit=3"))
    page_three = module_client.get("/api/demos?sort=id&limit=3&offset=6").json()
    assert page_one == library[:3]
    assert [i["id"] for i in page_three["items"]] == library[6:] and page_three["total"] == 7


@pytest.mark.parametrize(
    "query",
    [
        "sort=colour",
        "limit=0",
        "limit=501",
        "offset=-1",
        "rating_min=0",
        "rating_min=4&rating_max=2",
        "task=tracking",
        "tag_mode=some",
        "bogus=1",
        "created_after=yesterday",
    ],
)
def test_bad_queries_are_refused_with_a_clear_error(module_client, library, query):
    response = module_client.get(f"/api/demos?{query}")
    assert response.status_code == 422
    assert response.json()["detail"]


def test_detail_has_metadata_and_series_for_plotting(module_client, library):
    body = module_client.get(f"/api/demos/{library[3]}").json()
    assert body["task"] == "full" and body["tags"] == ["night", "synthetic"]
    series = body["series"]
    assert len(series["step"]) == min(500, body["length"])
    assert set(series["actions"]) == {"throttle", "steering", "pan", "tilt"}
    assert series["area"][-1] == pytest.approx(10.0, abs=0.5)
    assert series["time_s"][-1] == pytest.approx(body["duration_s"], abs=0.05)


def test_trajectory_is_the_demo_file_with_its_sha256(module_client, module_studio, library):
    response = module_client.get(f"/api/demos/{library[0]}/trajectory")
    assert response.status_code == 200
    assert response.headers["x-content-sha256"] == demo_files.sha256_of(response.content)
    demo = demo_files.decode(response.content)
    take = module_studio.library.load(module_studio.library.get(library[0]))
    np.testing.assert_array_equal(demo.obs, take.obs)
    np.testing.assert_array_equal(demo.acts, take.acts)
    assert demo.infos == take.infos


def test_patch_changes_only_what_is_given(client, library):
    demo_id = library[1]
    response = client.patch(f"/api/demos/{demo_id}", json={"tags": ["keeper", "warm", "keeper"], "rating": 4})
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["tags"] == ["keeper", "warm"] and body["rating"] == 4 and body["operator"] == "ana"
    client.patch(f"/api/demos/{demo_id}", json={"notes": "second take", "operator": "ben", "excluded": True})
    body = client.get(f"/api/demos/{demo_id}").json()
    assert (body["notes"], body["operator"], body["excluded"], body["rating"]) == (
        "second take",
        "ben",
        True,
        4,
    )
    assert ids(client.get("/api/demos?tag=keeper")) == [demo_id]


@pytest.mark.parametrize(
    "change",
    [
        {"rating": 6},
        {"rating": 0},
        {"tags": [""]},
        {"tags": ["x" * 65]},
        {"excluded": "perhaps"},
        {"colour": "red"},
    ],
)
def test_bad_patches_change_nothing(module_client, library, change):
    before = module_client.get(f"/api/demos/{library[0]}").json()
    response = module_client.patch(f"/api/demos/{library[0]}", json=change)
    assert response.status_code == 422
    after = module_client.get(f"/api/demos/{library[0]}").json()
    assert after == before


def test_unknown_and_malformed_ids(module_client, library):
    assert module_client.get("/api/demos/99999").status_code == 404
    assert module_client.patch("/api/demos/99999", json={"rating": 3}).status_code == 404
    assert module_client.get("/api/demos/0").status_code == 422
    assert module_client.get("/api/demos/abc").status_code == 422
    assert module_client.get("/api/demos/1%2F..%2F..%2Fetc%2Fpasswd/trajectory").status_code in (404, 422)
    assert module_client.delete("/api/demos/99999").status_code == 404


def test_trash_restore_and_purge(client, studio, library):
    demo_id = library[0]
    path = studio.library.file_of(studio.library.get(demo_id))
    assert client.post(f"/api/demos/{demo_id}/purge").status_code == 409  # not in the trash
    assert client.delete(f"/api/demos/{demo_id}").json()["deleted_at"] is not None
    assert demo_id not in ids(client.get("/api/demos?limit=100"))
    assert ids(client.get("/api/demos?trash=true")) == [demo_id]
    assert client.patch(f"/api/demos/{demo_id}", json={"rating": 1}).status_code == 409
    assert client.post(f"/api/demos/{demo_id}/restore").json()["deleted_at"] is None
    assert demo_id in ids(client.get("/api/demos?limit=100"))
    client.delete(f"/api/demos/{demo_id}")
    assert path.exists()  # the trash keeps the file
    assert client.post(f"/api/demos/{demo_id}/purge").status_code == 204
    assert not path.exists()
    assert client.get(f"/api/demos/{demo_id}").status_code == 404


def test_purge_is_refused_for_a_demo_in_a_dataset(client, studio, library):
    client.post("/api/datasets", json={"name": "frozen", "demo_ids": [library[0]]})
    client.delete(f"/api/demos/{library[0]}")
    response = client.post(f"/api/demos/{library[0]}/purge")
    assert response.status_code == 409 and "dataset version" in response.json()["detail"]
    assert studio.library.file_of(studio.library.get(library[0])).exists()


def test_bulk_tag_and_exclude(client, library):
    response = client.post("/api/demos/bulk/tags", json={"ids": library[:3], "add": ["batch"], "remove": ["warm"]})
    assert response.json() == {"updated": 3}
    tagged = client.get("/api/demos?tag=batch&sort=id").json()["items"]
    assert [i["id"] for i in tagged] == library[:3]
    assert all("warm" not in i["tags"] for i in tagged)
    assert client.post("/api/demos/bulk/exclude", json={"ids": library[3:5]}).json() == {"updated": 2}
    assert ids(client.get("/api/demos?excluded=true&sort=id")) == library[3:5]


def test_bulk_with_an_unknown_id_changes_nothing(module_client, library):
    response = module_client.post("/api/demos/bulk/tags", json={"ids": [library[0], 99999], "add": ["batch"]})
    assert response.status_code == 404 and "99999" in response.json()["detail"]
    assert ids(module_client.get("/api/demos?tag=batch")) == []
    assert module_client.post("/api/demos/bulk/exclude", json={"ids": []}).status_code == 422


def test_every_route_is_in_the_openapi_spec(module_client):
    paths = module_client.get("/openapi.json").json()["paths"]
    for path in (
        "/api/demos",
        "/api/demos/{demo_id}",
        "/api/demos/{demo_id}/trajectory",
        "/api/demos/{demo_id}/restore",
        "/api/demos/{demo_id}/purge",
        "/api/demos/{demo_id}/keep",
        "/api/demos/{demo_id}/discard",
        "/api/demos/bulk/tags",
        "/api/demos/bulk/exclude",
        "/api/demos/import",
        "/api/datasets",
        "/api/datasets/{dataset_id}",
        "/api/datasets/{dataset_id}/versions",
        "/api/datasets/{dataset_id}/versions/{version_id}",
        "/api/datasets/{dataset_id}/versions/{version_id}/export",
        "/api/health",
    ):
        assert path in paths, path


def test_trajectory_of_a_demo_is_an_npz_without_pickles(module_client, library):
    content = module_client.get(f"/api/demos/{library[0]}/trajectory").content
    with np.load(io.BytesIO(content), allow_pickle=False) as archive:
        assert {"obs", "acts", "rews", "infos", "terminal", "timestamps", "operator_input", "meta"} <= set(
            archive.files
        )


def test_corrected_rollouts_show_their_share_and_filter(client, studio, expert_takes, library):
    """A policy rollout the person took over in part: its share of person-driven steps and
    its policy are on the demo, and the library filters and sorts on them."""
    from dataclasses import replace

    take = expert_takes["base"][0]
    flags = np.zeros(len(take), dtype=bool)
    flags[: len(take) // 4] = True
    rollout = replace(take, meta={**take.meta, "policy_id": 3}, intervention=flags)
    corrected = studio.library.add(rollout, "base", start=take.meta["start"], operator="ana")
    untouched = studio.library.add(
        replace(take, meta={**take.meta, "policy_id": 3}, intervention=np.zeros(len(take), dtype=bool)), "base"
    )

    shown = client.get(f"/api/demos/{corrected.id}").json()
    assert shown["intervention_share"] == pytest.approx(len(take) // 4 / len(take))
    assert shown["policy_id"] == 3
    assert client.get(f"/api/demos/{library[0]}").json()["intervention_share"] is None  # a take
    assert ids(client.get("/api/demos?corrected=true")) == [corrected.id]
    assert corrected.id not in ids(client.get("/api/demos?corrected=false&limit=100"))
    assert untouched.id in ids(client.get("/api/demos?corrected=false&limit=100"))
    assert set(ids(client.get("/api/demos?policy_id=3"))) == {corrected.id, untouched.id}
    by_share = ids(client.get("/api/demos?policy_id=3&sort=-intervention_share"))
    assert by_share == [corrected.id, untouched.id]
    for bad in ("corrected=maybe", "policy_id=0", "policy_id=99999999999"):
        assert client.get(f"/api/demos?{bad}").status_code == 422, bad
