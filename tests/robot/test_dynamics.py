"""The two dynamics models: each behaves like the robot, and they agree with each other.

The gap between `kinematic` (training) and `bullet` (the twin's physics) is the
first sim-to-real gap a policy meets; its tolerance is documented in docs/task.md.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest

from robot.config import TaskConfig
from robot.dynamics import BulletDynamics, DriveCommand, KinematicDynamics
from robot.evaluation import run_episode
from robot.expert import ScriptedExpert
from robot.starts import sample_start
from robot.world import World

CONFIG = TaskConfig()
# Open-loop replay of an expert's whole shot (12 to 18 s): documented in docs/task.md.
REPLAY_POSITION_TOLERANCE_M = 0.25
REPLAY_HEADING_TOLERANCE_DEG = 6.0
# A robot at zero action holds still (docs/task.md): over 30 s it moves less than this.
HOLD_POSITION_M = 0.001
HOLD_YAW_DEG = 0.05
HOLD_TURRET_DEG = 0.05
HOLD_STEPS = 30 * CONFIG.control_hz


@pytest.fixture
def bullet():
    world = World(CONFIG)
    yield BulletDynamics(CONFIG, world)
    world.close()


def steady_state(dynamics, command: DriveCommand, seconds: float = 3.0) -> tuple[float, float]:
    """Mean speed and yaw rate over the last second of holding `command`."""
    dynamics.reset(0.0, -7.0, math.pi / 2, 0.0, 0.0)
    speeds, yaw_rates = [], []
    steps = int(seconds * CONFIG.control_hz)
    for step in range(steps):
        state = dynamics.step(command)
        if step >= steps - CONFIG.control_hz:
            speeds.append(state.speed_m_s)
            yaw_rates.append(state.yaw_rate_rad_s)
    return float(np.mean(speeds)), float(np.mean(yaw_rates))


@pytest.mark.parametrize("speed, yaw_rate", [(0.4, 0.0), (0.3, 0.8), (0.0, 1.5), (0.5, -1.0), (0.2, 0.3), (0.1, -0.3)])
def test_bullet_skid_steer_drives_at_the_commanded_speed_and_yaw_rate(bullet, speed, yaw_rate):
    measured_speed, measured_yaw_rate = steady_state(bullet, DriveCommand(speed, yaw_rate))
    assert measured_speed == pytest.approx(speed, abs=0.02)
    assert measured_yaw_rate == pytest.approx(yaw_rate, abs=0.05 * abs(yaw_rate) + 0.01)


def worst_drift(dynamics, steps: int = HOLD_STEPS, brake: bool = False) -> tuple[float, float, float]:
    """The furthest the robot strays over `steps` of zero action (braking before each step
    if `brake`, as the twin does while stopped): metres, yaw and turret degrees."""
    before = dynamics.state
    position, yaw, turret = 0.0, 0.0, 0.0
    for _ in range(steps):
        if brake:
            dynamics.brake()
        state = dynamics.step(DriveCommand(0.0, 0.0))
        position = max(position, math.hypot(state.x_m - before.x_m, state.y_m - before.y_m))
        yaw = max(yaw, abs(math.degrees(state.yaw_rad - before.yaw_rad)))
        turret = max(
            turret, math.degrees(max(abs(state.pan_rad - before.pan_rad), abs(state.tilt_rad - before.tilt_rad)))
        )
    return position, yaw, turret


def reset_at_p3(dynamics, pan_rad: float, tilt_rad: float) -> None:
    start = sample_start("P3", np.random.default_rng(0), CONFIG.starts)
    dynamics.reset(start.x_m, start.y_m, start.yaw_rad, pan_rad, tilt_rad)


@pytest.mark.parametrize("pan_deg, tilt_deg", [(0.0, math.degrees(CONFIG.base_tilt_rad)), (60.0, 25.0), (-80.0, -25.0)])
def test_bullet_robot_at_rest_holds_still_at_zero_action(bullet, pan_deg, tilt_deg):
    # The previous episode drove off: a reset must hold the new pose, not the old one.
    bullet.reset(0.0, -7.0, math.pi / 2, 0.0, 0.0)
    for _ in range(30):
        bullet.step(DriveCommand(0.4, 1.0, 0.5, 0.5))
    reset_at_p3(bullet, math.radians(pan_deg), math.radians(tilt_deg))
    position, yaw, turret = worst_drift(bullet)
    assert position < HOLD_POSITION_M
    assert yaw < HOLD_YAW_DEG
    assert turret < HOLD_TURRET_DEG


@pytest.mark.parametrize(
    "command", [DriveCommand(0.4, 0.5, 0.3, 0.2), DriveCommand(-0.3, -0.8, -0.5, -0.3), DriveCommand(0.0, 1.5)]
)
def test_bullet_robot_holds_still_once_the_sticks_are_released(bullet, command):
    reset_at_p3(bullet, 0.0, 0.0)
    for _ in range(2 * CONFIG.control_hz):
        bullet.step(command)
    for _ in range(CONFIG.control_hz):  # coast to a stop: 8 drive lag time constants
        bullet.step(DriveCommand(0.0, 0.0))
    position, yaw, turret = worst_drift(bullet)
    assert position < HOLD_POSITION_M
    assert yaw < HOLD_YAW_DEG
    assert turret < HOLD_TURRET_DEG


def test_bullet_parked_robot_drives_off_as_from_rest(bullet):
    reset_at_p3(bullet, 0.0, 0.0)
    start = bullet.state
    for _ in range(CONFIG.control_hz):  # parked for a second
        bullet.step(DriveCommand(0.0, 0.0))
    states = [bullet.step(DriveCommand(0.3, 0.5)) for _ in range(3 * CONFIG.control_hz)]
    last_second = states[-CONFIG.control_hz :]
    assert np.mean([s.speed_m_s for s in last_second]) == pytest.approx(0.3, abs=0.02)
    assert np.mean([s.yaw_rate_rad_s for s in last_second]) == pytest.approx(0.5, abs=0.035)
    assert math.hypot(states[-1].x_m - start.x_m, states[-1].y_m - start.y_m) > 0.7


def test_bullet_brake_stops_at_once_and_then_holds(bullet):
    reset_at_p3(bullet, 0.0, 0.0)
    for _ in range(2 * CONFIG.control_hz):
        moving = bullet.step(DriveCommand(0.5, 0.0, 0.5, 0.5))
    assert moving.speed_m_s > 0.45
    # An e-stop: the twin brakes before every step until the next run.
    stopping_distance_m, _, _ = worst_drift(bullet, steps=6, brake=True)
    assert abs(bullet.state.speed_m_s) < 0.005  # after 0.2 s
    assert stopping_distance_m < 0.02  # coasting on the drive's lag would take 0.06 m
    position, yaw, turret = worst_drift(bullet, steps=10 * CONFIG.control_hz, brake=True)
    assert position < HOLD_POSITION_M
    assert yaw < HOLD_YAW_DEG
    assert turret < HOLD_TURRET_DEG


def test_base_task_tilt_stays_fixed_over_an_episode_at_zero_action(make_env):
    env = make_env(task="base", dynamics="bullet", start="P3")
    _, info = env.reset(seed=3)
    start = info["robot"]
    steps, truncated, terminated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(np.zeros(2, dtype=np.float32))
        steps += 1
        assert math.degrees(abs(info["turret"]["tilt"] - CONFIG.base_tilt_rad)) < HOLD_TURRET_DEG
        assert math.degrees(abs(info["turret"]["pan"])) < HOLD_TURRET_DEG
    assert steps == CONFIG.max_episode_steps and truncated
    assert math.hypot(info["robot"]["x"] - start["x"], info["robot"]["y"] - start["y"]) < HOLD_POSITION_M


def test_kinematic_model_follows_its_first_order_lag():
    kinematic = KinematicDynamics(CONFIG)
    kinematic.reset(0.0, 0.0, 0.0, 0.0, 0.0)
    tau = CONFIG.robot.drive_time_constant_s
    elapsed = 0.0
    while elapsed < tau - 1e-9:
        state = kinematic.step(DriveCommand(0.5, 1.0))
        elapsed += CONFIG.control_dt_s
    # After about one time constant: 1 - e^-1 of the way (to within one step's worth).
    expected = 1 - math.exp(-elapsed / tau)
    assert state.speed_m_s / 0.5 == pytest.approx(expected, abs=1e-9)
    assert state.yaw_rate_rad_s / 1.0 == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("model", ("kinematic", "bullet"))
def test_turret_stops_at_its_limits(model):
    world = World(CONFIG)
    dynamics = KinematicDynamics(CONFIG) if model == "kinematic" else BulletDynamics(CONFIG, world)
    try:
        dynamics.reset(0.0, -7.0, math.pi / 2, 0.0, 0.0)
        for _ in range(90):
            state = dynamics.step(DriveCommand(0.0, 0.0, 1.0, -1.0))
        assert state.pan_rad == pytest.approx(CONFIG.robot.pan_limit_rad, abs=math.radians(1))
        assert state.tilt_rad == pytest.approx(-CONFIG.robot.tilt_limit_rad, abs=math.radians(1))
        assert state.pan_rad <= CONFIG.robot.pan_limit_rad + math.radians(0.5)
    finally:
        world.close()


@pytest.mark.parametrize("task", ("base", "full"))
@pytest.mark.parametrize("start", ("P1", "P3", "P5", "random"))
def test_kinematic_and_bullet_agree_on_the_same_action_sequence(make_env, task, start):
    """Replay an expert's shot recorded on `kinematic` open loop on `bullet`."""
    kinematic = make_env(task=task, dynamics="kinematic")
    _, trace = run_episode(kinematic, ScriptedExpert(task, "steady", seed=7), seed=7, start=start)
    bullet = make_env(task=task, dynamics="bullet")
    bullet.reset(seed=7, options={"start": start})
    worst_position, worst_heading = 0.0, 0.0
    for action, recorded in zip(trace.actions, trace.infos[1:], strict=True):
        _, _, terminated, truncated, info = bullet.step(action)
        ours, theirs = info["robot"], recorded["robot"]
        worst_position = max(worst_position, math.hypot(ours["x"] - theirs["x"], ours["y"] - theirs["y"]))
        heading = abs((ours["yaw"] - theirs["yaw"] + math.pi) % (2 * math.pi) - math.pi)
        worst_heading = max(worst_heading, math.degrees(heading))
        if terminated or truncated:
            break
    assert worst_position < REPLAY_POSITION_TOLERANCE_M
    assert worst_heading < REPLAY_HEADING_TOLERANCE_DEG


def test_bullet_robot_stays_upright_on_its_wheels(make_env):
    env = make_env(task="full", dynamics="bullet", start="P1")
    expert = ScriptedExpert("full", "eager", seed=1)
    obs, _ = env.reset(seed=1)
    world = env.dynamics.world
    for _ in range(600):
        obs, _, terminated, truncated, _ = env.step(expert.act(obs))
        position, orientation = pybullet.getBasePositionAndOrientation(world.robot_id, physicsClientId=world.client)
        roll, pitch, _ = pybullet.getEulerFromQuaternion(orientation)
        assert abs(position[2] - CONFIG.robot.wheel_radius_m) < 0.01
        assert abs(roll) < math.radians(3) and abs(pitch) < math.radians(5)
        if terminated or truncated:
            break
