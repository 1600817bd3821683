"""/api/datasets: versioned, frozen selections of demos, and their exports.

The module's five demos are saved once (`demo_ids`); each test's studio (`studio`,
`client`) starts as a copy of them (`settings`), so what one test makes no other sees.
"""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pandas as pd
import pytest

from app.models import DemoSource
from tests.app.conftest import save_take

pytestmark = pytest.mark.both_databases  # SQLite and PostgreSQL


@pytest.fixture(scope="module")
def demo_ids(module_studio, expert_takes) -> list[int]:
    """Four base demos (two tagged warm) and a full one, in the module's studio."""
    demos = [
        save_take(module_studio, expert_takes, "base", i, tags=["synthetic"] + (["warm"] if i % 2 else []))
        for i in range(4)
    ]
    demos.append(save_take(module_studio, expert_takes, "full", 0, tags=["synthetic"]))
    return [d.id for d in demos]


@pytest.fixture
def settings(module_studio_copy, demo_ids):
    """A test's own studio starts as a copy of the module's five demos."""
    return module_studio_copy


def test_create_from_ids_answers_id_and_version(client, demo_ids):
    response = client.post("/api/datasets", json={"name": "base-four", "demo_ids": demo_ids[:4]})
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["id"] >= 1 and body["version_id"] >= 1
    assert (body["name"], body["version"], body["demo_count"], body["versions"]) == ("base-four", 1, 4, 1)
    version = client.get(f"/api/datasets/{body['id']}/versions/{body['version_id']}").json()
    assert version["demo_ids"] == demo_ids[:4] and len(version["content_hash"]) == 64


def test_create_from_a_filter(client, demo_ids):
    client.patch(f"/api/demos/{demo_ids[3]}", json={"excluded": True})
    response = client.post("/api/datasets", json={"name": "warm", "filter": {"task": "base", "tag": ["warm"]}})
    body = response.json()
    version = client.get(f"/api/datasets/{body['id']}/versions/{body['version_id']}").json()
    assert version["demo_ids"] == [demo_ids[1]]  # the excluded warm demo stays out
    assert version["filter"] == {"task": "base", "tag": ["warm"]}


@pytest.mark.parametrize(
    "request_body, status, message",
    [
        ({"name": "x", "demo_ids": [1], "filter": {"task": "base"}}, 422, "either"),
        ({"name": "x"}, 422, "either"),
        ({"name": "", "demo_ids": [1]}, 422, ""),
        ({"name": "x", "demo_ids": [424242]}, 404, "424242"),
        ({"name": "x", "demo_ids": []}, 409, "at least one"),
        ({"name": "x", "filter": {"task": "full", "tag": ["nothing-has-this"]}}, 409, "at least one"),
        ({"name": "x", "filter": {"colour": "red"}}, 422, ""),
    ],
)
def test_bad_dataset_requests(module_client, demo_ids, request_body, status, message):
    response = module_client.post("/api/datasets", json=request_body)
    assert response.status_code == status, response.text
    assert message in json.dumps(response.json()["detail"])
    assert module_client.get("/api/datasets").json()["total"] == 0


def test_names_are_unique_and_trashed_demos_cannot_join(client, demo_ids):
    assert client.post("/api/datasets", json={"name": "a", "demo_ids": demo_ids[:1]}).status_code == 201
    assert client.post("/api/datasets", json={"name": "a", "demo_ids": demo_ids[:2]}).status_code == 409
    client.delete(f"/api/demos/{demo_ids[2]}")
    response = client.post("/api/datasets", json={"name": "b", "demo_ids": demo_ids[:3]})
    assert response.status_code == 409 and "trash" in response.json()["detail"]


@pytest.fixture
def mixed_selection(studio, client, demo_ids) -> dict[str, int]:
    """What "select all" in the Library picks up: good demos, an excluded one, one in the
    trash and an interrupted recording not kept (`incomplete`)."""
    client.patch(f"/api/demos/{demo_ids[1]}", json={"excluded": True})
    client.delete(f"/api/demos/{demo_ids[2]}")
    interrupted = studio.library.begin_recording("base", "P1", "ana", DemoSource.teleop).id
    studio.library.mark_incomplete(interrupted)
    return {"excluded": demo_ids[1], "trashed": demo_ids[2], "incomplete": interrupted}


