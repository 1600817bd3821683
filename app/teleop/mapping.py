"""From controller state to env action: stick mapping, deadzone, dead-man, smoothing.

The default mapping is the browser Gamepad API's standard layout (an Xbox or
PlayStation pad):

| action | control | note |
| --- | --- | --- |
| throttle | left stick up/down (axis 1) | up drives forward (the axis reads -1 up, so it is inverted) |
| steering | left stick left/right (axis 0) | left turns left (inverted: the axis reads -1 left) |
| pan | right stick left/right (axis 2) | left pans left (inverted) |
| tilt | right stick up/down (axis 3) | up tilts up (inverted) |
| dead-man | LB or RB (buttons 4, 5), held | released, the robot stops |

Each axis passes a deadzone (values within it read 0, the rest is rescaled so the
response starts from 0 at its edge), then the action's change per control step is
limited (`max_change_per_step`), which keeps demos smooth the way a real robot's
motor controller would. Change any of it with `DOLLY_TELEOP_MAPPING` (JSON of
`StickMapping`'s fields).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from robot.agent.takeover import rate_limited
from robot.spaces import ACTION_FIELDS

__all__ = [
    "AxisBinding",
    "StickMapping",
    "apply_deadzone",
    "axes_for_action",
    "deadman_held",
    "rate_limited",
    "target_action",
]
"""`rate_limited` is the robot agent's own (a takeover on the robot ramps exactly as the same
stick ramps in capture), re-exported here with the rest of the mapping."""


class AxisBinding(BaseModel):
    model_config = ConfigDict(extra="forbid")

    axis: int = Field(ge=0, lt=16)
    invert: bool = False


class StickMapping(BaseModel):
    model_config = ConfigDict(extra="forbid")

    throttle: AxisBinding = AxisBinding(axis=1, invert=True)
    steering: AxisBinding = AxisBinding(axis=0, invert=True)
    pan: AxisBinding = AxisBinding(axis=2, invert=True)
    tilt: AxisBinding = AxisBinding(axis=3, invert=True)
    deadman_buttons: tuple[int, ...] = (4, 5)
    """Any of these held (value above 0.5) lets the robot move; empty: no dead-man."""
    deadzone: float = Field(default=0.12, ge=0.0, lt=1.0)
    max_change_per_step: float = Field(default=0.08, gt=0.0, le=2.0)
    """Largest change of an action value per control step: 0 to full in 12 steps (0.4 s)."""
    stale_input_s: float = Field(default=0.25, gt=0.0)
    """Input older than this stops the robot."""

    def binding(self, field: str) -> AxisBinding:
        binding: AxisBinding = getattr(self, field)
        return binding


def apply_deadzone(value: float, deadzone: float) -> float:
    """0 inside the deadzone; outside it, rescaled so that the response starts at 0."""
    magnitude = abs(value)
    if magnitude <= deadzone:
        return 0.0
    scaled = (min(magnitude, 1.0) - deadzone) / (1.0 - deadzone)
    return scaled if value > 0 else -scaled


def deadman_held(buttons: list[float], mapping: StickMapping) -> bool:
    if not mapping.deadman_buttons:
        return True
    return any(index < len(buttons) and buttons[index] > 0.5 for index in mapping.deadman_buttons)


def target_action(task: str, axes: list[float], mapping: StickMapping) -> list[float]:
    """The action the sticks ask for (before smoothing)."""
    action = []
    for field in ACTION_FIELDS[task]:
        binding = mapping.binding(field)
        raw = axes[binding.axis] if binding.axis < len(axes) else 0.0
        value = apply_deadzone(raw, mapping.deadzone)
        action.append(-value if binding.invert else value)
    return action


def axes_for_action(task: str, action: list[float], mapping: StickMapping, n_axes: int = 4) -> list[float]:
    """The stick positions that ask for `action`: `target_action`'s inverse, so a scripted
    operator drives through the same mapping, deadzone and dead-man as a person's pad."""
    axes = [0.0] * max(n_axes, 1 + max(mapping.binding(f).axis for f in ACTION_FIELDS[task]))
    for field, value in zip(ACTION_FIELDS[task], action, strict=True):
        binding = mapping.binding(field)
        wanted = -value if binding.invert else value
        magnitude = min(abs(wanted), 1.0)
        if magnitude > 0:
            stick = mapping.deadzone + magnitude * (1.0 - mapping.deadzone)
            axes[binding.axis] = stick if wanted > 0 else -stick
    return axes
