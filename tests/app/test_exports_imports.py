"""Exports (imitation, LeRobot v3.0, zip) and uploads of imitation datasets.

What a user notices: an export loads in imitation (and in LeRobot's layout) with exactly
the recorded data; an upload saved by imitation imports unchanged; a bad upload is
refused with a message that says what is wrong, and leaves nothing on disk.
"""

from __future__ import annotations

import io
import json
import stat
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import datasets
import jsonpickle
import numpy as np
import pandas as pd
import pytest
from imitation.data import huggingface_utils, serialize, types

from app.library.demo_files import Demonstration
from app.library.exports import TASK_DESCRIPTIONS, export_imitation, export_lerobot, zip_directory
from app.library.imports import UploadError, UploadLimits, extract_zip_safely, read_upload
from app.models import Demo, Tag
from robot.envs.dolly_in import DollyInEnv
from robot.evaluation import run_episode
from robot.expert import ScriptedExpert
from robot.spaces import ACTION_FIELDS, OBSERVATION_FIELDS

Item = tuple[Demo, Demonstration]

# imitation's own jsonpickle calls (in the tests' reference saves and loads) warn about a
# jsonpickle 5 default on every info.
pytestmark = [
    pytest.mark.filterwarnings("ignore:keys will default to True:DeprecationWarning"),
    pytest.mark.both_databases,  # SQLite and PostgreSQL
]


def _record(task: str, seed: int, max_steps: int | None, demo_id: int) -> Item:
    """One scripted take, as the studio stores it (infos through JSON, like a demo file)."""
    env = DollyInEnv(task=task, max_steps=max_steps)
    try:
        result, trace = run_episode(env, ScriptedExpert(task, "steady", seed=seed), seed=seed, start="P3")
    finally:
        env.close()
    infos = json.loads(json.dumps(trace.infos[1:]))  # the first info is the reset's
    steps = len(trace.actions)
    demonstration = Demonstration(
        obs=np.array(trace.observations),
        acts=np.array(trace.actions),
        rews=np.array(trace.rewards),
        infos=infos,
        terminal=infos[-1]["outcome"] != "timeout",
        timestamps=np.arange(steps + 1) / 30,
        operator_input=np.zeros((steps, 0)),
    )
    demo = Demo(
        id=demo_id,
        task=task,
        start="P3",
        operator="steady",
        rating=4 if demo_id % 2 else None,
        success=result.success,
        length=steps,
        tags=[Tag(name="synthetic"), Tag(name=f"seed-{seed}")],
    )
    return demo, demonstration


@pytest.fixture(scope="module")
def recorded() -> dict[str, list[Item]]:
    """Per task: a full take that succeeds (terminal) and one cut short at 120 steps."""
    return {
        task: [
            _record(task, seed=3, max_steps=None, demo_id=10),
            _record(task, seed=4, max_steps=120, demo_id=11),
        ]
        for task in ("base", "full")
    }


def test_recorded_takes_cover_terminal_and_truncated(recorded: dict[str, list[Item]]) -> None:
    for items in recorded.values():
        assert [demonstration.terminal for _, demonstration in items] == [True, False]


# -- imitation export -------------------------------------------------------------------


