"""The vocabulary every job config is written in: names (tasks, algorithms, dynamics),
bounded field types, and the strict parsing of a config sent as JSON.

Each field's annotation carries its range (pydantic `Field` metadata, which the
dataclasses themselves ignore): a kind's `validate_*_config` checks a config sent to the
studio against them, field by field, before a job is queued. The ranges are sanity
bounds (finite, positive, no more than a machine can hold), not each learner's own
finer rules, which a job that breaks them reports when it fails.
"""

from __future__ import annotations

import json
from dataclasses import fields
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, ConfigDict, Field, TypeAdapter

ALGOS = ("gail", "ppo", "bc", "td3")
TASKS = ("base", "full")
DEMO_ALGOS = frozenset({"gail", "bc"})
"""Algorithms that learn from demonstrations (and so need a dataset version)."""
DYNAMICS = ("kinematic", "bullet")
"""As robot.config.DYNAMICS_NAMES (not imported: this module must stay light)."""
MAX_TIMESTEPS = 1_000_000_000
MAX_ID = 2**31 - 1
"""The largest row id (a 32-bit signed integer, as the database's)."""
STRICT = ConfigDict(extra="forbid")
"""Unknown fields are refused (pydantic reads `__pydantic_config__` on a stdlib dataclass);
the types are checked strictly by `validate_strictly`."""


def one_of(*choices: str) -> AfterValidator:
    """A string field that takes only `choices` (saying which, when it is none of them)."""

    def check(value: str) -> str:
        if value not in choices:
            raise ValueError(f"{value[:64]!r} is not one of {', '.join(choices)}")
        return value

    return AfterValidator(check)


def _start_spec(value: str) -> str:
    from robot.starts import validate_start_spec  # here: robot.starts pulls numpy in

    return validate_start_spec(value)


def _shot_name(value: str) -> str:
    from robot.shots import validate_shot  # here: robot.shots pulls numpy in

    return validate_shot(value)


LearningRate = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
"""A discount, a GAE lambda, a Polyak coefficient."""
Coefficient = Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)]
"""A loss weight, a clip range, a noise scale."""
Count = Annotated[int, Field(ge=1, le=1_000_000)]
"""Steps, epochs, batch sizes, updates: at least one."""
BufferSize = Annotated[int, Field(ge=1, le=100_000_000)]
Steps = Annotated[int, Field(ge=1, le=MAX_TIMESTEPS)]
Seed = Annotated[int, Field(ge=0, le=MAX_ID)]
RowId = Annotated[int, Field(ge=1, le=MAX_ID)]
"""A dataset version's or a policy's id."""
NetArch = Annotated[tuple[Annotated[int, Field(ge=1, le=4096)], ...], Field(max_length=16)]
"""Hidden layer widths: at most 16 layers of at most 4096 units."""
TaskName = Annotated[str, one_of(*TASKS)]
"""base | full"""
Shot = Annotated[str, Field(min_length=1, max_length=16), AfterValidator(_shot_name)]
"""A move of robot.shots: dolly_in, dolly_out, truck_left, truck_right, arc, follow."""
StartSpec = Annotated[str, Field(min_length=1, max_length=16), AfterValidator(_start_spec)]
"""Where episodes start (robot.starts)."""
TorchThreads = Annotated[int, Field(ge=1, le=256)]
"""Threads of the network updates. One: these 64 x 64 networks on minibatches of 64
train faster on one thread than on two (docs/benchmarks.md), and two workers then
share two cores without contention."""


Config = TypeVar("Config")


def validate_strictly(adapter: TypeAdapter[Config], data: dict[str, Any]) -> Config:
    """`data` (JSON-like, nested parts as objects) as the adapter's config, every field
    checked against its type and range, strictly: "8" is no integer, `true` no number, 8.5
    no count, NaN no rate (an integer is a float, as in JSON). Through JSON, so that a
    list is a tuple and a string a choice, as a stored job reads back.

    Raises pydantic.ValidationError naming each bad field by its path (`("ppo",
    "learning_rate")`); the checks of `__post_init__` are reported at the config's root."""
    return adapter.validate_json(json.dumps(data), strict=True)


def values_from_json(kind: type, data: dict[str, Any], nested: dict[str, type]) -> dict[str, Any]:
    """A stored config's fields, its nested parts built as their dataclasses (JSON's lists as
    tuples); unknown keys, at either level, are refused."""
    unknown = set(data) - {f.name for f in fields(kind)}
    if unknown:
        raise ValueError(f"unknown config fields {sorted(unknown)}")
    values = dict(data)
    for name, part_kind in nested.items():
        if name in values and isinstance(values[name], dict):
            sub_unknown = set(values[name]) - {f.name for f in fields(part_kind)}
            if sub_unknown:
                raise ValueError(f"unknown {name} fields {sorted(sub_unknown)}")
            part = {k: tuple(v) if isinstance(v, list) else v for k, v in values[name].items()}
            values[name] = part_kind(**part)
    return values
