"""Framing: where the subject is in the camera frame.

Every framing sensor (`robot.framing_sensors`) answers the same `Framing`: the subject's
bounding box in the paper's 120 x 80 frame units (x right, y down), its centre, its area
in percent of the frame, and whether it is visible at all.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS

FRAME_AREA_UNITS = FRAME_WIDTH_UNITS * FRAME_HEIGHT_UNITS


class Framing(NamedTuple):
    """The subject in the frame, in frame units (0..120 by 0..80)."""

    visible: bool
    x_min: float = 0.0
    y_min: float = 0.0
    x_max: float = 0.0
    y_max: float = 0.0

    @property
    def x(self) -> float:
        """Bounding-box centre, 0 (left) to 120 (right)."""
        return 0.5 * (self.x_min + self.x_max)

    @property
    def y(self) -> float:
        """Bounding-box centre, 0 (top) to 80 (bottom)."""
        return 0.5 * (self.y_min + self.y_max)

    @property
    def area_pct(self) -> float:
        """Bounding-box area in percent of the frame (the paper's 'object area')."""
        return 100.0 * (self.x_max - self.x_min) * (self.y_max - self.y_min) / FRAME_AREA_UNITS

    def as_dict(self) -> dict[str, float | bool]:
        return {"x": self.x, "y": self.y, "area": self.area_pct, "visible": self.visible}


NOT_VISIBLE = Framing(visible=False)


def framing_from_box(x_min: float, y_min: float, x_max: float, y_max: float) -> Framing:
    """A bounding box clipped to the frame; empty after clipping means not visible."""
    x_min = min(max(x_min, 0.0), FRAME_WIDTH_UNITS)
    x_max = min(max(x_max, 0.0), FRAME_WIDTH_UNITS)
    y_min = min(max(y_min, 0.0), FRAME_HEIGHT_UNITS)
    y_max = min(max(y_max, 0.0), FRAME_HEIGHT_UNITS)
    if x_max <= x_min or y_max <= y_min:
        return NOT_VISIBLE
    return Framing(True, x_min, y_min, x_max, y_max)


def framing_from_mask(mask: np.ndarray) -> Framing:
    """Bounding box of the true pixels of an (H, W) mask, in frame units.

    Pixel column c covers [c, c + 1) pixels, so the box spans from the first true
    pixel's left edge to the last one's right edge.
    """
    columns = np.flatnonzero(mask.any(axis=0))
    if columns.size == 0:
        return NOT_VISIBLE
    rows = np.flatnonzero(mask.any(axis=1))
    height, width = mask.shape
    sx, sy = FRAME_WIDTH_UNITS / width, FRAME_HEIGHT_UNITS / height
    return Framing(
        True,
        float(columns[0]) * sx,
        float(rows[0]) * sy,
        float(columns[-1] + 1) * sx,
        float(rows[-1] + 1) * sy,
    )