@pytest.mark.parametrize("task", ["base", "full"])
def test_imitation_export_loads_back_exactly_in_imitation(
    recorded: dict[str, list[Item]], tmp_path: Path, task: str
) -> None:
    items = recorded[task]
    out = export_imitation(items, tmp_path / "export")
    assert out == tmp_path / "export"
    loaded = serialize.load(out)
    assert len(loaded) == len(items)
    # What imitation's own save of the same trajectories loads back as: the same types, dtypes, values.
    serialize.save(tmp_path / "reference", [demonstration.to_imitation() for _, demonstration in items])
    reference = serialize.load(tmp_path / "reference")
    ours_table = datasets.load_from_disk(str(out))
    reference_table = datasets.load_from_disk(str(tmp_path / "reference"))
    assert ours_table.features == reference_table.features
    assert list(ours_table["infos"]) == list(reference_table["infos"])  # the same jsonpickle text, step by step
    for (_, demonstration), trajectory, expected in zip(items, loaded, reference, strict=True):
        assert isinstance(trajectory, types.TrajectoryWithRew)
        for name in ("obs", "acts", "rews"):
            ours, theirs = getattr(trajectory, name), getattr(expected, name)
            assert ours.dtype == theirs.dtype  # imitation hands arrays back as float64
            np.testing.assert_array_equal(ours, theirs)
        # Exactly the recorded values: float32 obs and acts, rews cast to imitation's float32.
        np.testing.assert_array_equal(trajectory.obs.astype(np.float32), demonstration.obs)
        np.testing.assert_array_equal(trajectory.acts.astype(np.float32), demonstration.acts)
        np.testing.assert_array_equal(trajectory.rews.astype(np.float32), demonstration.rews.astype(np.float32))
        assert list(trajectory.infos) == demonstration.infos
        assert bool(trajectory.terminal) is demonstration.terminal


def test_imitation_export_refuses_mixed_tasks_and_a_used_folder(
    recorded: dict[str, list[Item]], tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="one task"):
        export_imitation([recorded["base"][0], recorded["full"][0]], tmp_path / "mixed")
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    with pytest.raises(ValueError, match="not an empty directory"):
        export_imitation(recorded["base"], used)
    assert (used / "keep.txt").read_text() == "mine"
    empty = tmp_path / "empty"
    empty.mkdir()
    export_imitation(recorded["base"], empty)
    assert len(serialize.load(empty)) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "used"]  # no temporary folders left


# -- LeRobot export ---------------------------------------------------------------------


