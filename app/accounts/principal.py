"""Roles and the principal a request acts as."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Literal


class Role(StrEnum):
    """What a user or token may do; each role can do everything the one before it can."""

    viewer = "viewer"
    """Read: browse demos, datasets, jobs, policies, robots, watch live feeds."""
    operator = "operator"
    """Record (drive the teleop robot), curate, freeze datasets, train, e-stop a robot."""
    admin = "admin"
    """Robots (register, tokens, deploy, run, campaigns), API tokens, users, purge."""

    @property
    def rank(self) -> int:
        return list(Role).index(self)

    def allows(self, needed: Role) -> bool:
        return self.rank >= needed.rank


Via = Literal["session", "token", "local"]


@dataclass(frozen=True)
class Principal:
    """Who a request acts as: a signed-in user, an API token, or (loopback single-user
    mode) the local user of the machine."""

    name: str
    role: Role
    via: Via
    user_id: int | None = None
    token_id: int | None = None
    session_id: int | None = None

    def allows(self, needed: Role) -> bool:
        return self.role.allows(needed)
