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
`StickMapping`'s fields: the setting's type is `app.core.stick_mapping`'s, re-exported here).
"""

from __future__ import annotations

from app.core.stick_mapping import AxisBinding, StickMapping
from app.teleop.protocol import InputMessage
from robot.agent.takeover import rate_limited
from robot.spaces import ACTION_FIELDS

__all__ = [
    "AxisBinding",
    "StickMapping",
    "apply_deadzone",
    "axes_for_action",
    "deadman_held",
    "drive_held",
    "rate_limited",
    "target_action",
]
"""`rate_limited` is the robot agent's own (a takeover on the robot ramps exactly as the same
stick ramps in capture), and `AxisBinding` and `StickMapping` the settings' own
(`app.core.stick_mapping`): re-exported here with the rest of the mapping."""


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


def drive_held(message: InputMessage, mapping: StickMapping) -> bool:
    """Does this input hold the dead-man? A pad's dead-man button, or on the keyboard any
    drive key held (the keyboard's dead-man: release it and the robot stops). Capture's
    session and a takeover on the robot decide it here alike."""
    if message.source == "keyboard":
        return any(abs(a) > 0 for a in message.axes)
    return deadman_held(message.buttons, mapping)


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