@pytest.mark.parametrize("task", ["base", "full"])
def test_lerobot_export_layout_and_content(recorded: dict[str, list[Item]], tmp_path: Path, task: str) -> None:
    items = recorded[task]
    out = export_lerobot(items, tmp_path / "lerobot", fps=30)
    files = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert files == [
        "data/chunk-000/file-000.parquet",
        "meta/episodes/chunk-000/file-000.parquet",
        "meta/info.json",
        "meta/stats.json",
        "meta/tasks.parquet",
    ]
    lengths = [len(demonstration) for _, demonstration in items]
    total = sum(lengths)

    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["robot_type"] == "dolly_filming_robot"
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"]) == (2, total, 1)
    assert (info["chunks_size"], info["data_files_size_in_mb"], info["fps"]) == (1000, 100, 30)
    assert info["video_files_size_in_mb"] == 200
    assert info["splits"] == {"train": "0:2"}
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] is None
    features = info["features"]
    assert features["observation.state"] == {
        "dtype": "float32",
        "shape": [len(OBSERVATION_FIELDS[task])],
        "names": list(OBSERVATION_FIELDS[task]),
    }
    assert features["action"] == {
        "dtype": "float32",
        "shape": [len(ACTION_FIELDS[task])],
        "names": list(ACTION_FIELDS[task]),
    }
    assert features["next.reward"]["dtype"] == "float32"
    assert features["next.done"]["dtype"] == "bool"
    assert features["timestamp"]["dtype"] == "float32"
    for name in ("frame_index", "episode_index", "index", "task_index"):
        assert features[name] == {"dtype": "int64", "shape": [1], "names": None}

    data = pd.read_parquet(out / "data/chunk-000/file-000.parquet")
    assert list(data.columns) == list(features)
    assert len(data) == total
    assert data["index"].tolist() == list(range(total))
    assert data["episode_index"].tolist() == [0] * lengths[0] + [1] * lengths[1]
    first = data[data["episode_index"] == 0]
    demonstration = items[0][1]
    np.testing.assert_array_equal(np.stack(first["observation.state"].to_numpy()), demonstration.obs[:-1])
    np.testing.assert_array_equal(np.stack(first["action"].to_numpy()), demonstration.acts)
    np.testing.assert_array_equal(first["next.reward"].to_numpy(), demonstration.rews.astype(np.float32))
    np.testing.assert_allclose(first["timestamp"].to_numpy(), np.arange(lengths[0]) / 30, rtol=1e-6)
    assert first["frame_index"].tolist() == list(range(lengths[0]))
    # Only a take that really ended is done, on its last frame; the truncated one never is.
    assert data["next.done"].tolist() == [False] * (lengths[0] - 1) + [True] + [False] * lengths[1]

    episodes = pd.read_parquet(out / "meta/episodes/chunk-000/file-000.parquet")
    assert episodes["episode_index"].tolist() == [0, 1]
    assert episodes["length"].tolist() == lengths
    assert episodes["dataset_from_index"].tolist() == [0, lengths[0]]
    assert episodes["dataset_to_index"].tolist() == [lengths[0], total]
    assert [list(tasks) for tasks in episodes["tasks"]] == [[TASK_DESCRIPTIONS[task]]] * 2
    for column in (
        "data/chunk_index",
        "data/file_index",
        "meta/episodes/chunk_index",
        "meta/episodes/file_index",
    ):
        assert episodes[column].tolist() == [0, 0]
    assert episodes["demo_id"].tolist() == [10, 11]
    assert [list(tags) for tags in episodes["tags"]] == [["synthetic", "seed-3"], ["synthetic", "seed-4"]]
    assert episodes["operator"].tolist() == ["steady", "steady"]
    assert episodes["start"].tolist() == ["P3", "P3"]
    assert episodes["success"].tolist() == [demo.success for demo, _ in items]
    assert episodes["rating"].isna().tolist() == [True, False]  # demo 10 unrated, demo 11 rated 4
    assert episodes["rating"].iloc[1] == 4

    tasks = pd.read_parquet(out / "meta/tasks.parquet")
    assert tasks.index.name == "task"
    assert tasks.index.tolist() == [TASK_DESCRIPTIONS[task]]
    assert tasks["task_index"].tolist() == [0]

    stats = json.loads((out / "meta/stats.json").read_text())
    all_obs = np.concatenate([d.obs[:-1] for _, d in items]).astype(np.float64)
    np.testing.assert_allclose(stats["observation.state"]["mean"], all_obs.mean(axis=0))
    np.testing.assert_allclose(stats["observation.state"]["max"], all_obs.max(axis=0))
    for name in ("action", "next.reward", "timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert set(stats[name]) >= {"mean", "std", "min", "max"}
    assert len(stats["action"]["std"]) == len(ACTION_FIELDS[task])


LEROBOT_INFO_KEYS = [
    "codebase_version",
    "robot_type",
    "total_episodes",
    "total_frames",
    "total_tasks",
    "chunks_size",
    "data_files_size_in_mb",
    "video_files_size_in_mb",
    "fps",
    "splits",
    "data_path",
    "video_path",
    "features",
]
"""What lerobot 0.4.4's `create_empty_dataset_info` (lerobot/datasets/utils.py) writes, in its order."""


def test_lerobot_info_holds_every_key_lerobot_writes(recorded: dict[str, list[Item]], tmp_path: Path) -> None:
    info = json.loads((export_lerobot(recorded["base"], tmp_path / "lerobot") / "meta/info.json").read_text())
    assert list(info) == LEROBOT_INFO_KEYS
    # LeRobot's default, written without videos too: its split_dataset reads it.
    assert info["video_files_size_in_mb"] == 200


def _column(data: pd.DataFrame, name: str) -> np.ndarray:
    """A data parquet column as a (frames, width) float64 matrix: a flag as 0 or 1."""
    return np.stack(data[name].to_numpy()).reshape(len(data), -1).astype(np.float64)


def test_lerobot_stats_hold_the_quantiles_of_every_feature_flags_included(
    recorded: dict[str, list[Item]], tmp_path: Path
) -> None:
    items = [_corrected(recorded["base"][0]), recorded["base"][1]]  # 40 steps the person drove; one take done
    root = export_lerobot(items, tmp_path / "lerobot")
    features = json.loads((root / "meta/info.json").read_text())["features"]
    stats = json.loads((root / "meta/stats.json").read_text())
    data = pd.read_parquet(root / "data/chunk-000/file-000.parquet")
    quantiles = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}  # LeRobot's keys
    assert list(stats) == list(features)
    for name, feature in features.items():
        values = _column(data, name)
        assert list(stats[name]) == ["min", "max", "mean", "std", "count", *quantiles], name
        assert stats[name]["count"] == [len(data)]
        for key, share in quantiles.items():
            assert len(stats[name][key]) == feature["shape"][0]
            expected = np.quantile(values, share, axis=0, method="inverted_cdf")
            np.testing.assert_allclose(stats[name][key], expected, err_msg=f"{name} {key}")
    # Flags: min and max as bools, the mean the share of frames flagged, as LeRobot writes them.
    assert (stats["intervention"]["min"], stats["intervention"]["max"]) == ([False], [True])
    assert stats["intervention"]["mean"] == pytest.approx([40 / len(data)])
    assert stats["next.done"]["max"] == [True] and stats["next.done"]["mean"] == pytest.approx([1 / len(data)])

    episodes = pd.read_parquet(root / "meta/episodes/chunk-000/file-000.parquet")
    first = _column(data[data["episode_index"] == 0], "action")
    np.testing.assert_allclose(episodes["stats/action/q90"][0], np.quantile(first, 0.9, axis=0, method="inverted_cdf"))
    assert [list(flag) for flag in episodes["stats/intervention/max"]] == [[True], [False]]
    assert [list(count) for count in episodes["stats/next.done/count"]] == [[len(items[0][1])], [len(items[1][1])]]


