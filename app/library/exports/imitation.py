"""The imitation export: the HuggingFace `datasets` directory that imitation 1.0.1's
`imitation.data.serialize.save` writes and `serialize.load` reads back as
`TrajectoryWithRew`s. Written here with `datasets` directly, never through imitation:
importing `imitation.data` imports torch, which the studio server must not load.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import datasets
import jsonpickle
import numpy as np

from app.library.exports.folders import ExportItem, building, check_dimensions, single_task
from app.models import DEFAULT_SHOT


def _imitation_features() -> Any:
    """The column types imitation's own `save` produces for float32 `TrajectoryWithRew`s.

    Given explicitly so that the stored types never depend on what `datasets` infers:
    obs and acts float32 as recorded, rews float32 as imitation stores them.
    """
    return datasets.Features(
        {
            "obs": datasets.List(datasets.List(datasets.Value("float32"))),
            "acts": datasets.List(datasets.List(datasets.Value("float32"))),
            "infos": datasets.List(datasets.Value("string")),
            "terminal": datasets.Value("bool"),
            "rews": datasets.List(datasets.Value("float32")),
        }
    )


def _plain_json(value: Any, what: str) -> Any:
    """`value` as plain JSON data: tuples become lists, shared objects become copies.

    jsonpickle, which imitation uses for infos, writes tuples and objects met twice as
    `py/tuple` and `py/id` tags; after this round trip it writes plain JSON, which any
    reader (the studio's own import among them) can parse without jsonpickle.
    """
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as error:
        raise ValueError(f"{what} is not plain JSON data: {error}") from error


def export_imitation(items: Sequence[ExportItem], out_dir: Path) -> Path:
    """Write the demos, in order, as an imitation 1.0.1 trajectory dataset at `out_dir`.

    `imitation.data.serialize.load(out_dir)` gives one `TrajectoryWithRew` per demo with
    the demo's obs, acts, infos and terminal, and its rews cast to float32 (imitation's
    reward dtype). Note that imitation hands the arrays back as float64 NumPy arrays: the
    float32 values convert exactly, so casting them back to float32 gives the originals.
    """
    task = single_task(items)
    columns: dict[str, list[Any]] = {"obs": [], "acts": [], "infos": [], "terminal": [], "rews": []}
    for demo, demonstration in items:
        check_dimensions(demo, demonstration, task)
        infos = _plain_json(demonstration.infos, f"demo {demo.id}'s infos")
        if demo.shot != DEFAULT_SHOT:  # imitation has no per-trajectory field: every step names the shot
            infos = [{**info, "shot": demo.shot} for info in infos]
        if demonstration.intervention is not None:  # a corrected rollout: who drove each step
            policy_id = demonstration.meta.get("policy_id")
            infos = [
                {**info, "intervention": bool(flag), "policy_id": policy_id}
                for info, flag in zip(infos, demonstration.intervention, strict=True)
            ]
        columns["obs"].append(demonstration.obs.astype(np.float32))
        columns["acts"].append(demonstration.acts.astype(np.float32))
        # Encoded as imitation's `trajectories_to_dict` does, one string per step. On plain
        # JSON (string keys) keys=True writes the same text as imitation's keys=False, without
        # jsonpickle 4's deprecation warning about that default.
        columns["infos"].append([jsonpickle.encode(info, keys=True) for info in infos])
        columns["terminal"].append(bool(demonstration.terminal))
        columns["rews"].append(demonstration.rews.astype(np.float32))
    with building(out_dir) as tmp, _quiet_datasets():
        dataset = datasets.Dataset.from_dict(columns, features=_imitation_features())
        dataset.save_to_disk(str(tmp))
    return out_dir


@contextlib.contextmanager
def _quiet_datasets() -> Iterator[None]:
    """No `datasets` progress bars in the server's logs while an export is written."""
    was_disabled = datasets.are_progress_bars_disabled()
    datasets.disable_progress_bars()
    try:
        yield
    finally:
        if not was_disabled:
            datasets.enable_progress_bars()
