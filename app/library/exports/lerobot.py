"""The LeRobot export: a LeRobot v3.0 dataset (parquet data, episode and task tables,
`info.json`, `stats.json`) as lerobot 0.4 writes one, without videos: the dolly's
observations are measured framing values, not images. `info.json` holds every key of
LeRobot's (`create_empty_dataset_info`), `video_files_size_in_mb` included, which its
tools (`split_dataset`, ...) read even without videos; the statistics are LeRobot's
(`lerobot_stats`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from app.library.exports.folders import ExportItem, building, check_dimensions, single_task
from app.library.exports.lerobot_stats import feature_stats, stats_schema
from app.models import DEFAULT_SHOT
from robot.shots import SHOT_TITLES
from robot.spaces import ACTION_FIELDS, OBSERVATION_FIELDS, validate_task

LEROBOT_CODEBASE_VERSION = "v3.0"
LEROBOT_ROBOT_TYPE = "dolly_filming_robot"
LEROBOT_CHUNKS_SIZE = 1000  # files per chunk folder, LeRobot's default
LEROBOT_DATA_FILES_SIZE_MB = 100  # LeRobot's default; one export stays in one file
LEROBOT_VIDEO_FILES_SIZE_MB = 200  # LeRobot's default, written with or without videos (its tools read it)
LEROBOT_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
LEROBOT_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
LEROBOT_TASKS_PATH = "meta/tasks.parquet"
LEROBOT_INFO_PATH = "meta/info.json"
LEROBOT_STATS_PATH = "meta/stats.json"

TASK_DESCRIPTIONS: dict[str, str] = {
    "base": "dolly-in, base control",
    "full": "dolly-in, full control",
}
"""LeRobot's natural-language task of each studio task's dolly-in (what language-conditioned
policies read); the other shots are described by `task_description`."""


def task_description(task: str, shot: str = DEFAULT_SHOT) -> str:
    """LeRobot's task of a demo: its shot and control, e.g. "truck right, full control"."""
    if shot == DEFAULT_SHOT:
        return TASK_DESCRIPTIONS[task]
    return f"{SHOT_TITLES[shot].lower()}, {task} control"


def _feature(dtype: str, size: int, names: Sequence[str] | None = None) -> dict[str, Any]:
    return {"dtype": dtype, "shape": [size], "names": list(names) if names is not None else None}


LEROBOT_FRAME_COLUMNS = (
    "observation.state",
    "action",
    "next.reward",
    "next.done",
    "intervention",
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
)
"""The data parquet's columns, in order (the same for both tasks; only the widths differ)."""


def lerobot_features(task: str) -> dict[str, dict[str, Any]]:
    """`info.json`'s features of a task's export, in the data parquet's column order."""
    observation_names = OBSERVATION_FIELDS[validate_task(task)]
    action_names = ACTION_FIELDS[task]
    return {
        "observation.state": _feature("float32", len(observation_names), observation_names),
        "action": _feature("float32", len(action_names), action_names),
        "next.reward": _feature("float32", 1),
        "next.done": _feature("bool", 1),
        "intervention": _feature("bool", 1),
        "timestamp": _feature("float32", 1),
        "frame_index": _feature("int64", 1),
        "episode_index": _feature("int64", 1),
        "index": _feature("int64", 1),
        "task_index": _feature("int64", 1),
    }


def _vector_column(rows: np.ndarray, dtype: Any) -> Any:
    """A fixed-size-list column, the arrow type of LeRobot's 1-D features (`Sequence(length=n)`)."""
    width = rows.shape[1]
    return pa.FixedSizeListArray.from_arrays(pa.array(rows.reshape(-1), type=dtype), width)


def _task_list(items: Sequence[ExportItem], task: str) -> list[str]:
    """The export's LeRobot tasks, one per shot among the demos, in the order first met."""
    return list(dict.fromkeys(task_description(task, demo.shot) for demo, _ in items))


def _frames(items: Sequence[ExportItem], fps: int, tasks: Sequence[str]) -> dict[str, np.ndarray]:
    """One row per action step of every demo: LeRobot pairs each action with the
    observation it was chosen from, so each demo's final observation has no frame.
    `tasks`: the export's task list (`_task_list`); each frame's `task_index` is its
    demo's shot's place in it."""
    parts: dict[str, list[np.ndarray]] = {name: [] for name in LEROBOT_FRAME_COLUMNS}
    offset = 0
    for episode_index, (demo, demonstration) in enumerate(items):
        steps = len(demonstration)
        task_index = tasks.index(task_description(demo.task, demo.shot))
        frame_index = np.arange(steps, dtype=np.int64)
        done = np.zeros(steps, dtype=bool)
        done[-1] = bool(demonstration.terminal)  # truncated takes never say done
        parts["observation.state"].append(demonstration.obs[:-1].astype(np.float32))
        parts["action"].append(demonstration.acts.astype(np.float32))
        parts["next.reward"].append(demonstration.rews.astype(np.float32))
        parts["next.done"].append(done)
        # LeRobot's name for a step the person drove (HIL-SERL); all False for a plain take.
        flags = demonstration.intervention
        parts["intervention"].append(np.zeros(steps, dtype=bool) if flags is None else flags.astype(bool))
        parts["timestamp"].append((frame_index / fps).astype(np.float32))  # seconds since the take began
        parts["frame_index"].append(frame_index)
        parts["episode_index"].append(np.full(steps, episode_index, dtype=np.int64))
        parts["index"].append(offset + frame_index)
        parts["task_index"].append(np.full(steps, task_index, dtype=np.int64))
        offset += steps
    return {name: np.concatenate(values) for name, values in parts.items()}