def test_a_selection_leaves_out_what_should_not_go_in_and_says_so(client, demo_ids, mixed_selection):
    selection = [*demo_ids, mixed_selection["incomplete"]]
    response = client.post("/api/datasets", json={"name": "picked", "demo_ids": selection, "leave_out": True})
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["selected"] == 6 and body["demo_count"] == 3 and body["excluded_included"] == []
    assert body["left_out"] == [
        {"id": mixed_selection["excluded"], "reason": "excluded"},
        {"id": mixed_selection["trashed"], "reason": "trashed"},
        {"id": mixed_selection["incomplete"], "reason": "incomplete"},
    ]
    version = client.get(f"/api/datasets/{body['id']}/versions/{body['version_id']}").json()
    assert version["demo_ids"] == [demo_ids[0], demo_ids[3], demo_ids[4]]
    # A new version from the same selection leaves them out the same way.
    changed = client.patch(f"/api/datasets/{body['id']}", json={"add": selection, "leave_out": True}).json()
    assert changed["demo_count"] == 3 and len(changed["left_out"]) == 3


def test_named_ids_are_taken_as_given(client, demo_ids, mixed_selection):
    for unusable in ("trashed", "incomplete"):
        refused = client.post("/api/datasets", json={"name": "x", "demo_ids": [demo_ids[0], mixed_selection[unusable]]})
        assert refused.status_code == 409
        assert str(mixed_selection[unusable]) in refused.json()["detail"] and "leave_out" in refused.json()["detail"]
    assert "is interrupted: keep it first" in refused.json()["detail"]
    # An excluded demo named by its id goes in, and the answer says so.
    named = client.post("/api/datasets", json={"name": "x", "demo_ids": [demo_ids[0], mixed_selection["excluded"]]})
    assert named.status_code == 201 and named.json()["demo_count"] == 2
    assert named.json()["excluded_included"] == [mixed_selection["excluded"]] and named.json()["left_out"] == []


def test_nothing_left_is_refused_with_why(client, mixed_selection):
    response = client.post(
        "/api/datasets", json={"name": "x", "demo_ids": list(mixed_selection.values()), "leave_out": True}
    )
    assert response.status_code == 409
    assert response.json()["detail"].startswith(
        "nothing left for a dataset: of the 3 selected, 1 in the trash, 1 interrupted, 1 excluded"
    )
    assert client.get("/api/datasets").json()["total"] == 0


def test_a_filter_asking_for_excluded_demos_gets_them(client, demo_ids, mixed_selection):
    body = {"name": "x", "filter": {"excluded": True}, "leave_out": True}
    answer = client.post("/api/datasets", json=body).json()
    assert answer["demo_count"] == 1 and answer["excluded_included"] == [mixed_selection["excluded"]]


def test_every_change_makes_a_new_immutable_version(client, demo_ids):
    created = client.post("/api/datasets", json={"name": "grow", "demo_ids": demo_ids[:2]}).json()
    dataset = created["id"]
    first = client.get(f"/api/datasets/{dataset}/versions/{created['version_id']}").json()
    changed = client.patch(f"/api/datasets/{dataset}", json={"add": [demo_ids[2]], "note": "one more"}).json()
    assert changed["version"] == 2 and changed["demo_count"] == 3 and changed["version_id"] != created["version_id"]
    client.patch(f"/api/datasets/{dataset}", json={"remove": [demo_ids[0]]})
    client.patch(f"/api/datasets/{dataset}", json={"filter": {"task": "full"}})
    versions = client.get(f"/api/datasets/{dataset}/versions").json()
    assert [v["number"] for v in versions] == [1, 2, 3, 4]
    assert [v["demo_ids"] for v in versions] == [
        demo_ids[:2],
        demo_ids[:3],
        demo_ids[1:3],
        [demo_ids[4]],
    ]
    assert versions[0] == first  # the first version is untouched
    # Equal content, equal hash; different content, different hash.
    again = client.patch(f"/api/datasets/{dataset}", json={"demo_ids": demo_ids[:2]}).json()
    assert (
        client.get(f"/api/datasets/{dataset}/versions/{again['version_id']}").json()["content_hash"]
        == (first["content_hash"])
    )
    assert len({v["content_hash"] for v in versions}) == 4


