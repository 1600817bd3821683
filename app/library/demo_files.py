"""Demo files: one NumPy `.npz` archive per demonstration, written atomically.

The content is imitation's `TrajectoryWithRew` (obs T+1, acts T, rews T, infos T,
terminal) plus what the studio knows of the take: a timestamp per observation and the
operator's raw input per step. The format (`docs/data.md`):

| key | dtype, shape | meaning |
| --- | --- | --- |
| `obs` | float32 (T+1, obs_dim) | observations, the first one after reset |
| `acts` | float32 (T, act_dim) | actions sent to the env |
| `rews` | float64 (T,) | handcrafted reward of each step |
| `terminal` | bool () | the episode ended (success or failure), not cut short |
| `timestamps` | float64 (T+1,) | seconds since the take began, one per observation |
| `operator_input` | float32 (T, K) | raw controls per step (sticks, buttons; K may be 0) |
| `infos` | uint8 (bytes) | UTF-8 JSON list of T info dicts |
| `meta` | uint8 (bytes) | UTF-8 JSON object: format version, task, start, operator, input fields |
| `intervention` | bool (T,), optional | a policy rollout: True where the person drove the step |

A policy rollout that the person took over at times also has `policy_id` in `meta`. A
take the person drove alone has no `intervention` key; older files read as such.

Loaded with `allow_pickle=False`: nothing in a demo file can run code. The library
stores them through `app.core.storage` (key `demos/demo-<id>.npz`): in a folder they are
written to a temporary name in the same folder, fsynced, renamed over the target and
the folder fsynced, so a crash leaves either the old file or the new one, never half;
in an S3 store each write is a single PUT.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.core.storage import write_file_atomically
from app.models import MAX_ROW_ID

FORMAT_VERSION = 1
ARRAY_KEYS = ("obs", "acts", "rews", "terminal", "timestamps", "operator_input")


def is_policy_id(value: object) -> bool:
    """A value a demo row's `policy_id` column can hold (an integer, not a bool, in range)."""
    return isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= MAX_ROW_ID


class DemoFileError(ValueError):
    """A demo file (or upload) that is not a valid demonstration."""


@dataclass
class Demonstration:
    """One take, as imitation's TrajectoryWithRew plus timestamps and raw operator input."""

    obs: np.ndarray
    acts: np.ndarray
    rews: np.ndarray
    infos: list[dict[str, Any]]
    terminal: bool
    timestamps: np.ndarray
    operator_input: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    intervention: np.ndarray | None = None
    """A policy rollout's flags, one per step: True where the person took over. None for a
    take the person drove alone."""

    def __post_init__(self) -> None:
        self.obs = np.asarray(self.obs, dtype=np.float32)
        self.acts = np.asarray(self.acts, dtype=np.float32)
        self.rews = np.asarray(self.rews, dtype=np.float64)
        self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
        self.operator_input = np.asarray(self.operator_input, dtype=np.float32)
        if self.operator_input.ndim == 1 and self.operator_input.size == 0:
            self.operator_input = self.operator_input.reshape(len(self.acts), 0)
        steps = len(self.acts)
        if self.obs.ndim != 2 or self.acts.ndim != 2:
            raise DemoFileError("obs and acts must be 2-D arrays (steps, fields)")
        if self.obs.shape[0] != steps + 1:
            raise DemoFileError(f"obs must have one row more than acts: {self.obs.shape[0]} vs {steps}")
        if self.rews.shape != (steps,):
            raise DemoFileError(f"rews must have shape ({steps},), got {self.rews.shape}")
        if len(self.infos) != steps:
            raise DemoFileError(f"infos must have {steps} entries, got {len(self.infos)}")
        if self.timestamps.shape != (steps + 1,):
            raise DemoFileError(f"timestamps must have shape ({steps + 1},), got {self.timestamps.shape}")
        if self.operator_input.ndim != 2 or self.operator_input.shape[0] != steps:
            raise DemoFileError(f"operator_input must have {steps} rows, got {self.operator_input.shape}")
        if self.intervention is not None:
            flags = np.asarray(self.intervention)
            if flags.shape != (steps,) or flags.dtype != np.bool_:
                raise DemoFileError(f"intervention must be {steps} booleans, got {flags.dtype} {flags.shape}")
            self.intervention = flags
        policy_id = self.meta.get("policy_id")
        if policy_id is not None and not is_policy_id(policy_id):
            raise DemoFileError(f"meta policy_id must be a policy id (1 to {MAX_ROW_ID}), got {policy_id!r}")

    def __len__(self) -> int:
        return len(self.acts)

    @property
    def intervention_share(self) -> float | None:
        """The share of steps the person drove in a policy rollout; None for a plain take."""
        if self.intervention is None:
            return None
        return float(self.intervention.mean()) if len(self.intervention) else 0.0

    def to_imitation(self) -> Any:
        """imitation's `TrajectoryWithRew` (imports imitation, and so torch, on first use)."""
        from imitation.data.types import TrajectoryWithRew

        return TrajectoryWithRew(
            obs=self.obs,
            acts=self.acts,
            infos=np.array(self.infos, dtype=object),
            terminal=self.terminal,
            rews=self.rews.astype(np.float32),
        )