def test_lerobot_export_refuses_mixed_tasks(recorded: dict[str, list[Item]], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="one task"):
        export_lerobot([recorded["base"][0], recorded["full"][1]], tmp_path / "mixed")
    assert not (tmp_path / "mixed").exists()


def test_zip_directory_holds_the_files_relative_to_the_folder(recorded: dict[str, list[Item]], tmp_path: Path) -> None:
    out = export_lerobot(recorded["base"], tmp_path / "lerobot")
    archive_path = zip_directory(out, tmp_path / "downloads" / "lerobot.zip")
    with zipfile.ZipFile(archive_path) as archive:
        assert sorted(archive.namelist()) == sorted(
            p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()
        )
        assert {info.compress_type for info in archive.infolist()} == {zipfile.ZIP_DEFLATED}
        assert archive.read("meta/info.json") == (out / "meta/info.json").read_bytes()
    assert [p.name for p in archive_path.parent.iterdir()] == ["lerobot.zip"]  # no temporary file left


# -- uploads: helpers -------------------------------------------------------------------


def _trajectories(items: list[Item]) -> list[types.TrajectoryWithRew]:
    return [
        types.TrajectoryWithRew(
            obs=d.obs,
            acts=d.acts,
            infos=np.array(d.infos, dtype=object),
            terminal=d.terminal,
            rews=d.rews.astype(np.float32),
        )
        for _, d in items
    ]


