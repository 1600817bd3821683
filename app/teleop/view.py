"""What the operator sees of each step of a teleop session: the camera view with its
framing overlay above a status strip (a JPEG, 320 x 240), and the telemetry message that
goes with it (`app.teleop.protocol.Telemetry`, docs/protocol.md).

Both are drawn from what the session hands over (its env, the step's info, who drives),
so the session keeps the driving and the takes, and this module the picture of them.
"""

from __future__ import annotations

import cv2
import numpy as np

from app.teleop import protocol as p
from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS
from robot.envs.dolly_in import DollyInEnv
from robot.overlay import draw_framing_overlay
from robot.shots import SHOTS
from robot.video import encode_jpeg

FRAME_WIDTH = 320
FRAME_HEIGHT = 240
JPEG_QUALITY = 80
HUD_COLOUR = (235, 235, 235)
REC_COLOUR = (255, 60, 60)
POLICY_COLOUR = (90, 200, 255)
YOU_COLOUR = (255, 200, 60)

PROGRESS_SHOTS = frozenset(name for name, spec in SHOTS.items() if spec.area_direction == 0.0)
"""The shots that end on distance, angle or time (trucks, arc, follow): telemetry says how
much of them is done. The dolly shots end on the subject's size (their area direction is
+1 or -1), which the framing's area against the target says already."""


def step_telemetry(
    env: DollyInEnv,
    info: dict,
    *,
    task: str,
    shot: str,
    start: str,
    step: int,
    action: list[float],
    reward: float,
    reward_terms: dict[str, float],
    recording: p.RecordingTelemetry,
    operator_input: p.InputTelemetry,
    driver: p.Driver,
    policy_id: int | None,
) -> p.Telemetry:
    """The telemetry of the step that left `env` where it is (`info` its step's info)."""
    framing = info["framing"]
    targets = env.config.targets
    robot, turret = info["robot"], info["turret"]
    return p.Telemetry(
        step=step,
        time_s=step * env.config.control_dt_s,
        task=task,
        shot=shot,
        progress=min(1.0, max(0.0, env.shot.progress)) if shot in PROGRESS_SHOTS else None,
        targets=p.TargetsTelemetry(x=targets.x, y=targets.y, area=targets.area_pct),
        start=start,
        framing=p.FramingTelemetry(**framing),
        errors=p.ErrorsTelemetry(
            x=framing["x"] - targets.x if framing["visible"] else 0.0,
            y=framing["y"] - targets.y if framing["visible"] else 0.0,
            area=framing["area"] - targets.area_pct if framing["visible"] else -targets.area_pct,
        ),
        speed_m_s=robot["speed"],
        yaw_rate_rad_s=robot["yaw_rate"],
        pan_rad=turret["pan"],
        tilt_rad=turret["tilt"],
        action=list(action),
        reward=float(reward),
        reward_terms=dict(reward_terms),
        outcome=info["outcome"],
        recording=recording,
        input=operator_input,
        driver=driver,
        policy_id=policy_id,
    )


def render_frame(
    env: DollyInEnv, *, task: str, start: str, step: int, rollout_driver: p.Driver | None, take_label: str | None
) -> bytes:
    """The camera view (3:2, with the framing overlay) above a status strip, as JPEG.

    The strip says the task, the start and the step; `rollout_driver` (in a rollout only)
    who drives, `POLICY` or `YOU`; `take_label` the take's state beside a red dot
    ("REC 12.3s", "PAUSED"), None outside a take."""
    camera_height = round(FRAME_WIDTH * FRAME_HEIGHT_UNITS / FRAME_WIDTH_UNITS)
    view = env.render_camera(FRAME_WIDTH, overlay=False, height_px=camera_height)
    view = draw_framing_overlay(view, env.framing, env.config.targets, rule_of_thirds=True)
    frame = np.zeros((FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
    frame[:camera_height] = view
    status = f"{task.upper()}  {start}  step {step}"
    _text(frame, status, 6, HUD_COLOUR)
    if rollout_driver is not None:
        driver, colour = ("POLICY", POLICY_COLOUR) if rollout_driver == "policy" else ("YOU", YOU_COLOUR)
        _text(frame, driver, 150, colour)
    if take_label is not None:
        cv2.circle(frame, (FRAME_WIDTH - 92, FRAME_HEIGHT - 13), 5, REC_COLOUR, -1, cv2.LINE_AA)
        _text(frame, take_label, FRAME_WIDTH - 82, REC_COLOUR)
    return encode_jpeg(frame, JPEG_QUALITY)


def _text(frame: np.ndarray, text: str, x: int, colour: tuple[int, int, int]) -> None:
    """Text on the status strip, from `x` (pixels)."""
    cv2.putText(frame, text, (x, FRAME_HEIGHT - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.38, colour, 1, cv2.LINE_AA)
