"""The policy registry: a row per trained policy, and its artifacts (data layer: the
worker writes them, the server reads them).

Artifacts live in the studio's storage (`app.core.storage`) under
`policies/policy-<id>/`: `model.zip` (SB3), `policy.onnx` (deterministic action, see
`worker.export`), `contract.json`. The row holds the metrics and each file's name and
sha256 (`artifacts`: `{"onnx": {"file": "policy.onnx", "sha256": ...}, ...}`).

Readiness (`readiness`): whether a policy's evaluation says it is good enough to send
to a robot. The one definition: the API shows it, and deploying a policy that is not
ready needs `force` (`app.robots.deploys`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

from sqlmodel import col, select

from app.core.db import Database
from app.core.storage import Storage, sha256_of_file
from app.core.storage_choice import storage_from_settings
from app.models import Policy

READY_FRAMED_RATE = 0.9
"""A policy is ready when its evaluation frames at least this fraction of its shots
(`metrics["overall"]["framed_rate"]`, robot.evaluation): below it, one real take in
ten or more would have to be shot again."""


class PolicyNotFoundError(LookupError):
    pass


class Readiness(NamedTuple):
    ready: bool
    reason: str
    """Why it is not ready, for the user; empty when it is."""


def readiness(metrics: Mapping[str, Any]) -> Readiness:
    """Whether a policy with these metrics (its row's `metrics`) is ready to deploy."""
    overall = metrics.get("overall")
    if not isinstance(overall, Mapping):  # never evaluated, or its evaluation did not finish
        return Readiness(False, "not evaluated")
    rate = overall.get("framed_rate")
    if isinstance(rate, bool) or not isinstance(rate, int | float) or not math.isfinite(rate):
        # Evaluated before framed shots were scored: its completed rate says nothing of framing.
        return Readiness(False, "no framed rate measured (evaluated before framed shots were scored)")
    if rate < READY_FRAMED_RATE:
        # Floored, so that 89.6% never reads as the 90% it falls short of.
        shown = math.floor(100 * rate + 1e-9)
        return Readiness(False, f"frames {shown}% of evaluation shots, below {READY_FRAMED_RATE:.0%}")
    return Readiness(True, "")


class PolicyRegistry:
    def __init__(self, db: Database, storage: Storage | None = None) -> None:
        self.db = db
        self.storage = storage if storage is not None else storage_from_settings(db.settings)

    @staticmethod
    def prefix(policy_id: int) -> str:
        """The storage folder of the policy's artifacts."""
        return f"policies/policy-{policy_id:06d}/"

    def folder(self, policy_id: int) -> Path:
        """The policy's artifact folder on this machine, with a local storage (tools and
        tests that write artifacts in place); a remote storage has none: `store_artifacts`."""
        path = self.storage.local_path(self.prefix(policy_id).rstrip("/"))
        if path is None:
            raise RuntimeError(f"policy artifacts are in {self.storage.describe()}, not in a folder on this machine")
        return path

    def create(self, **fields: Any) -> Policy:
        with self.db.session() as session:
            policy = Policy(**fields)
            session.add(policy)
            session.commit()
            session.refresh(policy)
            return policy

    def update(self, policy_id: int, **fields: Any) -> Policy:
        policy = self.db.update(Policy, policy_id, fields)
        if policy is None:
            raise PolicyNotFoundError(f"no policy {policy_id}")
        return policy

    def delete(self, policy_id: int) -> None:
        with self.db.session() as session:
            policy = session.get(Policy, policy_id)
            if policy is not None:
                session.delete(policy)
                session.commit()

    def get(self, policy_id: int) -> Policy:
        with self.db.session() as session:
            policy = session.get(Policy, policy_id)
            if policy is None:
                raise PolicyNotFoundError(f"no policy {policy_id}")
            return policy

    def page(
        self, task: str | None = None, algo: str | None = None, limit: int = 100, offset: int = 0
    ) -> tuple[list[Policy], int]:
        from sqlalchemy import func

        with self.db.session() as session:
            query, count = select(Policy), select(func.count()).select_from(Policy)
            for name, value in (("task", task), ("algo", algo)):
                if value is not None:
                    query = query.where(getattr(Policy, name) == value)
                    count = count.where(getattr(Policy, name) == value)
            total = session.exec(count).one()
            rows = session.exec(query.order_by(col(Policy.id).desc()).offset(offset).limit(limit)).all()
            return list(rows), int(total)

    def artifact_key(self, policy_id: int, name: str) -> str:
        """The storage key of one of the policy's artifacts (`model`, `onnx` or `contract`)."""
        policy = self.get(policy_id)
        entry = policy.artifacts.get(name)
        if not entry:
            raise PolicyNotFoundError(f"policy {policy_id} has no {name} artifact")
        return self.prefix(policy_id) + str(entry["file"])

    def artifact(self, policy_id: int, name: str) -> Path:
        """The artifact's file on this machine, with a local storage; with a remote one use
        `read_artifact` or `materialise_artifact` (which work with both)."""
        path = self.storage.local_path(self.artifact_key(policy_id, name))
        if path is None:
            raise RuntimeError(f"policy artifacts are in {self.storage.describe()}, not in a folder on this machine")
        return path

    def read_artifact(self, policy_id: int, name: str) -> bytes:
        return self.storage.read_bytes(self.artifact_key(policy_id, name))

    @contextmanager
    def materialise_artifact(self, policy_id: int, name: str) -> Iterator[Path]:
        """A real file of the artifact, for loaders that want a path (SB3, onnxruntime)."""
        with self.storage.materialise(self.artifact_key(policy_id, name)) as path:
            yield path

    def store_artifacts(self, policy_id: int, files: Mapping[str, Path]) -> dict[str, dict[str, str]]:
        """Put each file (by artifact name) in the policy's folder in the storage; answers the
        row's `artifacts` entries (file name and sha256), to be saved with `update`."""
        entries = {}
        for name, path in files.items():
            self.storage.put_file(self.prefix(policy_id) + path.name, path)
            entries[name] = {"file": path.name, "sha256": sha256_of_file(path)}
        return entries

    def delete_artifacts(self, policy_id: int) -> None:
        self.storage.delete_prefix(self.prefix(policy_id))
