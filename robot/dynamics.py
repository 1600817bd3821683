"""How the robot moves: two models behind one interface.

- `kinematic` (default): a unicycle with first-order actuator lag, integrated in
  closed form once per control step. Pure Python arithmetic, no physics engine:
  the fast model that training runs on.
- `bullet`: the URDF's four wheels on the floor with friction, driven as a skid-steer
  by servo motors that track the commanded rates and hold position at rest, stepped at
  the physics rate. Slower; the "real" twin's.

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
    """Skid-steer on four wheels with floor friction, in the world's physics.

    Every joint (four wheels, pan, tilt) is a servo on a position set-point that moves
    with its commanded rate, as a real robot's motor controllers do: a moving joint
    tracks its rate as a velocity motor would, and a zero rate holds the joint where
    it is (a holding torque). Velocity motors alone have no position feedback, so
    gravity on the turret's offset masses and the solver's slack let a robot at rest
    creep (1.1 mm/s backwards, its tilt 1 deg in 30 s). A parked robot's base is held
    by a parking brake (see `_engage_parking_brake`).
    """

    name = "bullet"
    wheel_torque_nm = 1.2
    """Per-wheel motor torque limit: about 4 m/s^2 of acceleration for 5 kg."""
    turret_torque_nm = 2.0
    position_gain = 0.2
    """Fraction of a joint's position error that its servo corrects per physics step on
    top of the commanded rate (PyBullet's positionGain): an error closes with a time
    constant of about 20 ms at 240 Hz. The velocity gain is 1: each joint moves at the
    commanded rate exactly."""
    parked_wheel_rate_rad_s = 0.01
    """Below this commanded wheel rate (0.4 mm/s at the tread) the drive is idle."""
    parked_speed_m_s = 0.001
    parked_yaw_rate_rad_s = 0.01
    """An idle robot slower than these is at a standstill, and its parking brake engages."""
    parking_brake_force_n = 50.0
    """Force limit of the parking brake's hold on the base: about the tyres' static grip,
    friction 1 times the robot's weight."""
    max_following_error_rad = 0.02
    """How far a set-point may run ahead of its joint (about 1 mm of tread), as a servo
    drive's following-error limit: a joint held back at its torque limit (a hard
    reversal) catches up this much at most afterwards instead of winding up."""

    def __init__(self, config: TaskConfig, world: World) -> None:
        super().__init__(config)
        self.world = world
        self.substeps = config.physics_steps_per_control
        self._physics_dt_s = 1.0 / config.physics_hz
        self._joints = [*world.wheel_joints, world.pan_joint, world.tilt_joint]
        self._forces = [self.wheel_torque_nm] * 4 + [self.turret_torque_nm] * 2
        self._position_gains = [self.position_gain] * 6
        self._velocity_gains = [1.0] * 6
        self._command = DriveCommand(0.0, 0.0)
        self._state = RobotState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._positions = [0.0] * 6
        """The joints' angles after the last step, in `_joints` order."""
        self._targets = [0.0] * 6
        """The servos' set-points: each the integral of its joint's commanded rate."""
        self._parking_brake: int | None = None
        """The PyBullet constraint pinning the base while parked, if it is."""
        # Saved right after the world is built: restoring it at every reset clears the
        # solver's warm-start caches, so that episodes replay exactly.
        self._initial_state_id = pybullet.saveState(physicsClientId=world.client)

    @property
    def state(self) -> RobotState:
        return self._state

    def reset(self, x_m: float, y_m: float, yaw_rad: float, pan_rad: float, tilt_rad: float) -> RobotState:
        self._release_parking_brake()  # the saved state has no such constraint
        pybullet.restoreState(self._initial_state_id, physicsClientId=self.world.client)
        self.world.place_robot(x_m, y_m, yaw_rad, pan_rad, tilt_rad)
        self._command = DriveCommand(0.0, 0.0)
        self._state = RobotState(x_m, y_m, yaw_rad, 0.0, 0.0, pan_rad, tilt_rad)
        # `place_robot` zeroes the wheel angles: the servos hold the placed pose.
        self._positions = [0.0, 0.0, 0.0, 0.0, pan_rad, tilt_rad]
        self._targets = list(self._positions)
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
        rates = [left, left, right, right, pan_rate, tilt_rate]
        idle = abs(left) < self.parked_wheel_rate_rad_s and abs(right) < self.parked_wheel_rate_rad_s
        if not idle:
            self._release_parking_brake()
        elif self._parking_brake is None and self._at_standstill():
            self._engage_parking_brake()
        targets = self._servo_targets()
        turret_limits = ((4, robot.pan_limit_rad), (5, robot.tilt_limit_rad))
        dt = self._physics_dt_s
        for _ in range(self.substeps):
            pybullet.setJointMotorControlArray(
                world.robot_id,
                self._joints,
                pybullet.POSITION_CONTROL,
                targetPositions=targets,
                targetVelocities=rates,
                forces=self._forces,
                positionGains=self._position_gains,
                velocityGains=self._velocity_gains,
                physicsClientId=cid,
            )
            pybullet.stepSimulation(physicsClientId=cid)
            # The set-points move on with the rates at the physics rate (a servo compares
            # its set-point with where the joint is at the start of a physics step), so
            # the position term stays zero while a joint keeps pace with its rate.
            for joint in range(6):
                targets[joint] += rates[joint] * dt
            for joint, limit in turret_limits:
                if abs(targets[joint]) > limit:  # the turret's set-point stops at its end stop
                    targets[joint] = math.copysign(limit, targets[joint])
                    rates[joint] = 0.0
        self._targets = targets
        self._state = self._read_state()
        return self._state

    def _at_standstill(self) -> bool:
        state = self._state
        return abs(state.speed_m_s) < self.parked_speed_m_s and abs(state.yaw_rate_rad_s) < self.parked_yaw_rate_rad_s

    def _engage_parking_brake(self) -> None:
        """Pin the base where it stands, up to the tyres' static grip.

        PyBullet solves friction on velocities, so it has no static friction: a robot
        standing on held wheels still creeps on its tyres (about 1 mm and 0.6 deg of yaw
        in 30 s), and friction anchors, which would fix that, cost about 60% more
        physics work per step while the wheels roll. A force-limited fixed constraint
        is the static grip of a parked robot's tyres and costs nothing while driving:
        it engages at a standstill and lets go as soon as the drive moves.
        """
        world, cid = self.world, self.world.client
        position, orientation = pybullet.getBasePositionAndOrientation(world.robot_id, physicsClientId=cid)
        constraint = pybullet.createConstraint(
            world.robot_id,
            -1,
            -1,
            -1,
            pybullet.JOINT_FIXED,
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            position,
            childFrameOrientation=orientation,
            physicsClientId=cid,
        )
        pybullet.changeConstraint(constraint, maxForce=self.parking_brake_force_n, physicsClientId=cid)
        self._parking_brake = constraint

    def _release_parking_brake(self) -> None:
        if self._parking_brake is not None:
            pybullet.removeConstraint(self._parking_brake, physicsClientId=self.world.client)
            self._parking_brake = None

    def _servo_targets(self) -> list[float]:
        """This step's starting set-points: last step's, within the following-error limit
        of the joints, the front and rear wheel of each side sharing one error.

        A skid-steer's two wheels on a side roll together (the base is rigid), so two
        servos that disagree about where to go can only fight through the tyres until
        these slip: that fight scatters the yaw rate of a turn by up to 2% and slews a
        stopping robot. One error per side (the side's mean) still keeps the side where
        it was asked to be.
        """
        limit, positions = self.max_following_error_rad, self._positions
        targets = [
            min(max(target, position - limit), position + limit)
            for target, position in zip(self._targets, positions, strict=True)
        ]
        for front, rear in ((0, 1), (2, 3)):
            side_error = 0.5 * (targets[front] - positions[front] + targets[rear] - positions[rear])
            targets[front] = positions[front] + side_error
            targets[rear] = positions[rear] + side_error
        return targets

    def brake(self) -> None:
        """Drop the lagged rates to zero: the servos' set-points stop where they are (within
        the following-error limit of the joints), so the next step drives to standstill at
        the motors' torque limit, without the actuator lag (an e-stop), and the robot
        stays there however often it is called."""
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
        self._positions = [
            joint[0] for joint in pybullet.getJointStates(world.robot_id, self._joints, physicsClientId=cid)
        ]
        pan, tilt = self._positions[4], self._positions[5]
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
