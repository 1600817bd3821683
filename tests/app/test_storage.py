"""The storage of demo files and artifacts: one contract, run against the data folder and
against an S3 store (moto's server on loopback, real HTTP); then the studio on S3."""

# ruff: noqa: F811 (the S3 fixtures imported from tests.s3 are redefined as parameters)

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import threading
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.core.s3_storage import S3Storage
from app.core.storage import LocalStorage, Storage, StorageKeyError
from app.core.storage_choice import storage_from_settings
from app.library import demo_files
from app.library.demo_files import Demonstration
from app.library.recorder import Recorder
from app.models import DemoSource, DemoStatus
from app.robots.runs import RunStore
from app.studio import Studio
from tests.app.conftest import api_on
from tests.s3 import s3_bucket, s3_client, s3_endpoint  # noqa: F401 (fixtures, taken as parameters below)

KEY = "demos/demo-000001.npz"
Takes = dict[str, list[Demonstration]]


@pytest.fixture(params=["local", "s3"])
def storage(request: pytest.FixtureRequest, tmp_path: Path) -> Storage:
    """The same tests on both storages."""
    if request.param == "local":
        return LocalStorage(tmp_path / "store")
    endpoint, bucket = request.getfixturevalue("s3_endpoint"), request.getfixturevalue("s3_bucket")
    return S3Storage(bucket, "studio", endpoint_url=endpoint, cache_dir=tmp_path / "cache")


# -- the contract ----------------------------------------------------------------------------


def test_blobs_round_trip(storage: Storage, tmp_path: Path) -> None:
    data = os.urandom(2_500_000)  # more than two of the 1 MiB chunks downloads stream in
    storage.write_bytes(KEY, data)
    assert storage.exists(KEY) and storage.size(KEY) == len(data)
    assert storage.read_bytes(KEY) == data
    with storage.open_read(KEY) as stream:
        assert stream.read() == data
    assert b"".join(storage.iter_chunks(KEY)) == data

    source = tmp_path / "model.zip"
    source.write_bytes(data[:1000])
    storage.put_file("policies/policy-000001/model.zip", source)
    storage.get_file("policies/policy-000001/model.zip", tmp_path / "fetched" / "model.zip")
    assert (tmp_path / "fetched" / "model.zip").read_bytes() == data[:1000]

    storage.delete(KEY)
    assert not storage.exists(KEY)
    storage.delete(KEY)  # nothing there: no error


def test_an_overwrite_is_seen_whole_or_not_at_all(storage: Storage) -> None:
    old, new = b"o" * 2_000_000, b"n" * 2_000_000
    storage.write_bytes(KEY, old)
    seen: list[bytes] = []

    def read_while_written() -> None:
        for _ in range(15):
            seen.append(storage.read_bytes(KEY))

    reader = threading.Thread(target=read_while_written)
    reader.start()
    for index in range(15):
        storage.write_bytes(KEY, new if index % 2 == 0 else old)
    reader.join()
    assert seen and all(content in (old, new) for content in seen)
    storage.write_bytes(KEY, new)
    assert storage.read_bytes(KEY) == new
    assert storage.list("demos/") == [KEY]  # no temporary file left behind
    if isinstance(storage, LocalStorage):
        assert [path.name for path in (storage.root / "demos").iterdir()] == ["demo-000001.npz"]


def test_a_missing_key_raises_a_clear_key_error(storage: Storage, tmp_path: Path) -> None:
    missing = "demos/demo-000404.npz"
    for read in (
        storage.read_bytes,
        storage.size,
        storage.open_read,
        lambda key: storage.get_file(key, tmp_path / "out.npz"),
        lambda key: storage.materialise(key).__enter__(),
    ):
        with pytest.raises(StorageKeyError, match=re.escape(missing)) as caught:
            read(missing)
        assert isinstance(caught.value, KeyError)
    assert not storage.exists(missing)
    assert not (tmp_path / "out.npz").exists()


@pytest.mark.parametrize(
    "key",
    ["../outside.npz", "demos/../../outside.npz", "/etc/passwd", "C:/outside", "demos\\x", "", "demos//x", ".hidden"],
)
def test_keys_that_could_leave_the_storage_are_refused(storage: Storage, tmp_path: Path, key: str) -> None:
    with pytest.raises(ValueError):
        storage.write_bytes(key, b"x")
    with pytest.raises(ValueError):
        storage.read_bytes(key)
    with pytest.raises(ValueError):
        storage.list(key + "/")
    assert storage.list() == []
    assert not (tmp_path / "outside.npz").exists()


def test_listing_by_prefix(storage: Storage) -> None:
    keys = [
        "demos/demo-000001.npz",
        "demos/demo-000002.partial.npz",
        "demos/demo-000010.npz",
        "policies/policy-000001/model.zip",
        "policies/policy-000001/policy.onnx",
        "runs/run-000001.json",
    ]
    for key in reversed(keys):
        storage.write_bytes(key, key.encode())
    assert storage.list() == keys
    assert storage.list("demos/") == keys[:3]
    assert storage.list("demos/demo-00000") == keys[:2]
    assert storage.list("policies/policy-000001/") == keys[3:5]
    assert storage.list("exports/") == []
    storage.delete_prefix("policies/policy-000001/")
    assert storage.list("policies/") == []