def _data_table(frames: dict[str, np.ndarray]) -> Any:
    columns = {}
    for name, values in frames.items():
        if values.ndim == 2:
            columns[name] = _vector_column(values, pa.float32())
        else:
            columns[name] = pa.array(values)
    return pa.table(columns)


def _episodes_table(
    items: Sequence[ExportItem], frames: dict[str, np.ndarray], task: str, features: dict[str, dict[str, Any]]
) -> Any:
    """LeRobot's episode index (where each episode's frames are), plus the studio's metadata."""
    rows: list[dict[str, Any]] = []
    start = 0
    for episode_index, (demo, demonstration) in enumerate(items):
        stop = start + len(demonstration)
        row: dict[str, Any] = {
            "episode_index": episode_index,
            "tasks": [task_description(task, demo.shot)],
            "length": len(demonstration),
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": stop,  # exclusive
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "demo_id": demo.id,
            "tags": [tag.name for tag in demo.tags],
            "rating": demo.rating,
            "operator": demo.operator,
            "start": demo.start,
            "shot": demo.shot,
            "success": bool(demo.success),
        }
        for name in features:  # LeRobot's statistics of every feature, over this episode's frames
            for stat, value in feature_stats(frames[name][start:stop]).items():
                row[f"stats/{name}/{stat}"] = value
        rows.append(row)
        start = stop
    schema_fields = [
        ("episode_index", pa.int64()),
        ("tasks", pa.list_(pa.string())),
        ("length", pa.int64()),
        ("data/chunk_index", pa.int64()),
        ("data/file_index", pa.int64()),
        ("dataset_from_index", pa.int64()),
        ("dataset_to_index", pa.int64()),
        ("meta/episodes/chunk_index", pa.int64()),
        ("meta/episodes/file_index", pa.int64()),
        ("demo_id", pa.int64()),
        ("tags", pa.list_(pa.string())),
        ("rating", pa.int64()),  # null when unrated
        ("operator", pa.string()),
        ("start", pa.string()),
        ("shot", pa.string()),
        ("success", pa.bool_()),
    ]
    for name, feature in features.items():
        schema_fields += stats_schema(name, feature["dtype"])
    return pa.Table.from_pylist(rows, schema=pa.schema(schema_fields))


def export_lerobot(items: Sequence[ExportItem], out_dir: Path, fps: int = 30) -> Path:
    """Write the demos, in order, as a LeRobot v3.0 dataset at `out_dir`.

    Layout (all in chunk 0, file 0: an export of studio demos is far below LeRobot's
    100 MB file size):

        meta/info.json                             format, fps, features, counts
        meta/stats.json                            min/max/mean/std/count and the quantiles
                                                   q01..q99 of every feature (`lerobot_stats`)
        meta/tasks.parquet                         task string (index "task") -> task_index,
                                                   one task per shot ("truck right, full control")
        meta/episodes/chunk-000/file-000.parquet   one row per episode, with the studio's
                                                   demo_id, tags, rating, operator, start, shot, success
        data/chunk-000/file-000.parquet            one row per action step

    `fps` is the control rate the demos were recorded at (the env's 30 Hz); frame
    timestamps are `frame_index / fps`.
    """
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    task = single_task(items)
    for demo, demonstration in items:
        check_dimensions(demo, demonstration, task)
    task_list = _task_list(items, task)
    frames = _frames(items, fps, task_list)
    total_frames = len(frames["index"])
    features = lerobot_features(task)
    info = {
        "codebase_version": LEROBOT_CODEBASE_VERSION,
        "robot_type": LEROBOT_ROBOT_TYPE,
        "total_episodes": len(items),
        "total_frames": total_frames,
        "total_tasks": len(task_list),
        "chunks_size": LEROBOT_CHUNKS_SIZE,
        "data_files_size_in_mb": LEROBOT_DATA_FILES_SIZE_MB,
        "video_files_size_in_mb": LEROBOT_VIDEO_FILES_SIZE_MB,
        "fps": fps,
        "splits": {"train": f"0:{len(items)}"},
        "data_path": LEROBOT_DATA_PATH,
        "video_path": None,  # no camera streams in these demos
        "features": features,
    }
    stats = {name: feature_stats(frames[name]) for name in features}
    tasks = pd.DataFrame({"task_index": range(len(task_list))}, index=pd.Index(task_list, name="task"))
    with building(out_dir) as tmp:
        data_path = tmp / LEROBOT_DATA_PATH.format(chunk_index=0, file_index=0)
        episodes_path = tmp / LEROBOT_EPISODES_PATH.format(chunk_index=0, file_index=0)
        for path in (data_path, episodes_path):
            path.parent.mkdir(parents=True)
        pq.write_table(_data_table(frames), data_path)
        pq.write_table(_episodes_table(items, frames, task, features), episodes_path)
        tasks.to_parquet(tmp / LEROBOT_TASKS_PATH)
        (tmp / LEROBOT_INFO_PATH).write_text(json.dumps(info, indent=4) + "\n")
        (tmp / LEROBOT_STATS_PATH).write_text(json.dumps(stats, indent=4) + "\n")
    return out_dir
