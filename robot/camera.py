"""The turret camera: its pose on the robot and the pinhole projection into frame units.

The analytic framing sensor and PyBullet's renderer share these matrices, so the
projection here is exactly what the rendered images show.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS, CameraConfig, RobotConfig


class CameraPose(NamedTuple):
    """Where the camera is and where it looks, in the world frame.

    `rotation` has the camera's axes as columns: forward (optical axis), left, up.
    """

    position: np.ndarray
    rotation: np.ndarray

    @property
    def forward(self) -> np.ndarray:
        return self.rotation[:, 0]

    @property
    def up(self) -> np.ndarray:
        return self.rotation[:, 2]


def turret_camera_pose(
    x_m: float, y_m: float, yaw_rad: float, pan_rad: float, tilt_rad: float, robot: RobotConfig
) -> CameraPose:
    """Forward kinematics of the turret for a robot standing flat on the floor.

    Mirrors `filming_robot.urdf`: base origin at axle height, pan about z at
    `pan_joint_xyz_m`, tilt about -y `tilt_joint_z_m` above it, lens `lens_forward_m`
    ahead of the tilt axis.
    """
    heading = yaw_rad + pan_rad
    cos_h, sin_h = math.cos(heading), math.sin(heading)
    cos_t, sin_t = math.cos(tilt_rad), math.sin(tilt_rad)
    cos_y, sin_y = math.cos(yaw_rad), math.sin(yaw_rad)
    px, py, pz = robot.pan_joint_xyz_m
    # Pan joint in the world, then up to the tilt axis, then along the optical axis.
    pan_x = x_m + cos_y * px - sin_y * py
    pan_y = y_m + sin_y * px + cos_y * py
    lens = robot.lens_forward_m
    position = np.array(
        (
            pan_x + lens * cos_t * cos_h,
            pan_y + lens * cos_t * sin_h,
            robot.wheel_radius_m + pz + robot.tilt_joint_z_m + lens * sin_t,
        )
    )
    rotation = np.array(
        (
            (cos_t * cos_h, -sin_h, -sin_t * cos_h),
            (cos_t * sin_h, cos_h, -sin_t * sin_h),
            (sin_t, 0.0, cos_t),
        )
    )
    return CameraPose(position, rotation)


class PinholeCamera:
    """Projects world points into the paper's 120 x 80 frame units."""

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.tan_half_h = math.tan(math.radians(config.horizontal_fov_deg) / 2)
        self.tan_half_v = self.tan_half_h / config.aspect

    def to_camera(self, points_world: np.ndarray, pose: CameraPose) -> np.ndarray:
        """(N, 3) world points to (N, 3) camera coordinates: forward, left, up."""
        return (points_world - pose.position) @ pose.rotation

    def project(self, points_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera coordinates (forward > 0) to frame units (x right, y down)."""
        forward = points_camera[:, 0]
        u = -points_camera[:, 1] / (forward * self.tan_half_h)
        v = points_camera[:, 2] / (forward * self.tan_half_v)
        return (
            (FRAME_WIDTH_UNITS / 2) * (1.0 + u),
            (FRAME_HEIGHT_UNITS / 2) * (1.0 - v),
        )

    def image_size(self, width_px: int) -> tuple[int, int]:
        """Width and height of an image with the camera's aspect."""
        return width_px, round(width_px / self.config.aspect)

    def view_matrix(self, pose: CameraPose) -> list[float]:
        """OpenGL view matrix (column-major, as PyBullet wants it)."""
        # The camera looks down its -z in OpenGL: z_gl = -forward, x_gl = -left (right).
        right = -pose.rotation[:, 1]
        up = pose.rotation[:, 2]
        back = -pose.rotation[:, 0]
        eye = pose.position
        rows = np.stack((right, up, back))
        translation = -rows @ eye
        view = np.eye(4)
        view[:3, :3] = rows
        view[:3, 3] = translation
        return view.T.reshape(-1).tolist()

    def projection_matrix(self, aspect: float | None = None) -> list[float]:
        """OpenGL projection matrix with the camera's horizontal field of view.

        `aspect` (width / height) other than the camera's keeps the horizontal field
        of view and shows more or less of the scene vertically.
        """
        aspect = self.config.aspect if aspect is None else aspect
        near, far = self.config.near_m, self.config.far_m
        fx = 1.0 / self.tan_half_h
        fy = fx * aspect
        projection = np.zeros((4, 4))
        projection[0, 0] = fx
        projection[1, 1] = fy
        projection[2, 2] = (far + near) / (near - far)
        projection[2, 3] = 2 * far * near / (near - far)
        projection[3, 2] = -1.0
        return projection.T.reshape(-1).tolist()
