"""How the robot moves: two models behind one interface.

- `kinematic` (default): a unicycle with first-order actuator lag, integrated in
  closed form once per control step. Pure Python arithmetic, no physics engine:
  the fast model that training runs on.
- `bullet`: the URDF's four wheels on the floor with friction, driven by velocity
  motors as a skid-steer, stepped at the physics rate. Slower; the "real" twin's.

Both take the same `DriveCommand` (already scaled to physical units and clipped to
the robot's limits) once per control step and report the same `RobotState`.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Iterable, Sequence
from typing import NamedTuple

import pybullet

from robot.camera import CameraPose, turret_camera_pose
from robot.config import DYNAMICS_NAMES, RobotConfig, TaskConfig
from robot.world import World


class DriveCommand(NamedTuple):
    """What the robot is asked to do for one control step."""

    speed_m_s: float
    yaw_rate_rad_s: float
    pan_rate_rad_s: float = 0.0
    tilt_rate_rad_s: float = 0.0


class RobotState(NamedTuple):
    """The robot's pose and motion after a control step."""

    x_m: float
    y_m: float
    yaw_rad: float
    speed_m_s: float
    """Forward speed of the base (negative when reversing)."""
    yaw_rate_rad_s: float
    pan_rad: float
    tilt_rad: float


def action_scales(robot: RobotConfig) -> tuple[float, float, float, float]:
    """What an action of 1 means for throttle, steering, pan and tilt: the robot's top rates."""
    return (robot.max_speed_m_s, robot.max_yaw_rate_rad_s, robot.max_pan_rate_rad_s, robot.max_tilt_rate_rad_s)


def command_from_action(action: Iterable[float], scales: Sequence[float]) -> DriveCommand:
    """An action in [-1, 1] per field (throttle, steering[, pan, tilt]) in the robot's units."""
    return DriveCommand(*(float(a) * s for a, s in zip(action, scales, strict=False)))


def action_from_command(command: DriveCommand, scales: Sequence[float], size: int) -> list[float]:
    """The inverse of `command_from_action` for the first `size` fields."""
    return [value / scale for value, scale in zip(command[:size], scales[:size], strict=True)]


def lag_factor(dt_s: float, time_constant_s: float) -> float:
    """Fraction of the gap to the command that a first-order lag closes in `dt_s`."""
    return 1.0 - math.exp(-dt_s / time_constant_s) if time_constant_s > 0 else 1.0


class Dynamics(abc.ABC):
    """A robot model: reset to a pose, step with a command, report state and camera pose."""

    name: str

    def __init__(self, config: TaskConfig) -> None:
        self.config = config
        self.dt_s = config.control_dt_s
        self.drive_lag = lag_factor(self.dt_s, config.robot.drive_time_constant_s)
        self.turret_lag = lag_factor(self.dt_s, config.robot.turret_time_constant_s)

    @abc.abstractmethod
    def reset(self, x_m: float, y_m: float, yaw_rad: float, pan_rad: float, tilt_rad: float) -> RobotState:
        """Place the robot at rest."""

    @abc.abstractmethod
    def step(self, command: DriveCommand) -> RobotState:
        """Advance one control step under `command`."""

    @abc.abstractmethod
    def camera_pose(self) -> CameraPose:
        """The camera's pose now."""

    @property
    @abc.abstractmethod
    def state(self) -> RobotState:
        """The robot's state now."""

    def show_in(self, world: World) -> None:  # noqa: B027 - a hook: physics models are there already
        """Put the robot's body where the model says it is, before `world` renders."""


def _clip(value: float, limit: float) -> float:
    return limit if value > limit else -limit if value < -limit else value


class KinematicDynamics(Dynamics):
    name = "kinematic"

    def __init__(self, config: TaskConfig) -> None:
        super().__init__(config)
        self._state = RobotState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._pan_rate = 0.0
        self._tilt_rate = 0.0

    @property
    def state(self) -> RobotState:
        return self._state

    def reset(self, x_m: float, y_m: float, yaw_rad: float, pan_rad: float, tilt_rad: float) -> RobotState:
        self._state = RobotState(x_m, y_m, yaw_rad, 0.0, 0.0, pan_rad, tilt_rad)
        self._pan_rate = self._tilt_rate = 0.0
        return self._state

    def step(self, command: DriveCommand) -> RobotState:
        s, dt, robot = self._state, self.dt_s, self.config.robot
        speed = s.speed_m_s + self.drive_lag * (command.speed_m_s - s.speed_m_s)
        yaw_rate = s.yaw_rate_rad_s + self.drive_lag * (command.yaw_rate_rad_s - s.yaw_rate_rad_s)
        # Integrate with the step's mean speeds along the mid-step heading (second order).
        mean_speed = 0.5 * (s.speed_m_s + speed)
        mean_yaw_rate = 0.5 * (s.yaw_rate_rad_s + yaw_rate)
        heading = s.yaw_rad + 0.5 * mean_yaw_rate * dt
        yaw = s.yaw_rad + mean_yaw_rate * dt
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        x = s.x_m + mean_speed * math.cos(heading) * dt
        y = s.y_m + mean_speed * math.sin(heading) * dt

        self._pan_rate += self.turret_lag * (command.pan_rate_rad_s - self._pan_rate)
        self._tilt_rate += self.turret_lag * (command.tilt_rate_rad_s - self._tilt_rate)
        pan = _clip(s.pan_rad + self._pan_rate * dt, robot.pan_limit_rad)
        tilt = _clip(s.tilt_rad + self._tilt_rate * dt, robot.tilt_limit_rad)
        if pan != s.pan_rad + self._pan_rate * dt:
            self._pan_rate = 0.0  # at the end stop
        if tilt != s.tilt_rad + self._tilt_rate * dt:
            self._tilt_rate = 0.0
        self._state = RobotState(x, y, yaw, speed, yaw_rate, pan, tilt)
        return self._state

    def camera_pose(self) -> CameraPose:
        s = self._state
        return turret_camera_pose(s.x_m, s.y_m, s.yaw_rad, s.pan_rad, s.tilt_rad, self.config.robot)

    def show_in(self, world: World) -> None:
        # The robot never sees itself, but a body left at an old pose would be seen.
        s = self._state
        world.place_robot(s.x_m, s.y_m, s.yaw_rad, s.pan_rad, s.tilt_rad)