def _zip_folder(folder: Path, wrap: str | None = None) -> bytes:
    """The folder's files zipped, optionally inside one top-level folder `wrap`."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                name = path.relative_to(folder).as_posix()
                archive.write(path, f"{wrap}/{name}" if wrap else name)
    return buffer.getvalue()


def _zip_members(members: dict[str | zipfile.ZipInfo, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return buffer.getvalue()


def _dataset_zip(folder: Path, columns: dict[str, list[Any]], features: Any = None) -> bytes:
    """`columns` saved as a HuggingFace dataset (as imitation does), zipped."""
    datasets.Dataset.from_dict(columns, features=features).save_to_disk(str(folder))
    return _zip_folder(folder)


LIMITS = UploadLimits(max_bytes=50 * 1024 * 1024)


@pytest.fixture
def workdir(tmp_path: Path) -> Path:
    return tmp_path / "uploads"


# -- uploads: the good case -------------------------------------------------------------


@pytest.mark.parametrize("wrap", [None, "my_demos"])
def test_upload_saved_by_imitation_imports_unchanged(
    recorded: dict[str, list[Item]], tmp_path: Path, workdir: Path, wrap: str | None
) -> None:
    items = recorded["full"]
    serialize.save(tmp_path / "saved", _trajectories(items))
    task, demonstrations = read_upload(_zip_folder(tmp_path / "saved", wrap), None, LIMITS, workdir)
    assert task == "full"
    assert len(demonstrations) == len(items)
    for (_, original), imported in zip(items, demonstrations, strict=True):
        np.testing.assert_array_equal(imported.obs, original.obs)
        np.testing.assert_array_equal(imported.acts, original.acts)
        np.testing.assert_array_equal(imported.rews, original.rews.astype(np.float32))
        assert imported.infos == original.infos
        assert imported.terminal is original.terminal
        steps = len(original)
        np.testing.assert_allclose(imported.timestamps, np.arange(steps + 1) / 30)
        assert imported.operator_input.shape == (steps, 0)
        assert imported.meta == {"imported": True, "shot": "dolly_in"}
    assert list(workdir.iterdir()) == []  # the extraction folder is gone after a success too


def test_studio_export_imports_back(recorded: dict[str, list[Item]], tmp_path: Path, workdir: Path) -> None:
    out = export_imitation(recorded["base"], tmp_path / "export")
    archive = zip_directory(out, tmp_path / "export.zip")
    task, demonstrations = read_upload(archive.read_bytes(), "base", LIMITS, workdir)
    assert task == "base"
    assert [d.infos for d in demonstrations] == [d.infos for _, d in recorded["base"]]


# -- uploads: what is refused -----------------------------------------------------------


class Evil:
    """What a jsonpickle `py/object` tag would bring back to life."""

    def __init__(self) -> None:
        self.payload = "rm -rf /"


def _columns(items: list[Item]) -> dict[str, list[Any]]:
    """A valid upload's columns (as imitation writes them), for the cases below to spoil."""
    return dict(huggingface_utils.trajectories_to_dict(_trajectories(items)))


def _spoil(edit: Callable[[dict[str, list[Any]]], None]) -> Callable[[list[Item], Path], bytes]:
    def make(items: list[Item], folder: Path) -> bytes:
        columns = _columns(items)
        edit(columns)
        return _dataset_zip(folder, columns)

    return make


def _set_obs(trajectory: int, step: int, field: int, value: float) -> Callable[[dict[str, list[Any]]], None]:
    def edit(columns: dict[str, list[Any]]) -> None:
        obs = np.array(columns["obs"][trajectory], dtype=np.float32)
        obs[step, field] = value
        columns["obs"][trajectory] = obs

    return edit


def _set_act(trajectory: int, step: int, field: int, value: float) -> Callable[[dict[str, list[Any]]], None]:
    def edit(columns: dict[str, list[Any]]) -> None:
        acts = np.array(columns["acts"][trajectory], dtype=np.float32)
        acts[step, field] = value
        columns["acts"][trajectory] = acts

    return edit


def _drop_column(name: str) -> Callable[[dict[str, list[Any]]], None]:
    def edit(columns: dict[str, list[Any]]) -> None:
        del columns[name]

    return edit


def _narrow_obs(columns: dict[str, list[Any]]) -> None:
    columns["obs"] = [np.asarray(obs)[:, :5] for obs in columns["obs"]]


def _drop_last_obs(columns: dict[str, list[Any]]) -> None:
    columns["obs"][1] = np.asarray(columns["obs"][1])[:-1]


def _short_rews(columns: dict[str, list[Any]]) -> None:
    columns["rews"][0] = np.asarray(columns["rews"][0])[:-3]


def _pickled_info(columns: dict[str, list[Any]]) -> None:
    columns["infos"][1][7] = jsonpickle.encode({"outcome": None, "thing": Evil()})


def _array_info(columns: dict[str, list[Any]]) -> None:
    columns["infos"][0][0] = "[1, 2, 3]"


def _short_infos(columns: dict[str, list[Any]]) -> None:
    columns["infos"][0] = columns["infos"][0][:-1]


