"""Camera views out of the process: JPEG frames for streaming (teleop, the robot agent, a
run's sim twin) and video files, MP4 (or AVI) through OpenCV, GIF through Pillow."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

VIDEO_SUFFIXES = (".mp4", ".avi", ".gif")


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """An RGB uint8 image as JPEG bytes."""
    import cv2

    ok, jpeg = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise RuntimeError("JPEG encoding failed")
    return jpeg.tobytes()


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: float = 30.0) -> Path:
    """Write RGB uint8 frames to `path`; the suffix picks the format."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"unsupported video format {suffix!r}; use one of {', '.join(VIDEO_SUFFIXES)}")
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".partial" + path.suffix)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        images[0].save(
            tmp,
            save_all=True,
            append_images=images[1:],
            duration=round(1000 / fps),
            loop=0,
            optimize=False,
        )
    else:
        import cv2

        height, width = frames[0].shape[:2]
        fourcc = cv2.VideoWriter.fourcc(*("mp4v" if suffix == ".mp4" else "MJPG"))
        writer = cv2.VideoWriter(str(tmp), fourcc, fps, (width, height))
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write {suffix} video here")
        try:
            for frame in frames:
                writer.write(np.ascontiguousarray(np.asarray(frame, dtype=np.uint8)[..., ::-1]))
        finally:
            writer.release()
    tmp.replace(path)  # never leave a half-written video under the real name
    return path
