"""The three framing sensors agree with each other and with the camera geometry."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from robot.camera import PinholeCamera, turret_camera_pose
from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS, CameraConfig, TaskConfig
from robot.detector import detect_subject
from robot.framing import Framing, framing_from_mask
from robot.framing_sensors import AnalyticFraming, SegmentationFraming
from robot.world import Lighting, World

CONFIG = TaskConfig()
# Documented in docs/task.md ("Framing sensors"): analytic vs segmentation within 2
# units of centre and 10% of area; the detector within these against segmentation.
CENTRE_TOLERANCE = 2.0
AREA_TOLERANCE = 0.10
DETECTOR_CENTRE_TOLERANCE = 1.0
DETECTOR_AREA_TOLERANCE = 0.05


@pytest.fixture(scope="module")
def world():
    world = World(CONFIG)
    # The cameras below fly free of the robot: park its body where they cannot see it.
    world.place_robot(500.0, 500.0, 0.0, 0.0, 0.0)
    yield world
    world.close()


def random_poses_with_subject_in_frame(count: int, seed: int):
    """Camera poses all over the arena that see the whole subject (bbox inside the frame)."""
    rng = np.random.default_rng(seed)
    analytic = AnalyticFraming(PinholeCamera(CONFIG.camera), CONFIG.subject)
    poses = []
    while len(poses) < count:
        bearing = rng.uniform(-math.pi, math.pi)
        distance = rng.uniform(1.2, 9.0)
        x, y = distance * math.sin(bearing), -distance * math.cos(bearing)
        yaw = math.atan2(-y, -x) + rng.uniform(-0.5, 0.5)
        pan = rng.uniform(-0.4, 0.4)
        tilt = rng.uniform(-0.2, 0.5)
        pose = turret_camera_pose(x, y, yaw, pan, tilt, CONFIG.robot)
        framing = analytic.measure(pose, None, None)
        inside = framing.x_min > 0.5 and framing.y_min > 0.5
        inside = inside and framing.x_max < FRAME_WIDTH_UNITS - 0.5 and framing.y_max < FRAME_HEIGHT_UNITS - 0.5
        if framing.visible and inside:
            poses.append((pose, framing))
    return poses


def test_a_point_on_the_optical_axis_projects_to_the_frame_centre():
    camera = PinholeCamera(CameraConfig())
    pose = turret_camera_pose(0.0, -5.0, math.pi / 2, 0.3, 0.2, CONFIG.robot)
    point = pose.position + 3.0 * pose.forward
    xs, ys = camera.project(camera.to_camera(point[None, :], pose))
    assert xs[0] == pytest.approx(60.0) and ys[0] == pytest.approx(40.0)
    # A point at the edge of the horizontal field of view lands on the frame's edge.
    left = pose.rotation[:, 1]
    edge = pose.position + 3.0 * pose.forward + 3.0 * math.tan(math.radians(30)) * left
    xs, _ = camera.project(camera.to_camera(edge[None, :], pose))
    assert xs[0] == pytest.approx(0.0, abs=1e-9)


def test_analytic_camera_pose_matches_the_urdf_forward_kinematics():
    world = World(CONFIG)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, y, yaw = rng.uniform(-5, 5), rng.uniform(-8, -2), rng.uniform(-math.pi, math.pi)
        pan, tilt = rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5)
        world.place_robot(x, y, yaw, pan, tilt)
        urdf_pose = world.camera_pose()
        analytic = turret_camera_pose(x, y, yaw, pan, tilt, CONFIG.robot)
        np.testing.assert_allclose(analytic.position, urdf_pose.position, atol=1e-6)
        np.testing.assert_allclose(analytic.rotation, urdf_pose.rotation, atol=1e-6)
    world.close()
    assert CONFIG.robot.lens_height_m == pytest.approx(0.25)


def test_analytic_and_segmentation_agree_on_200_random_poses(world):
    segmentation = SegmentationFraming()
    centre_errors, area_errors = [], []
    for pose, analytic in random_poses_with_subject_in_frame(200, seed=1):
        seen = segmentation.measure(pose, world, None)
        assert seen.visible
        centre_errors.append(max(abs(seen.x - analytic.x), abs(seen.y - analytic.y)))
        area_errors.append(abs(seen.area_pct - analytic.area_pct) / analytic.area_pct)
    assert max(centre_errors) <= CENTRE_TOLERANCE, max(centre_errors)
    assert max(area_errors) <= AREA_TOLERANCE, max(area_errors)
    # Pixel quantisation (half a unit at the sensor's 240 x 160) is the only difference.
    assert np.mean(centre_errors) < 0.5


def test_detector_agrees_with_segmentation_under_lighting_variation(world):
    rng = np.random.default_rng(2)
    segmentation = SegmentationFraming()
    centre_errors, area_errors = [], []
    for pose, _ in random_poses_with_subject_in_frame(200, seed=3):
        truth = segmentation.measure(pose, world, None)
        rgb = world.render_rgb(pose, world.sensor_width_px, Lighting.sample(rng))
        seen = detect_subject(rgb)
        assert seen.visible
        centre_errors.append(max(abs(seen.x - truth.x), abs(seen.y - truth.y)))
        area_errors.append(abs(seen.area_pct - truth.area_pct) / truth.area_pct)
    assert max(centre_errors) <= DETECTOR_CENTRE_TOLERANCE, max(centre_errors)
    assert max(area_errors) <= DETECTOR_AREA_TOLERANCE, max(area_errors)


def test_detector_sees_nothing_when_the_subject_is_out_of_view(world):
    pose = turret_camera_pose(0.0, -5.0, -math.pi / 2, 0.0, 0.0, CONFIG.robot)  # facing away
    for seed in range(5):
        rgb = world.render_rgb(pose, world.sensor_width_px, Lighting.sample(np.random.default_rng(seed)))
        assert detect_subject(rgb) == Framing(visible=False)
    assert not AnalyticFraming(PinholeCamera(CONFIG.camera), CONFIG.subject).measure(pose, None, None).visible


def test_analytic_and_segmentation_agree_when_the_subject_is_cut_by_the_frame(world):
    """At the frame's edges each box is clipped exactly, so the agreement holds there too."""
    rng = np.random.default_rng(4)
    analytic = AnalyticFraming(PinholeCamera(CONFIG.camera), CONFIG.subject)
    segmentation = SegmentationFraming()
    checked = 0
    while checked < 100:
        distance = rng.uniform(1.5, 6.0)
        bearing = rng.uniform(-1.0, 1.0)
        x, y = distance * math.sin(bearing), -distance * math.cos(bearing)
        # Aim 25 to 40 degrees to one side, so that the subject straddles a vertical edge.
        aim = math.atan2(-y, -x) + rng.choice((-1, 1)) * rng.uniform(0.44, 0.7)
        pose = turret_camera_pose(x, y, aim, 0.0, rng.uniform(-0.3, 0.5), CONFIG.robot)
        expected = analytic.measure(pose, None, None)
        straddles = expected.x_min == 0.0 or expected.x_max == FRAME_WIDTH_UNITS
        # Slivers narrower than 10 units are left out: a pixel at each edge is then
        # over 10% of the area (docs/task.md, "Framing sensors").
        if not expected.visible or not straddles or expected.x_max - expected.x_min < 10:
            continue
        seen = segmentation.measure(pose, world, None)
        assert max(abs(seen.x - expected.x), abs(seen.y - expected.y)) <= CENTRE_TOLERANCE
        assert abs(seen.area_pct - expected.area_pct) / expected.area_pct <= AREA_TOLERANCE
        checked += 1