def _not_a_zip(items: list[Item], folder: Path) -> bytes:
    return b"obs,acts\n1,2\n"


def _traversal(items: list[Item], folder: Path) -> bytes:
    return _zip_members({"../escaped.txt": b"gotcha", "state.json": b"{}"})


def _absolute(items: list[Item], folder: Path) -> bytes:
    return _zip_members({zipfile.ZipInfo("/tmp/escaped.txt"): b"gotcha"})


def _backslash(items: list[Item], folder: Path) -> bytes:
    return _zip_members({"..\\escaped.txt": b"gotcha"})


def _symlink(items: list[Item], folder: Path) -> bytes:
    link = zipfile.ZipInfo("dataset_info.json")
    link.create_system = 3  # unix
    link.external_attr = (stat.S_IFLNK | 0o777) << 16
    return _zip_members({link: b"/etc/passwd"})


def _bomb(items: list[Item], folder: Path) -> bytes:
    return _zip_members({"zeros.bin": bytes(3 * 1024 * 1024)})  # 3 MiB of zeros, a few KiB zipped


def _many_members(items: list[Item], folder: Path) -> bytes:
    return _zip_members({f"file-{i}.txt": b"x" for i in range(20)})


def _random_files(items: list[Item], folder: Path) -> bytes:
    return _zip_members({"notes.txt": b"hello", "data/table.csv": b"a,b\n1,2\n"})


def _empty_dataset(items: list[Item], folder: Path) -> bytes:
    columns: dict[str, list[Any]] = {name: [] for name in ("obs", "acts", "infos", "terminal", "rews")}
    features = datasets.Features(
        {
            "obs": datasets.List(datasets.List(datasets.Value("float32"))),
            "acts": datasets.List(datasets.List(datasets.Value("float32"))),
            "infos": datasets.List(datasets.Value("string")),
            "terminal": datasets.Value("bool"),
            "rews": datasets.List(datasets.Value("float32")),
        }
    )
    return _dataset_zip(folder, columns, features)


def _unsafe_state(items: list[Item], folder: Path) -> bytes:
    serialize.save(folder, _trajectories(items))
    state = json.loads((folder / "state.json").read_text())
    state["_data_files"] = [{"filename": "../../outside.arrow"}]
    (folder / "state.json").write_text(json.dumps(state))
    return _zip_folder(folder)


def _torch_format(items: list[Item], folder: Path) -> bytes:
    serialize.save(folder, _trajectories(items))
    state = json.loads((folder / "state.json").read_text())
    state["_format_type"] = "torch"
    (folder / "state.json").write_text(json.dumps(state))
    return _zip_folder(folder)


class BadUpload(NamedTuple):
    kind: str
    make: Callable[[list[Item], Path], bytes]
    """Makes the upload from two base demos."""
    message: str
    """What the refusal must say (a regex)."""
    task: str | None = None
    """The task the user chose; None: inferred."""