def test_unknown_datasets_and_versions(client, demo_ids):
    created = client.post("/api/datasets", json={"name": "a", "demo_ids": demo_ids[:1]}).json()
    other = client.post("/api/datasets", json={"name": "b", "demo_ids": demo_ids[1:2]}).json()
    assert client.get("/api/datasets/999").status_code == 404
    assert client.patch("/api/datasets/999", json={"add": [demo_ids[0]]}).status_code == 404
    assert client.get(f"/api/datasets/{created['id']}/versions/999").status_code == 404
    # A version of another dataset is not this dataset's version.
    assert client.get(f"/api/datasets/{created['id']}/versions/{other['version_id']}").status_code == 404
    assert client.patch(f"/api/datasets/{created['id']}", json={}).status_code == 422


def test_export_imitation_loads_back_exactly_with_imitations_loader(client, studio, demo_ids, tmp_path):
    from imitation.data import serialize

    created = client.post("/api/datasets", json={"name": "base", "demo_ids": demo_ids[:4]}).json()
    response = client.get(f"/api/datasets/{created['id']}/versions/{created['version_id']}/export?format=imitation")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    folder = tmp_path / "exported"
    zipfile.ZipFile(io.BytesIO(response.content)).extractall(folder)
    trajectories = serialize.load(folder)
    assert len(trajectories) == 4
    for demo_id, trajectory in zip(demo_ids[:4], trajectories, strict=True):
        take = studio.library.load(studio.library.get(demo_id))
        np.testing.assert_array_equal(trajectory.obs, take.obs)
        np.testing.assert_array_equal(trajectory.acts, take.acts)
        np.testing.assert_array_equal(trajectory.rews, take.rews.astype(np.float32))
        assert list(trajectory.infos) == take.infos
        assert trajectory.terminal == take.terminal


def test_export_lerobot_has_the_v3_layout_with_tags(client, demo_ids):
    created = client.post("/api/datasets", json={"name": "lr", "demo_ids": demo_ids[:3]}).json()
    response = client.get(f"/api/datasets/{created['id']}/versions/{created['version_id']}/export?format=lerobot")
    assert response.status_code == 200
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    names = set(archive.namelist())
    for required in (
        "meta/info.json",
        "meta/tasks.parquet",
        "meta/stats.json",
        "meta/episodes/chunk-000/file-000.parquet",
        "data/chunk-000/file-000.parquet",
    ):
        assert required in names, required
    info = json.loads(archive.read("meta/info.json"))
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 3 and info["fps"] == 30
    frames = pd.read_parquet(io.BytesIO(archive.read("data/chunk-000/file-000.parquet")))
    assert len(frames) == info["total_frames"]
    assert {"observation.state", "action", "episode_index", "frame_index", "timestamp"} <= set(frames.columns)
    episodes = pd.read_parquet(io.BytesIO(archive.read("meta/episodes/chunk-000/file-000.parquet")))
    assert list(episodes["demo_id"]) == demo_ids[:3]
    assert [list(t) for t in episodes["tags"]] == [["synthetic"], ["synthetic", "warm"], ["synthetic"]]


def test_export_format_is_validated(client, demo_ids):
    created = client.post("/api/datasets", json={"name": "a", "demo_ids": demo_ids[:1]}).json()
    url = f"/api/datasets/{created['id']}/versions/{created['version_id']}/export?format=csv"
    assert client.get(url).status_code == 422
