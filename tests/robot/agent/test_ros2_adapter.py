"""The `ros2` backend without ROS: its conversions and safety behaviour through a fake
transport that records what would have been published."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from robot.agent.control import ControlLoop
from robot.agent.policy import OnnxPolicy, RobotProfile
from robot.agent.protocol import Run, Safety
from robot.agent.ros2 import (
    ImageFields,
    Odometry,
    Ros2Robot,
    TwistFields,
    rgb_from_image,
    turret_targets,
    twist_from_command,
    yaw_from_quaternion,
)
from robot.agent.safety import SafetyLimits
from robot.config import TaskConfig
from robot.dynamics import DriveCommand
from robot.world import Lighting, World


class FakeTransport:
    def __init__(self) -> None:
        self.twists: list[TwistFields] = []
        self.turret: list[tuple[float, float]] = []
        self.image: ImageFields | None = None
        self.odometry = Odometry(0.2, 0.1, 1.0, 2.0, 0.3)
        self.joints = {"pan": 0.1, "tilt": 0.2}
        self.clock = 100.0
        self.closed = False

    def publish_twist(self, twist: TwistFields) -> None:
        self.twists.append(twist)

    def publish_turret(self, pan_rad: float, tilt_rad: float) -> None:
        self.turret.append((pan_rad, tilt_rad))

    def latest_image(self) -> ImageFields | None:
        return self.image

    def latest_odometry(self) -> Odometry | None:
        return self.odometry

    def latest_joints(self) -> dict[str, float]:
        return self.joints

    def now_s(self) -> float:
        return self.clock

    def close(self) -> None:
        self.closed = True


def image_message(rgb: np.ndarray, encoding: str, stamp_s: float, pad: int = 0) -> ImageFields:
    pixels = rgb[:, :, ::-1] if encoding.startswith("bgr") else rgb
    if encoding.endswith("a8"):
        pixels = np.concatenate([pixels, np.full((*pixels.shape[:2], 1), 255, np.uint8)], axis=2)
    height, width, channels = pixels.shape
    rows = np.zeros((height, width * channels + pad), np.uint8)
    rows[:, : width * channels] = pixels.reshape(height, -1)
    return ImageFields(height, width, encoding, width * channels + pad, rows.tobytes(), stamp_s)


def test_commands_become_twists_within_the_robots_limits():
    config = TaskConfig()
    assert twist_from_command(DriveCommand(0.3, -0.7), config) == TwistFields(0.3, -0.7)
    assert twist_from_command(DriveCommand(3.0, -9.0), config) == TwistFields(0.5, -1.5)


def test_turret_rates_integrate_into_targets_within_the_travel():
    config = TaskConfig()
    pan, tilt = turret_targets(0.0, 0.0, DriveCommand(0, 0, 1.0, -0.5), 0.1, config)
    assert (pan, tilt) == pytest.approx((0.1, -0.05))
    pan, tilt = turret_targets(math.radians(89.0), 0.0, DriveCommand(0, 0, 1.0, 0.0), 0.1, config)
    assert pan == pytest.approx(math.radians(90.0))


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
def test_camera_images_convert_to_rgb_in_every_encoding_with_row_padding(encoding):
    rgb = np.random.default_rng(0).integers(0, 255, (6, 5, 3), dtype=np.uint8)
    assert np.array_equal(rgb_from_image(image_message(rgb, encoding, 0.0, pad=3)), rgb)


def test_an_unsupported_or_short_image_is_refused():
    rgb = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(ValueError, match="encoding"):
        rgb_from_image(image_message(rgb, "rgb8", 0.0)._replace(encoding="mono16"))
    with pytest.raises(ValueError, match="does not hold"):
        rgb_from_image(image_message(rgb, "rgb8", 0.0)._replace(data=b"\x00" * 10))


def test_yaw_from_quaternion():
    half = math.radians(30) / 2
    assert yaw_from_quaternion(0, 0, math.sin(half), math.cos(half)) == pytest.approx(math.radians(30))


def test_the_robot_publishes_commands_and_stop_wins_until_the_next_run():
    transport = FakeTransport()
    robot = Ros2Robot(transport)
    robot.connect()
    assert transport.twists[-1] == TwistFields(0.0, 0.0)  # connecting holds still
    robot.reset("here", None)
    robot.send_action(DriveCommand(0.4, 0.2, 0.5, 0.0))
    assert transport.twists[-1] == TwistFields(0.4, 0.2)
    assert transport.turret[-1] == pytest.approx((0.1 + 0.5 / 30, 0.2))
    robot.stop()
    robot.send_action(DriveCommand(0.4, 0.2))
    assert transport.twists[-1] == TwistFields(0.0, 0.0) and robot.stopped
    with pytest.raises(ValueError, match="here"):
        robot.reset("P3", None)
    robot.reset("here", None)
    robot.send_action(DriveCommand(0.1, 0.0))
    assert transport.twists[-1] == TwistFields(0.1, 0.0)
    robot.disconnect()
    assert transport.closed and transport.twists[-1] == TwistFields(0.0, 0.0)


def test_the_camera_feeds_the_detector_and_a_stale_image_counts_as_no_subject():
    config = TaskConfig()
    world = World(config)
    world.place_robot(0.0, -3.0, math.pi / 2, 0.0, config.base_tilt_rad)
    rgb = world.render_rgb(world.camera_pose(), 240, Lighting())
    world.close()
    transport = FakeTransport()
    robot = Ros2Robot(transport)
    transport.image = image_message(rgb, "bgr8", stamp_s=transport.clock - 0.05)
    seen = robot.get_observation()
    assert seen.framing.visible and 50 < seen.framing.x < 70
    assert seen.state.speed_m_s == 0.2 and seen.state.pan_rad == 0.1 and not seen.position_known
    transport.clock += 1.0
    assert not robot.get_observation().framing.visible


def test_without_camera_images_the_safety_layer_stops_a_real_run(base_policy_folder):
    transport = FakeTransport()
    robot = Ros2Robot(transport)
    messages: list = []
    policy = OnnxPolicy.from_folder(base_policy_folder, RobotProfile.from_task_config())
    # A real robot always runs in real time: a watchdog deadline a loaded machine meets, so
    # the only stop is the one under test; and the subject given up on after half a second,
    # in wall time, which comes before the shot's own limit (a second of steps) at any speed.
    limits = SafetyLimits.for_robot(deadline_s=30.0, lost_subject_s=0.5)
    loop = ControlLoop(robot, policy, messages.append, limits)
    started = time.monotonic()
    try:
        done = loop.run(Run(run_id=1, start="here", max_seconds=60, frame_hz=0))
    finally:
        loop.close()
    took_s = time.monotonic() - started
    assert (done.outcome, done.reason) == ("stopped", "subject_lost")
    assert any(isinstance(m, Safety) and m.event == "subject_lost" for m in messages)
    assert took_s > limits.lost_subject_s  # not before the subject was gone that long
    # Paced at 30 Hz, never faster (a slow machine makes fewer steps, not more).
    assert 0 < done.steps <= took_s * 30 + 2
    assert transport.twists[-1] == TwistFields(0.0, 0.0)
