"""The framing overlay drawn on camera images: subject box, target box, area gauge.

Shared by `env.render()`, the teleop stream and the robot agent's frames, so that
every view of a shot reads the same way.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS, FramingTargets
from robot.framing import Framing

SUBJECT_COLOUR = (255, 220, 0)  # RGB: yellow, readable against the red subject
TARGET_COLOUR = (0, 255, 120)
GUIDE_COLOUR = (235, 235, 235)
LOST_COLOUR = (255, 60, 60)


def draw_framing_overlay(
    rgb: np.ndarray,
    framing: Framing,
    targets: FramingTargets,
    rule_of_thirds: bool = False,
    caption: str | None = None,
) -> np.ndarray:
    """A copy of `rgb` with the framing drawn on it.

    The target box is centred on the target (x, y) with the target area and the
    subject's current aspect ratio: where the subject's box should end up.
    """
    image = np.ascontiguousarray(rgb[..., :3]).copy()
    height, width = image.shape[:2]
    sx, sy = width / FRAME_WIDTH_UNITS, height / FRAME_HEIGHT_UNITS
    thickness = max(1, round(width / 240))

    if rule_of_thirds:
        for i in (1, 2):
            x = round(i * width / 3)
            y = round(i * height / 3)
            cv2.line(image, (x, 0), (x, height - 1), GUIDE_COLOUR, 1, cv2.LINE_AA)
            cv2.line(image, (0, y), (width - 1, y), GUIDE_COLOUR, 1, cv2.LINE_AA)

    aspect = 0.3  # a standing person's width / height, until the subject is seen
    if framing.visible and framing.y_max > framing.y_min:
        aspect = (framing.x_max - framing.x_min) / (framing.y_max - framing.y_min)
    target_area_units = targets.area_pct / 100.0 * FRAME_WIDTH_UNITS * FRAME_HEIGHT_UNITS
    target_h = math.sqrt(target_area_units / aspect)
    target_w = aspect * target_h
    cv2.rectangle(
        image,
        (round((targets.x - target_w / 2) * sx), round((targets.y - target_h / 2) * sy)),
        (round((targets.x + target_w / 2) * sx), round((targets.y + target_h / 2) * sy)),
        TARGET_COLOUR,
        thickness,
        cv2.LINE_AA,
    )
    centre = (round(targets.x * sx), round(targets.y * sy))
    cv2.drawMarker(image, centre, TARGET_COLOUR, cv2.MARKER_CROSS, 4 * thickness + 4, thickness)

    if framing.visible:
        cv2.rectangle(
            image,
            (round(framing.x_min * sx), round(framing.y_min * sy)),
            (round(framing.x_max * sx) - 1, round(framing.y_max * sy) - 1),
            SUBJECT_COLOUR,
            thickness,
            cv2.LINE_AA,
        )
        cv2.circle(
            image,
            (round(framing.x * sx), round(framing.y * sy)),
            thickness + 1,
            SUBJECT_COLOUR,
            -1,
            cv2.LINE_AA,
        )
    else:
        cv2.putText(
            image,
            "SUBJECT LOST",
            (6 * thickness, height - 8 * thickness),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4 * thickness,
            LOST_COLOUR,
            thickness,
            cv2.LINE_AA,
        )

    _draw_area_gauge(image, framing.area_pct if framing.visible else 0.0, targets.area_pct, thickness)
    if caption:
        cv2.putText(
            image,
            caption,
            (6 * thickness, 12 * thickness),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.35 * thickness,
            GUIDE_COLOUR,
            thickness,
            cv2.LINE_AA,
        )
    return image


def _draw_area_gauge(image: np.ndarray, area_pct: float, target_pct: float, thickness: int) -> None:
    """A vertical bar at the right edge: filled to the subject's area, marked at the target.

    Full scale is twice the target, so the target mark sits half way up.
    """
    height, width = image.shape[:2]
    bar_w = 4 * thickness + 2
    x1, x0 = width - 3 * thickness, width - 3 * thickness - bar_w
    y0, y1 = int(0.1 * height), int(0.9 * height)
    fill = min(1.0, area_pct / (2 * target_pct))
    cv2.rectangle(image, (x0, y0), (x1, y1), GUIDE_COLOUR, 1)
    colour = TARGET_COLOUR if area_pct >= target_pct else SUBJECT_COLOUR
    cv2.rectangle(image, (x0 + 1, int(y1 - fill * (y1 - y0))), (x1 - 1, y1 - 1), colour, -1)
    target_y = round(y1 - 0.5 * (y1 - y0))
    cv2.line(image, (x0 - 2 * thickness, target_y), (x1, target_y), TARGET_COLOUR, thickness)
