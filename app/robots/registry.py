"""The robot registry: robots, their tokens, what they can do and what is deployed on them.

A token is `secrets.token_urlsafe(32)` (256 random bits), shown once when it is made;
the row keeps only its sha256. The agent sends it as `Authorization: Bearer <token>`;
the row is found by the hash (an index lookup), and the match is confirmed with
`hmac.compare_digest` so that the comparison itself leaks nothing through its timing.
Rotating replaces the hash (the old token stops working at once); revoking keeps the
hash but marks it revoked, so the robot is refused until its token is rotated.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlmodel import col, select

from app.core.db import Database
from app.library.demos import ConflictError, NotFoundError
from app.models import DeployState, Robot, RobotBackend, utc_now

TOKEN_BYTES = 32


class RobotNotFoundError(NotFoundError):
    """No such robot: the API answers 404."""


class RobotConflictError(ConflictError):
    """The robot's state does not allow this (offline, busy, nothing ready): the API answers 409."""


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def new_token() -> str:
    return secrets.token_urlsafe(TOKEN_BYTES)


class RobotRegistry:
    def __init__(self, db: Database) -> None:
        self.db = db

    # -- robots --------------------------------------------------------------------------
    def create(self, name: str, backend: RobotBackend | str) -> tuple[Robot, str]:
        """A new robot and its token (the only time the token is seen)."""
        backend = RobotBackend(backend)
        token = new_token()
        with self.db.session() as session:
            if session.exec(select(Robot).where(Robot.name == name)).first() is not None:
                raise RobotConflictError(f"a robot named {name!r} exists already")
            robot = Robot(name=name, backend=backend.value, token_hash=hash_token(token))
            session.add(robot)
            try:
                session.commit()
            except IntegrityError:  # a concurrent create of the same name won the race
                raise RobotConflictError(f"a robot named {name!r} exists already") from None
            session.refresh(robot)
            return robot, token

    def register(self, name: str, backend: RobotBackend | str) -> tuple[Robot, str]:
        """The robot `name` with a fresh token: created if new, re-keyed if registered
        (what `dolly up` does for its twin, and `dolly agent --register`)."""
        existing = [robot for robot in self.all() if robot.name == name]
        if existing and existing[0].id is not None:
            return self.rotate(existing[0].id)
        try:
            return self.create(name, backend)
        except RobotConflictError:  # another process registered it since: re-key that one
            return self.register(name, backend)

    def get(self, robot_id: int) -> Robot:
        with self.db.session() as session:
            robot = session.get(Robot, robot_id)
            if robot is None:
                raise RobotNotFoundError(f"no robot {robot_id}")
            return robot

    def all(self) -> list[Robot]:
        with self.db.session() as session:
            return list(session.exec(select(Robot).order_by(col(Robot.id))).all())

    def update(self, robot_id: int, **fields: Any) -> Robot:
        robot = self.db.update(Robot, robot_id, fields)  # None also when deleted meanwhile
        if robot is None:
            raise RobotNotFoundError(f"no robot {robot_id}")
        return robot

    def delete(self, robot_id: int) -> None:
        """Delete the robot; its runs go with it (the foreign key cascades)."""
        with self.db.session() as session:
            robot = session.get(Robot, robot_id)
            if robot is None:
                raise RobotNotFoundError(f"no robot {robot_id}")
            session.delete(robot)
            session.commit()

    # -- tokens --------------------------------------------------------------------------
    def authenticate(self, token: str | None) -> Robot | None:
        """The robot whose token this is, if it is not revoked; None otherwise."""
        if not token:
            return None
        digest = hash_token(token)
        with self.db.session() as session:
            robot = session.exec(select(Robot).where(Robot.token_hash == digest)).first()
        if robot is None or not hmac.compare_digest(robot.token_hash, digest) or robot.token_revoked_at is not None:
            return None
        return robot

    def verify(self, robot_id: int, token: str | None) -> bool:
        """Is `token` robot `robot_id`'s current, unrevoked token?"""
        if not token:
            return False
        with self.db.session() as session:
            robot = session.get(Robot, robot_id)
        if robot is None or robot.token_revoked_at is not None:
            return False
        return hmac.compare_digest(robot.token_hash, hash_token(token))

    def rotate(self, robot_id: int) -> tuple[Robot, str]:
        """A new token for the robot (also lifts a revocation); the old one stops working."""
        token = new_token()
        robot = self.update(robot_id, token_hash=hash_token(token), token_created_at=utc_now(), token_revoked_at=None)
        return robot, token

    def revoke(self, robot_id: int) -> Robot:
        robot = self.get(robot_id)
        if robot.token_revoked_at is not None:
            return robot
        return self.update(robot_id, token_revoked_at=utc_now())

    # -- what the agent says -------------------------------------------------------------
    def set_deploy(self, robot_id: int, policy_id: int | None, status: DeployState, reason: str = "") -> Robot:
        return self.update(robot_id, deployed_policy_id=policy_id, deploy_status=status.value, deploy_reason=reason)