BAD_UPLOADS = [
    BadUpload("not a zip", _not_a_zip, "not a zip archive"),
    BadUpload("path traversal member", _traversal, r"'\.\./escaped\.txt' points outside the upload"),
    BadUpload("absolute path member", _absolute, "'/tmp/escaped.txt' has an absolute path"),
    BadUpload("backslash member", _backslash, "has a backslash in its path"),
    BadUpload("symlink member", _symlink, "is a symbolic link"),
    BadUpload("zip bomb", _bomb, r"extracts to more than 1\.0 MiB.*zip bomb"),
    BadUpload("too many members", _many_members, "has 20 members; the limit is 10"),
    BadUpload("not a dataset", _random_files, "does not hold an imitation dataset"),
    BadUpload("data file outside the upload", _unsafe_state, "unsafe data file '../../outside.arrow'"),
    BadUpload("torch output format", _torch_format, "output format 'torch' is not supported"),
    BadUpload("missing column", _spoil(_drop_column("rews")), "lacks column.* rews"),
    BadUpload("empty dataset", _empty_dataset, "holds no trajectories"),
    BadUpload("obs width matching no task", _spoil(_narrow_obs), "observations have 5 fields, which matches no task"),
    BadUpload(
        "wrong task given",
        _spoil(lambda columns: None),
        "trajectory 0: obs has 8 fields per step but the full task has 12",
        task="full",
    ),
    BadUpload(
        "obs/acts length mismatch",
        _spoil(_drop_last_obs),
        "trajectory 1: obs has .* rows and acts .*one row more",
    ),
    BadUpload(
        "NaN in obs",
        _spoil(_set_obs(1, 5, 0, np.nan)),
        "trajectory 1: obs contain NaN or infinite values",
    ),
    BadUpload(
        "inf in acts",
        _spoil(_set_act(0, 2, 1, np.inf)),
        "trajectory 0: acts contain NaN or infinite values",
    ),
    BadUpload(
        "action outside [-1, 1]",
        _spoil(_set_act(1, 3, 0, 1.5)),
        r"trajectory 1: action 'throttle' is 1\.5 at step 3, outside \[-1, 1\]",
    ),
    BadUpload(
        "obs outside bounds",
        _spoil(_set_obs(0, 4, 2, 12.0)),
        r"trajectory 0: obs field 'area_error' is 12 at step 4, outside its bounds \[-1, 9\]",
    ),
    BadUpload("rews wrong length", _spoil(_short_rews), "trajectory 0: rews has .* entries, expected"),
    BadUpload("infos wrong length", _spoil(_short_infos), "trajectory 0: infos has .* entries, expected"),
    BadUpload("info not a JSON object", _spoil(_array_info), "trajectory 0: info 0 is not a JSON object"),
    BadUpload(
        "jsonpickle py/object info",
        _spoil(_pickled_info),
        "trajectory 1: info 7 holds the jsonpickle tag 'py/object'",
    ),
]


@pytest.mark.parametrize("bad", BAD_UPLOADS, ids=[bad.kind for bad in BAD_UPLOADS])
def test_bad_upload_is_refused_with_a_clear_message(
    recorded: dict[str, list[Item]], tmp_path: Path, workdir: Path, bad: BadUpload
) -> None:
    upload = bad.make(recorded["base"], tmp_path / "built")
    limits = UploadLimits(max_bytes=50 * 1024 * 1024, max_uncompressed_bytes=1024 * 1024, max_members=10)
    with pytest.raises(UploadError, match=bad.message):
        read_upload(upload, bad.task, limits, workdir)
    assert list(workdir.iterdir()) == []
    assert not (tmp_path / "escaped.txt").exists()


def test_upload_over_the_size_limit_is_refused_before_reading(tmp_path: Path) -> None:
    with pytest.raises(UploadError, match=r"the upload is 2\.0 KiB; the limit is 1\.0 KiB"):
        read_upload(bytes(2048), None, UploadLimits(max_bytes=1024), tmp_path / "uploads")
    assert list((tmp_path / "uploads").iterdir()) == []


def test_extraction_refuses_before_writing_anything(tmp_path: Path) -> None:
    """An unsafe member anywhere in the zip stops the extraction before any file is written."""
    upload = _zip_members({"fine.txt": b"ok", "../escaped.txt": b"gotcha"})
    with pytest.raises(UploadError, match="points outside"):
        extract_zip_safely(upload, tmp_path / "dest", LIMITS)
    assert list((tmp_path / "dest").iterdir()) == []
    assert not (tmp_path / "escaped.txt").exists()


def test_upload_limits_default_to_ten_times_the_upload() -> None:
    limits = UploadLimits(max_bytes=1000)
    assert (limits.uncompressed_limit, limits.max_members) == (10_000, 10_000)


