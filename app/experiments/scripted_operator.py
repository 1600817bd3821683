"""The scripted expert as the filmmaker watching a rollout: it takes over when the shot
goes wrong and hands back once it is right again.

It sees what the Capture page shows (the last step's telemetry: framing errors in frame
units, the outcome) and moves a virtual pad: the expert's action (`robot.expert`, acting
on the observation as it would have driven) becomes stick positions through the studio's
mapping (`axes_for_action`), and the dead-man is held while it drives. Fed to a
`TeleopSession` with `handle(InputMessage)` and `tick()`, it takes the path a browser's
pad takes, rate limiting and all: `dolly experiment takeover` uses it as the person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.teleop import protocol as p
from app.teleop.mapping import StickMapping, axes_for_action
from robot.config import TaskConfig
from robot.expert import DEFAULT_OPERATOR, ScriptedExpert

DEADMAN_BUTTONS = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""LB held (the standard mapping's button 4)."""
RELEASED_BUTTONS = [0.0] * 6


@dataclass(frozen=True)
class TakeoverRule:
    """When the filmmaker grabs the pad, and when they let go.

    A filmmaker lets a policy that is already fixing the shot go on (from a start where
    the subject is off-centre, every policy begins far off): only an error that is large
    and not shrinking is taken over.

    The framing error is measured against the framed-shot window (docs/task.md): 1.0 is
    the subject at its edge (12 frame units off in x, or 8 in y). Taking over above
    `take_over_at` (before the shot is lost, as a filmmaker would) and handing back below
    `hand_back_at` (hysteresis) keeps the hand-overs few and long, as a person's are; a
    lost subject is always taken over, and so is a robot that stopped short of the shot
    (`stall_steps`). The defaults were chosen by `dolly experiment
    takeover` (docs/results.md): taking over only at the window's edge (1.0) corrects too
    late for the shot's end to be framed."""

    take_over_at: float = 0.6
    hand_back_at: float = 0.25
    min_steps: int = 30
    """Once taken over, drive at least this many steps (a second) before handing back."""
    grace_steps: int = 45
    """The first steps of a shot (1.5 s) are the policy's whatever the error (unless the
    subject is lost): every start puts the subject off-centre, and a policy needs a moment
    to turn to it, as a filmmaker knows."""
    patience_steps: int = 10
    """A policy that is bringing the error down is left to it: the operator takes over only
    when the error is no smaller than it was this many steps (a third of a second) ago."""
    stall_steps: int = 30
    """A robot standing still short of the shot's size for this long (a second) has
    stalled, however well framed: taken over too, to finish the approach. (BC policies
    can settle a hair short of the target size and wait there until the episode's time
    runs out: the first runs of the experiment saw a round of ten such timeouts that
    the framing rule alone never took over.)"""
    stall_speed_m_s: float = 0.02
    """Slower than this is standing still."""


def framing_error(telemetry: p.Telemetry, config: TaskConfig | None = None) -> float:
    """How far the subject is from framed: 0 centred, 1 at the framed window's edge."""
    if not telemetry.framing.visible:
        return math.inf
    targets = (config or TaskConfig()).targets
    return max(
        abs(telemetry.errors.x) / targets.framed_x_tolerance, abs(telemetry.errors.y) / targets.framed_y_tolerance
    )


class ScriptedOperator:
    """One rollout's filmmaker: `input_for` the next pad state, from what the page shows."""

    def __init__(
        self,
        task: str,
        mapping: StickMapping | None = None,
        rule: TakeoverRule | None = None,
        operator: str = DEFAULT_OPERATOR,
        seed: int | None = None,
    ) -> None:
        self.task = task
        self.mapping = mapping or StickMapping()
        self.rule = rule or TakeoverRule()
        self.expert = ScriptedExpert(task, operator, seed=seed)
        self.config = TaskConfig()
        self.driving = False
        self._driven_for = 0
        self._errors: list[float] = []
        self._still_for = 0
        self.takeovers = 0

    def input_for(self, telemetry: p.Telemetry | None, observation: np.ndarray, t_ms: float) -> p.InputMessage:
        # The expert watches every step, driving or not, so that it takes over with a
        # sense of the motion (its PD terms), as a person watching would.
        action = self.expert.act(np.asarray(observation, dtype=np.float32))
        if telemetry is not None:
            error = framing_error(telemetry, self.config)
            self._errors.append(error)
            patience = self.rule.patience_steps
            # Too soon to tell whether it is improving: wait (a lost subject is taken over).
            before = self._errors[-1 - patience] if len(self._errors) > patience else math.inf
            settled = len(self._errors) > self.rule.grace_steps or math.isinf(error)
            short_and_still = telemetry.errors.area < 0 and abs(telemetry.speed_m_s) < self.rule.stall_speed_m_s
            self._still_for = self._still_for + 1 if short_and_still else 0
            drifting = error > self.rule.take_over_at and error >= before
            stalled = self._still_for >= self.rule.stall_steps
            if not self.driving and settled and (drifting or stalled):
                self.driving, self._driven_for = True, 0
                self.takeovers += 1
            elif self.driving and self._driven_for >= self.rule.min_steps and error < self.rule.hand_back_at:
                self.driving = False
                self._still_for = 0
        if not self.driving:
            return p.InputMessage(axes=[0.0] * 4, buttons=RELEASED_BUTTONS, t=t_ms, pad="scripted operator")
        self._driven_for += 1
        axes = axes_for_action(self.task, [float(a) for a in action], self.mapping)
        return p.InputMessage(axes=axes, buttons=DEADMAN_BUTTONS, t=t_ms, pad="scripted operator")