def test_analytic_framing_is_exact_with_parts_of_the_subject_behind_the_camera(world):
    """Corners behind the camera are clipped at the near plane instead of flipping over."""
    analytic = AnalyticFraming(PinholeCamera(CONFIG.camera), CONFIG.subject)
    # Right beside the subject, looking up past its shoulder: a corner is behind the lens.
    pose = turret_camera_pose(0.45, -0.2, math.pi / 2 + 0.3, 0.0, 0.5, CONFIG.robot)
    assert (analytic.camera.to_camera(analytic.corners, pose)[:, 0] < CONFIG.camera.near_m).any()
    framing = analytic.measure(pose, None, None)
    seen = SegmentationFraming().measure(pose, world, None)
    assert framing.visible and seen.visible
    for ours, truth in zip(framing[1:], seen[1:], strict=True):
        assert ours == pytest.approx(truth, abs=1.0)


def test_framing_from_mask_uses_pixel_edges():
    mask = np.zeros((160, 240), dtype=bool)
    mask[40:80, 100:120] = True  # 20 x 40 pixels = 10 x 20 units
    framing = framing_from_mask(mask)
    assert (framing.x_min, framing.x_max, framing.y_min, framing.y_max) == (50.0, 60.0, 20.0, 40.0)
    assert framing.x == 55.0 and framing.y == 30.0
    assert framing.area_pct == pytest.approx(100 * 10 * 20 / 9600)
    assert not framing_from_mask(np.zeros((160, 240), dtype=bool)).visible


def test_pybullet_world_uses_one_client_per_world():
    first, second = World(CONFIG), World(CONFIG)
    try:
        assert first.client != second.client
        assert pybullet.isConnected(first.client) and pybullet.isConnected(second.client)
    finally:
        first.close()
        second.close()
    assert not pybullet.isConnected(first.client)