def test_materialise_gives_a_real_file_of_the_newest_content(storage: Storage, tmp_path: Path) -> None:
    key = "policies/policy-000001/policy.onnx"
    storage.write_bytes(key, b"first")
    with storage.materialise(key) as path:
        assert path.read_bytes() == b"first"
    if isinstance(storage, LocalStorage):
        assert path == storage.root / "policies" / "policy-000001" / "policy.onnx"  # the file itself
    else:
        assert path.is_relative_to(tmp_path / "cache") and storage.local_path(key) is None
    storage.write_bytes(key, b"second")
    with storage.materialise(key) as again:
        assert again.read_bytes() == b"second"  # a changed object is downloaded again


def test_s3_keys_sit_under_the_prefix_in_the_bucket(s3_endpoint: str, s3_bucket: str, s3_client: Any) -> None:
    storage = S3Storage(s3_bucket, "team/studio", endpoint_url=s3_endpoint)
    storage.write_bytes(KEY, b"demo")
    listed = s3_client.list_objects_v2(Bucket=s3_bucket)["Contents"]
    assert [entry["Key"] for entry in listed] == [f"team/studio/{KEY}"]
    assert storage.list("demos/") == [KEY] and storage.describe() == f"s3://{s3_bucket}/team/studio"


# -- settings --------------------------------------------------------------------------------