def test_exports_and_imports_never_load_torch(tmp_path: Path) -> None:
    """The studio server imports these modules: they must work without importing torch."""
    script = f"""
import sys
from pathlib import Path
import numpy as np
from app.library.demo_files import Demonstration
from app.library.exports import export_imitation, export_lerobot, zip_directory
from app.library.imports import UploadLimits, read_upload
from app.models import Demo
obs = np.zeros((4, 8), dtype=np.float32)
take = Demonstration(obs=obs, acts=np.zeros((3, 2)), rews=np.zeros(3), infos=[{{}}] * 3, terminal=True,
                     timestamps=np.arange(4) / 30, operator_input=np.zeros((3, 0)))
root = Path({str(tmp_path)!r})
out = export_imitation([(Demo(id=1, task="base"), take)], root / "imitation")
export_lerobot([(Demo(id=1, task="base"), take)], root / "lerobot")
archive = zip_directory(out, root / "imitation.zip")
task, takes = read_upload(archive.read_bytes(), None, UploadLimits(), root / "uploads")
assert task == "base" and len(takes) == 1
assert "torch" not in sys.modules, "torch was imported"
"""
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=Path(__file__).parents[2]
    )
    assert result.returncode == 0, result.stderr


# -- corrected policy rollouts: who drove each step ----------------------------------------


def _corrected(item: Item, policy_id: int = 7) -> Item:
    """The take as a policy rollout that the person took over from step 20 to 59."""
    demo, demonstration = item
    flags = np.zeros(len(demonstration), dtype=bool)
    flags[20:60] = True
    rollout = Demonstration(
        obs=demonstration.obs,
        acts=demonstration.acts,
        rews=demonstration.rews,
        infos=demonstration.infos,
        terminal=demonstration.terminal,
        timestamps=demonstration.timestamps,
        operator_input=demonstration.operator_input,
        meta={"policy_id": policy_id},
        intervention=flags,
    )
    return demo, rollout


def test_exports_carry_who_drove_each_step_and_import_it_back(
    recorded: dict[str, list[Item]], tmp_path: Path, workdir: Path
) -> None:
    items = [_corrected(recorded["base"][0]), recorded["base"][1]]  # a corrected rollout, a plain take
    flags = items[0][1].intervention
    assert flags is not None

    # imitation: each step's info says whether the person drove it, and which policy did not.
    out = export_imitation(items, tmp_path / "export")
    loaded = serialize.load(out)
    assert [info["intervention"] for info in loaded[0].infos] == flags.tolist()
    assert {info["policy_id"] for info in loaded[0].infos} == {7}
    assert all("intervention" not in info for info in loaded[1].infos)
    _, demonstrations = read_upload(zip_directory(out, tmp_path / "export.zip").read_bytes(), "base", LIMITS, workdir)
    assert demonstrations[0].intervention is not None
    assert demonstrations[0].intervention.tolist() == flags.tolist()
    assert demonstrations[0].meta["policy_id"] == 7
    assert demonstrations[1].intervention is None and "policy_id" not in demonstrations[1].meta

    # LeRobot: an `intervention` feature, as LeRobot names it; all False for the plain take.
    root = export_lerobot(items, tmp_path / "lerobot")
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["features"]["intervention"] == {"dtype": "bool", "shape": [1], "names": None}
    data = pd.concat(pd.read_parquet(path) for path in sorted((root / "data").rglob("*.parquet")))
    steps = len(items[0][1])
    assert data["intervention"].tolist() == flags.tolist() + [False] * len(items[1][1])
    assert int(data["intervention"][:steps].sum()) == 40


def test_a_rollout_s_flags_must_match_its_steps(recorded: dict[str, list[Item]]) -> None:
    from app.library.demo_files import DemoFileError, decode, encode

    _, rollout = _corrected(recorded["base"][0])
    again = decode(encode(rollout))
    assert again.intervention is not None and again.intervention.tolist() == rollout.intervention.tolist()
    assert again.intervention_share == pytest.approx(40 / len(rollout))
    assert decode(encode(recorded["base"][0][1])).intervention is None  # a take has none
    with pytest.raises(DemoFileError, match="intervention must be"):
        Demonstration(**{**vars(rollout), "intervention": np.ones(3, dtype=bool)})
    for bad in ("seven", True, 0, 2**40):  # 2**40: more than the row's column holds
        with pytest.raises(DemoFileError, match="policy_id"):
            Demonstration(**{**vars(rollout), "meta": {"policy_id": bad}})
