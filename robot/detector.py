"""The OpenCV subject detector: framing from an RGB image, as a real robot measures it.

The subject wears one distinctive saturated orange-red. Lighting changes brightness
and tints the colour, but keeps its hue in the red band and its saturation high,
while the floor, the backdrop and the robot are grey or blue. So the detector
thresholds hue and saturation in HSV, ignores brightness down to a dark floor,
and boxes the connected blobs that are large enough to be the subject.

Used on rendered images here and on the ROSbot's camera images in the field.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS
from robot.framing import NOT_VISIBLE, Framing, framing_from_box


@dataclass(frozen=True)
class DetectorConfig:
    """HSV thresholds (OpenCV's ranges: hue 0..180, saturation and value 0..255)."""

    hue_low: int = 172
    """The red band wraps around 180: hues >= hue_low or <= hue_high."""
    hue_high: int = 16
    min_saturation: int = 110
    min_value: int = 35
    min_blob_fraction: float = 0.15
    """A blob counts as part of the subject when it has at least this fraction of the
    largest blob's pixels: the legs, torso and head can separate at low resolution,
    while stray pixels of colour fringing stay out."""
    min_pixels: int = 2


DEFAULT_DETECTOR = DetectorConfig()


def subject_mask(rgb: np.ndarray, config: DetectorConfig = DEFAULT_DETECTOR) -> np.ndarray:
    """Boolean (H, W) mask of the pixels that have the subject's colour."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2HSV)
    hue, saturation, value = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    red_hue = (hue >= config.hue_low) | (hue <= config.hue_high)
    return red_hue & (saturation >= config.min_saturation) & (value >= config.min_value)


def detect_subject(rgb: np.ndarray, config: DetectorConfig = DEFAULT_DETECTOR) -> Framing:
    """The subject's framing in an (H, W, 3) uint8 RGB image of any size."""
    mask = subject_mask(rgb, config).astype(np.uint8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count <= 1:
        return NOT_VISIBLE
    blobs = stats[1:]  # row 0 is the background
    pixels = blobs[:, cv2.CC_STAT_AREA]
    keep = pixels >= max(config.min_pixels, config.min_blob_fraction * pixels.max())
    if not keep.any():
        return NOT_VISIBLE
    kept = blobs[keep]
    left = kept[:, cv2.CC_STAT_LEFT]
    top = kept[:, cv2.CC_STAT_TOP]
    right = left + kept[:, cv2.CC_STAT_WIDTH]
    bottom = top + kept[:, cv2.CC_STAT_HEIGHT]
    height, width = mask.shape
    sx, sy = FRAME_WIDTH_UNITS / width, FRAME_HEIGHT_UNITS / height
    return framing_from_box(
        float(left.min()) * sx, float(top.min()) * sy, float(right.max()) * sx, float(bottom.max()) * sy
    )
