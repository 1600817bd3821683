"""Where an export is written: a folder built aside and renamed into place when complete, so
a failure part-way never leaves a half-written export where a reader would find it, and the
zip that carries a folder as one download. Also the checks every export makes of its demos.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path

from app.library.demo_files import Demonstration
from app.models import Demo
from robot.spaces import ACTION_FIELDS, OBSERVATION_FIELDS, validate_task

ExportItem = tuple[Demo, Demonstration]
"""One demo of an export: its row and its recording."""


def single_task(items: Sequence[ExportItem]) -> str:
    """The one task all items share: an export is one observation and action space."""
    if not items:
        raise ValueError("nothing to export: no demos given")
    tasks = sorted({demo.task for demo, _ in items})
    if len(tasks) != 1:
        raise ValueError(f"an export holds demos of one task, got {', '.join(tasks)}")
    return validate_task(tasks[0])


def check_dimensions(demo: Demo, demonstration: Demonstration, task: str) -> None:
    obs_dim, act_dim = len(OBSERVATION_FIELDS[task]), len(ACTION_FIELDS[task])
    if demonstration.obs.shape[1] != obs_dim or demonstration.acts.shape[1] != act_dim:
        raise ValueError(
            f"demo {demo.id} has obs width {demonstration.obs.shape[1]} and action width "
            f"{demonstration.acts.shape[1]}; task {task!r} has {obs_dim} and {act_dim}"
        )
    if len(demonstration) == 0:
        raise ValueError(f"demo {demo.id} has no steps")


@contextlib.contextmanager
def building(out_dir: Path) -> Iterator[Path]:
    """A fresh sibling folder to write into, renamed to `out_dir` if the block succeeds."""
    out_dir = Path(out_dir)
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ValueError(f"{out_dir} exists and is not an empty directory")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.with_name(f".{out_dir.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    tmp.mkdir()
    try:
        yield tmp
        tmp.replace(out_dir)  # rename(2) may replace an empty directory
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def zip_directory(src_dir: Path, zip_path: Path) -> Path:
    """Zip (deflated) the files under `src_dir`, named relative to it, into `zip_path`.

    Written to a temporary name beside `zip_path` and renamed over it, so a download
    never sees a half-written archive. Symlinks are refused rather than followed: an
    export must not carry files from outside its folder.
    """
    src_dir = Path(src_dir)
    if not src_dir.is_dir():
        raise ValueError(f"{src_dir} is not a directory")
    files: list[Path] = []
    for path in sorted(src_dir.rglob("*")):  # listed before the archive exists, so never in it
        if path.is_symlink():
            raise ValueError(f"refusing to zip symlink {path}")
        if path.is_file():
            files.append(path)
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = zip_path.with_name(f".{zip_path.name}.{os.getpid()}.{uuid.uuid4().hex}.tmp")
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for path in files:
                archive.write(path, arcname=path.relative_to(src_dir).as_posix())
        with tmp.open("rb") as handle:
            os.fsync(handle.fileno())
        tmp.replace(zip_path)
    finally:
        tmp.unlink(missing_ok=True)
    return zip_path