def test_storage_settings_and_their_validation(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in ("DOLLY_STORAGE_URL", "DOLLY_S3_ENDPOINT_URL"):
        monkeypatch.delenv(name, raising=False)
    local = storage_from_settings(Settings(data_dir=tmp_path / "data"))
    assert isinstance(local, LocalStorage) and local.root == tmp_path / "data"

    monkeypatch.setenv("DOLLY_STORAGE_URL", "s3://dolly-data/studio/")
    monkeypatch.setenv("DOLLY_S3_ENDPOINT_URL", "http://127.0.0.1:9000")
    remote = storage_from_settings(Settings(data_dir=tmp_path / "data"))
    assert isinstance(remote, S3Storage)
    assert (remote.bucket, remote.prefix, remote.endpoint_url) == ("dolly-data", "studio", "http://127.0.0.1:9000")
    assert remote.cache_dir.is_relative_to(tmp_path / "data" / "cache")

    for bad in ("gs://dolly-data/x", "/srv/blobs", "s3://", "s3://Bad_Bucket/x", "s3://dolly-data/../x"):
        with pytest.raises(ValueError, match="DOLLY_STORAGE_URL"):
            Settings(storage_url=bad)
    with pytest.raises(ValueError, match="DOLLY_S3_ENDPOINT_URL"):
        Settings(storage_url="s3://dolly-data", s3_endpoint_url="127.0.0.1:9000")


# -- the studio on S3 --------------------------------------------------------------------------


@pytest.fixture
def s3_settings(settings: Settings, s3_endpoint: str, s3_bucket: str) -> Settings:
    """The test's settings (a data folder on a migrated database) with its files on S3."""
    return Settings(
        data_dir=settings.data_dir,
        database_url=settings.database_url,
        storage_url=f"s3://{s3_bucket}/studio",
        s3_endpoint_url=s3_endpoint,
    )


@pytest.fixture
def s3_studio(s3_settings: Settings) -> Iterator[Studio]:
    studio = Studio(s3_settings)
    yield studio
    studio.close()


@pytest.fixture
def s3_api(s3_studio: Studio) -> Iterator[TestClient]:
    with api_on(s3_studio) as client:
        yield client


def bucket_keys(client: Any, bucket: str) -> list[str]:
    return [entry["Key"] for entry in client.list_objects_v2(Bucket=bucket).get("Contents", [])]


def test_the_studio_on_s3_saves_serves_exports_and_purges_demos(
    s3_studio: Studio, s3_api: TestClient, expert_takes: Takes, s3_client: Any, s3_bucket: str
) -> None:
    take = expert_takes["base"][0]
    demo = s3_studio.library.add(take, "base", start="P1", source=DemoSource.synthetic)
    assert demo.file_path == "demos/demo-000001.npz"  # the keys the data folder always had
    stored = s3_client.get_object(Bucket=s3_bucket, Key=f"studio/{demo.file_path}")["Body"].read()
    assert hashlib.sha256(stored).hexdigest() == demo.sha256

    detail = s3_api.get(f"/api/demos/{demo.id}").json()
    assert detail["length"] == len(take) and detail["series"]["step"]
    trajectory = s3_api.get(f"/api/demos/{demo.id}/trajectory")
    assert trajectory.status_code == 200 and trajectory.content == stored
    assert trajectory.headers["x-content-sha256"] == demo.sha256
    assert 'filename="demo-000001.npz"' in trajectory.headers["content-disposition"]
    assert demo_files.decode(trajectory.content).obs.shape == take.obs.shape

    dataset = s3_api.post("/api/datasets", json={"name": "on s3", "demo_ids": [demo.id]}).json()
    export = s3_api.get(f"/api/datasets/{dataset['id']}/versions/{dataset['version_id']}/export?format=imitation")
    assert export.status_code == 200 and "dataset_info.json" in zipfile.ZipFile(io.BytesIO(export.content)).namelist()
    assert any(key.startswith("studio/exports/version-") for key in bucket_keys(s3_client, s3_bucket))

    data_dir = s3_studio.settings.data_dir
    assert not (data_dir / "demos").exists() and not (data_dir / "exports").exists()
    other = s3_studio.library.add(take, "base", source=DemoSource.synthetic)
    assert s3_api.delete(f"/api/demos/{other.id}").status_code == 200
    assert s3_api.post(f"/api/demos/{other.id}/purge").status_code == 204
    assert f"studio/{other.file_path}" not in bucket_keys(s3_client, s3_bucket)


def test_a_recording_on_s3_flushes_its_partial_object(
    s3_studio: Studio, expert_takes: Takes, s3_client: Any, s3_bucket: str
) -> None:
    take = expert_takes["base"][1]
    recorder = Recorder(s3_studio.library, "base", flush_steps=10)
    demo_id = recorder.begin(take.obs[0])
    for step in range(25):
        recorder.add_step(take.acts[step], take.obs[step + 1], float(take.rews[step]), take.infos[step])
    partial = f"studio/demos/demo-{demo_id:06d}.partial.npz"
    flushed = demo_files.decode(s3_client.get_object(Bucket=s3_bucket, Key=partial)["Body"].read())
    assert len(flushed) == 20 and s3_studio.library.get(demo_id).status == DemoStatus.recording
    saved = recorder.save()
    assert saved.length == 25 and bucket_keys(s3_client, s3_bucket) == [f"studio/demos/demo-{demo_id:06d}.npz"]


def test_a_recording_killed_mid_take_on_s3_is_recoverable(
    s3_settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    from tests.app.test_recorder import kill_mid_take

    # The recording subprocess reads its storage from the environment, as `dolly up` would.
    assert s3_settings.storage_url and s3_settings.s3_endpoint_url
    monkeypatch.setenv("DOLLY_STORAGE_URL", s3_settings.storage_url)
    monkeypatch.setenv("DOLLY_S3_ENDPOINT_URL", s3_settings.s3_endpoint_url)
    demo_id = kill_mid_take(s3_settings)
    studio = Studio(s3_settings)
    try:
        assert studio.recovered == [demo_id]
        kept = studio.library.keep_incomplete(demo_id)
        assert kept.status == DemoStatus.saved and kept.length == 90
        assert len(studio.library.load(kept)) == 90
        assert not (s3_settings.data_dir / "demos").exists()
    finally:
        studio.close()


def test_policy_artifacts_and_run_series_on_s3(
    s3_studio: Studio, s3_api: TestClient, tmp_path: Path, s3_client: Any, s3_bucket: str
) -> None:
    registry = s3_studio.policies
    policy = registry.create(algo="ppo", task="base")
    assert policy.id is not None
    onnx, contract = tmp_path / "policy.onnx", tmp_path / "contract.json"
    onnx.write_bytes(os.urandom(300_000))
    contract.write_text(json.dumps({"format": 1, "policy_id": policy.id}))
    registry.update(policy.id, artifacts=registry.store_artifacts(policy.id, {"onnx": onnx, "contract": contract}))

    served = s3_api.get(f"/api/policies/{policy.id}/onnx")
    assert served.status_code == 200 and served.content == onnx.read_bytes()
    assert served.headers["x-content-sha256"] == hashlib.sha256(onnx.read_bytes()).hexdigest()
    assert s3_api.get(f"/api/policies/{policy.id}/contract").json() == {"format": 1, "policy_id": policy.id}
    assert s3_api.get(f"/api/policies/{policy.id}/model").status_code == 404  # no such artifact
    with registry.materialise_artifact(policy.id, "onnx") as path:
        assert path.read_bytes() == onnx.read_bytes()
        assert path.is_relative_to(s3_studio.settings.data_dir / "cache")
    with pytest.raises(RuntimeError, match="s3://"):
        registry.folder(policy.id)

    runs = RunStore(s3_studio.db, s3_studio.storage)
    runs.write_series(7, {"format": 1, "run_id": 7, "real": {"t": [0.0]}, "sim": {}})
    assert runs.read_series(7) == {"format": 1, "run_id": 7, "real": {"t": [0.0]}, "sim": {}}
    assert runs.read_series(8) is None
    assert "studio/runs/run-000007.json" in bucket_keys(s3_client, s3_bucket)

    registry.delete_artifacts(policy.id)
    assert not [key for key in bucket_keys(s3_client, s3_bucket) if key.startswith("studio/policies/")]
    assert not (s3_studio.settings.data_dir / "policies").exists()
