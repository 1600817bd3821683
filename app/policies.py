"""The policy registry: a row per trained policy, and its folder of artifacts (data layer:
the worker writes it, the server reads it).

`data/policies/<id>/`: `model.zip` (SB3), `policy.onnx` (deterministic action, see
`worker.export`), `contract.json`. The row holds the metrics and each file's sha256.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlmodel import col, select

from app.core.db import Database
from app.models import Policy


class PolicyNotFoundError(LookupError):
    pass


class PolicyRegistry:
    def __init__(self, db: Database) -> None:
        self.db = db
        self.root = db.settings.data_dir / "policies"

    def folder(self, policy_id: int) -> Path:
        return self.root / f"policy-{policy_id:06d}"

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

    def artifact(self, policy_id: int, name: str) -> Path:
        """The path of one of the policy's artifacts (`model`, `onnx` or `contract`)."""
        policy = self.get(policy_id)
        entry = policy.artifacts.get(name)
        if not entry:
            raise PolicyNotFoundError(f"policy {policy_id} has no {name} artifact")
        return self.folder(policy_id) / entry["file"]