def _json_bytes(value: Any) -> np.ndarray:
    return np.frombuffer(json.dumps(value, separators=(",", ":"), allow_nan=False).encode(), dtype=np.uint8)


def encode(demo: Demonstration) -> bytes:
    """The demo's file content (an uncompressed-arrays, deflated-zip .npz)."""
    meta = {"format_version": FORMAT_VERSION, **demo.meta}
    arrays: dict[str, np.ndarray] = {
        "obs": demo.obs,
        "acts": demo.acts,
        "rews": demo.rews,
        "terminal": np.array(bool(demo.terminal)),
        "timestamps": demo.timestamps,
        "operator_input": demo.operator_input,
        "infos": _json_bytes(demo.infos),
        "meta": _json_bytes(meta),
    }
    if demo.intervention is not None:
        arrays["intervention"] = demo.intervention
    buffer = io.BytesIO()
    np.savez_compressed(buffer, allow_pickle=False, **arrays)
    return buffer.getvalue()


def decode(content: bytes) -> Demonstration:
    """Parse demo file content; anything malformed raises DemoFileError."""
    try:
        with np.load(io.BytesIO(content), allow_pickle=False) as archive:
            missing = {*ARRAY_KEYS, "infos", "meta"} - set(archive.files)
            if missing:
                raise DemoFileError(f"demo file lacks {sorted(missing)}")
            arrays = {key: archive[key] for key in ARRAY_KEYS}
            intervention = archive["intervention"] if "intervention" in archive.files else None
            infos = json.loads(archive["infos"].tobytes().decode())
            meta = json.loads(archive["meta"].tobytes().decode())
    except DemoFileError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, UnicodeDecodeError) as error:
        raise DemoFileError(f"not a demo file: {error}") from error
    if not isinstance(infos, list) or not isinstance(meta, dict):
        raise DemoFileError("demo file infos must be a list and meta an object")
    return Demonstration(
        obs=arrays["obs"],
        acts=arrays["acts"],
        rews=arrays["rews"],
        infos=infos,
        terminal=bool(arrays["terminal"]),
        timestamps=arrays["timestamps"],
        operator_input=arrays["operator_input"],
        meta=meta,
        intervention=intervention,
    )


def sha256_of(content: bytes) -> str:
    return hashlib.sha256(content).hexdigest()


def write_atomically(path: Path, content: bytes) -> None:
    """Write `content` to `path` so that a crash leaves the old file or the new one."""
    write_file_atomically(path, content)


def save(path: Path, demo: Demonstration) -> tuple[str, int]:
    """Write the demo to `path` atomically; returns its sha256 and size in bytes."""
    content = encode(demo)
    write_atomically(path, content)
    return sha256_of(content), len(content)


def load(path: Path, expected_sha256: str | None = None) -> Demonstration:
    return decode_checked(path.read_bytes(), expected_sha256, path.name)


def decode_checked(content: bytes, expected_sha256: str | None, name: str) -> Demonstration:
    """`decode`, after checking the content against the sha256 its row recorded (if given)."""
    if expected_sha256 is not None and sha256_of(content) != expected_sha256:
        raise DemoFileError(f"{name} does not match its recorded sha256: the file was changed")
    return decode(content)
