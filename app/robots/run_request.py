"""What a run is asked to be, and whether a robot can start it where asked.

A value shared by the routes, the runs (`app.robots.run_control`) and the campaigns
(`app.robots.campaign`); it depends on none of them, so that none depends on another
through it.
"""

from __future__ import annotations

from dataclasses import dataclass

from robot.starts import CANONICAL_STARTS


@dataclass(frozen=True)
class RunRequest:
    start: str = "P3"
    seed: int | None = None
    max_seconds: float = 60.0
    realtime: bool = True
    frame_hz: float = 10.0


def same_start(start: str, offered: list[str]) -> bool:
    """Whether a robot offering the starts `offered` starts from `start` (by its name or its canonical one)."""
    return start in offered or CANONICAL_STARTS.get(start) in offered