class BulletDynamics(Dynamics):
    """Skid-steer on four wheels with floor friction, in the world's physics."""

    name = "bullet"
    wheel_torque_nm = 1.2
    """Per-wheel motor torque limit: about 4 m/s^2 of acceleration for 5 kg."""
    turret_torque_nm = 2.0

    def __init__(self, config: TaskConfig, world: World) -> None:
        super().__init__(config)
        self.world = world
        self.substeps = config.physics_steps_per_control
        self._command = DriveCommand(0.0, 0.0)
        self._state = RobotState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        # Saved right after the world is built: restoring it at every reset clears the
        # solver's warm-start caches, so that episodes replay exactly.
        self._initial_state_id = pybullet.saveState(physicsClientId=world.client)

    @property
    def state(self) -> RobotState:
        return self._state

    def reset(self, x_m: float, y_m: float, yaw_rad: float, pan_rad: float, tilt_rad: float) -> RobotState:
        pybullet.restoreState(self._initial_state_id, physicsClientId=self.world.client)
        self.world.place_robot(x_m, y_m, yaw_rad, pan_rad, tilt_rad)
        self._command = DriveCommand(0.0, 0.0)
        self._state = RobotState(x_m, y_m, yaw_rad, 0.0, 0.0, pan_rad, tilt_rad)
        return self._state

    def step(self, command: DriveCommand) -> RobotState:
        world, cid, robot = self.world, self.world.client, self.config.robot
        lag, turret_lag = self.drive_lag, self.turret_lag
        previous = self._command
        # The same first-order lag as the kinematic model, on the motor set-points.
        lagged = DriveCommand(
            previous.speed_m_s + lag * (command.speed_m_s - previous.speed_m_s),
            previous.yaw_rate_rad_s + lag * (command.yaw_rate_rad_s - previous.yaw_rate_rad_s),
            previous.pan_rate_rad_s + turret_lag * (command.pan_rate_rad_s - previous.pan_rate_rad_s),
            previous.tilt_rate_rad_s + turret_lag * (command.tilt_rate_rad_s - previous.tilt_rate_rad_s),
        )
        self._command = lagged
        half_track = 0.5 * robot.track_width_m * robot.skid_steer_factor
        left = (lagged.speed_m_s - lagged.yaw_rate_rad_s * half_track) / robot.wheel_radius_m
        right = (lagged.speed_m_s + lagged.yaw_rate_rad_s * half_track) / robot.wheel_radius_m
        pan_rate = self._turret_rate(lagged.pan_rate_rad_s, self._state.pan_rad, robot.pan_limit_rad)
        tilt_rate = self._turret_rate(lagged.tilt_rate_rad_s, self._state.tilt_rad, robot.tilt_limit_rad)
        pybullet.setJointMotorControlArray(
            world.robot_id,
            [*world.wheel_joints, world.pan_joint, world.tilt_joint],
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[left, left, right, right, pan_rate, tilt_rate],
            forces=[self.wheel_torque_nm] * 4 + [self.turret_torque_nm] * 2,
            physicsClientId=cid,
        )
        for _ in range(self.substeps):
            pybullet.stepSimulation(physicsClientId=cid)
        self._state = self._read_state()
        return self._state

    def brake(self) -> None:
        """Drop the lagged motor set-points to zero: the next step drives to standstill at
        the motors' torque limit, without the actuator lag (an e-stop)."""
        self._command = DriveCommand(0.0, 0.0)

    @staticmethod
    def _turret_rate(rate: float, angle: float, limit: float) -> float:
        """Stop a turret motor that pushes into its end stop."""
        if (angle >= limit and rate > 0) or (angle <= -limit and rate < 0):
            return 0.0
        return rate

    def _read_state(self) -> RobotState:
        world, cid = self.world, self.world.client
        position, orientation = pybullet.getBasePositionAndOrientation(world.robot_id, physicsClientId=cid)
        linear, angular = pybullet.getBaseVelocity(world.robot_id, physicsClientId=cid)
        yaw = pybullet.getEulerFromQuaternion(orientation)[2]
        (pan, _, _, _), (tilt, _, _, _) = pybullet.getJointStates(
            world.robot_id, [world.pan_joint, world.tilt_joint], physicsClientId=cid
        )
        speed = linear[0] * math.cos(yaw) + linear[1] * math.sin(yaw)
        return RobotState(position[0], position[1], yaw, speed, angular[2], pan, tilt)

    def camera_pose(self) -> CameraPose:
        return self.world.camera_pose()


def make_dynamics(name: str, config: TaskConfig, world_factory: Callable[[], World]) -> Dynamics:
    """Build a dynamics model by name; `world_factory` gives the (shared) world on demand."""
    if name == "kinematic":
        return KinematicDynamics(config)
    if name == "bullet":
        return BulletDynamics(config, world_factory())
    raise ValueError(f"unknown dynamics {name!r}; choose one of {', '.join(DYNAMICS_NAMES)}")
