"""The stick mapping's settings: which gamepad axis drives which action, the deadzone, the
dead-man buttons and the per-step ramp (`Settings.teleop_mapping`, `DOLLY_TELEOP_MAPPING`).

Only the shape of the setting lives here, so that the settings (the bottom of the studio)
import nothing above them; what the mapping does with a controller's state (deadzone,
dead-man, the action the sticks ask for) is `app.teleop.mapping`.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class AxisBinding(BaseModel):
    model_config = ConfigDict(extra="forbid")

    axis: int = Field(ge=0, lt=16)
    """A Gamepad API axis index (the teleop protocol carries at most 16)."""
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
