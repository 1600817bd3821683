"""The dolly-in gymnasium envs: `DollyIn-Base-v0` (throttle, steering) and
`DollyIn-Full-v0` (adds pan and tilt rates).

An episode starts on the arc south of the subject (see `robot.starts`) and ends with
success when the subject's area reaches the target while it is in frame, with
failure when the subject is out of frame for over a second, the robot comes within
`min_subject_distance_m` of the subject or leaves the arena, and is truncated after
`max_steps` control steps. `docs/task.md` documents every field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from robot.camera import CameraPose, PinholeCamera
from robot.config import RewardCoefficients, TaskConfig
from robot.dynamics import DriveCommand, Dynamics, make_dynamics
from robot.framing import NOT_VISIBLE, AnalyticFraming, Framing, make_framing_sensor
from robot.overlay import draw_framing_overlay
from robot.reward import centre_error, coefficients_from, reward_features, signed_weights, weighted_terms
from robot.spaces import ACTION_FIELDS, action_space, observation_bounds, observation_space, validate_task
from robot.starts import StartPose, sample_start, validate_start_spec
from robot.world import Lighting, World

FAILURES = frozenset({"subject_lost", "too_close", "left_arena"})
_MAX_START_DRAWS = 50


class DollyInEnv(gym.Env[np.ndarray, np.ndarray]):
    """A filming robot approaching a static subject to a target framing.

    Args:
        task: "base" (throttle, steering) or "full" (adds pan and tilt).
        dynamics: "kinematic" (fast, the default) or "bullet" (wheels on the floor).
        sensor: "analytic" (default), "segmentation" or "detector".
        start: a start spec of `robot.starts` ("P1".."P5", "low", "moderate",
            "high", "left", "centre", "right" or "random"); `reset(options={"start": ...})`
            overrides it for one episode.
        reward: reward coefficients (`RewardCoefficients` or a dict of some of its fields).
        max_steps: episode limit in control steps (30 per second).
        render_mode: None or "rgb_array" (the camera view with the framing overlay).
        vary_lighting: draw the light of rendered images anew each episode.
        info: "full" (default: framing, pose, turret, reward terms, outcome) or "minimal"
            (outcome and success only, for learners that read nothing else: vectorised envs
            copy every info every step).
        config: the whole task configuration, for experiments beyond the options above.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        task: str = "base",
        dynamics: str = "kinematic",
        sensor: str = "analytic",
        start: str = "random",
        reward: RewardCoefficients | Mapping[str, float] | None = None,
        max_steps: int | None = None,
        render_mode: str | None = None,
        vary_lighting: bool = True,
        info: str = "full",
        config: TaskConfig | None = None,
    ) -> None:
        self.task = validate_task(task)
        self.config = config or TaskConfig()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unsupported render_mode {render_mode!r}; use None or 'rgb_array'")
        self.render_mode = render_mode
        self.start_spec = validate_start_spec(start)
        self.reward_coefficients = coefficients_from(reward)
        self.max_steps = int(max_steps if max_steps is not None else self.config.max_episode_steps)
        if self.max_steps < 1:
            raise ValueError("max_steps must be at least 1")
        self.vary_lighting = vary_lighting
        if info not in ("full", "minimal"):
            raise ValueError(f"info must be 'full' or 'minimal', got {info!r}")
        self.full_info = info == "full"
        self.full_control = self.task == "full"

        self.observation_space = observation_space(self.task)
        self.action_space = action_space(self.task)
        self._obs_low, self._obs_high = observation_bounds(self.task)
        self._action_size = len(ACTION_FIELDS[self.task])

        self.camera = PinholeCamera(self.config.camera)
        self._world: World | None = None
        self.dynamics: Dynamics = make_dynamics(dynamics, self.config, self._get_world)
        self.sensor = make_framing_sensor(sensor, self.camera, self.config.subject)
        # Starts are checked for visibility with the exact projection, whatever the sensor.
        self._start_check = AnalyticFraming(self.camera, self.config.subject)
        self._weights = signed_weights(self.reward_coefficients)

        robot = self.config.robot
        self._action_scale = (
            robot.max_speed_m_s,
            robot.max_yaw_rate_rad_s,
            robot.max_pan_rate_rad_s,
            robot.max_tilt_rate_rad_s,
        )
        self._lost_limit_steps = round(self.config.lost_subject_limit_s * self.config.control_hz)
        self._reset_bookkeeping()

    # -- lifecycle ------------------------------------------------------------------
    def _get_world(self) -> World:
        """The PyBullet world, built on first need (kinematic + analytic never needs it)."""
        if self._world is None:
            self._world = World(self.config)
        return self._world

    def _reset_bookkeeping(self) -> None:
        self.start_pose: StartPose | None = None
        self.lighting = Lighting()
        self.framing: Framing = NOT_VISIBLE
        self._camera_pose: CameraPose | None = None
        self._prev_action = [0.0] * self._action_size
        self._last_seen = (0.0, 0.0, -1.0)  # x_error, y_error, area_error
        self._prev_area = 0.0
        self._lost_steps = 0
        self._steps = 0
        self._outcome: str | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        spec = validate_start_spec(options.get("start", self.start_spec))
        self._reset_bookkeeping()
        pan = 0.0
        tilt = 0.0 if self.full_control else self.config.base_tilt_rad
        for _ in range(_MAX_START_DRAWS):
            start = sample_start(spec, self.np_random, self.config.starts)
            self.dynamics.reset(start.x_m, start.y_m, start.yaw_rad, pan, tilt)
            if self._start_check.measure(self.dynamics.camera_pose(), None, None).visible:
                break
        else:  # pragma: no cover - the start ranges of StartConfig always see the subject
            raise RuntimeError(f"no start of {spec!r} sees the subject; check StartConfig")
        self.start_pose = start
        self.lighting = Lighting.sample(self.np_random) if self.vary_lighting else Lighting()
        self._prev_area = self._track_subject(self._measure())
        return self._observation(), self._info({name: 0.0 for name in self._weights})

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None

    # -- stepping -------------------------------------------------------------------
    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self.start_pose is None:
            raise RuntimeError("call reset() before step()")
        if self._outcome is not None:
            raise RuntimeError(f"the episode has ended ({self._outcome}); call reset()")
        act = self._validated_action(action)
        scale = self._action_scale
        if self.full_control:
            command = DriveCommand(act[0] * scale[0], act[1] * scale[1], act[2] * scale[2], act[3] * scale[3])
        else:
            command = DriveCommand(act[0] * scale[0], act[1] * scale[1])
        state = self.dynamics.step(command)
        self._steps += 1
        framing = self._measure()
        area = self._track_subject(framing)
        area_change = area - self._prev_area
        self._prev_area = area

        outcome = self._check_outcome(state.x_m, state.y_m, framing.visible, area)
        self._outcome = outcome
        prev = self._prev_action
        features = reward_features(
            area_change,
            centre_error(self._last_seen[0], self._last_seen[1], framing.visible),
            act[1] - prev[1],
            act[2] - prev[2] if self.full_control else 0.0,
            act[3] - prev[3] if self.full_control else 0.0,
            outcome == "success",
            outcome in FAILURES,
        )
        terms = weighted_terms(features, self._weights)
        reward = sum(terms.values())
        self._prev_action = act
        terminated = outcome is not None and outcome != "timeout"
        truncated = outcome == "timeout"
        return self._observation(), float(reward), terminated, truncated, self._info(terms)

    def _track_subject(self, framing: Framing) -> float:
        """Remember the last framing errors seen and count unseen steps; returns the area."""
        if not framing.visible:
            self._lost_steps += 1
            return 0.0
        targets = self.config.targets
        area = framing.area_pct
        self._last_seen = (
            (framing.x - targets.x) / targets.x,
            (framing.y - targets.y) / targets.y,
            area / targets.area_pct - 1.0,
        )
        self._lost_steps = 0
        return area

    def _validated_action(self, action: Any) -> list[float]:
        """Reject malformed and non-finite actions; clip the rest to [-1, 1]."""
        try:
            values = np.asarray(action, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as error:
            raise ValueError(f"action must be {self._action_size} numbers, got {action!r}") from error
        if values.shape[0] != self._action_size:
            raise ValueError(
                f"action must have {self._action_size} values "
                f"({', '.join(ACTION_FIELDS[self.task])}), got {values.shape[0]}"
            )
        if not np.isfinite(values).all():
            raise ValueError(f"action contains NaN or infinite values: {values.tolist()}")
        return np.clip(values, -1.0, 1.0).tolist()

    def _check_outcome(self, x_m: float, y_m: float, visible: bool, area: float) -> str | None:
        cfg = self.config
        if visible and area >= cfg.targets.area_pct:
            return "success"
        if self._lost_steps > self._lost_limit_steps:
            return "subject_lost"
        if math.hypot(x_m, y_m) < cfg.min_subject_distance_m:
            return "too_close"
        if abs(x_m) > cfg.arena_half_size_m or abs(y_m) > cfg.arena_half_size_m:
            return "left_arena"
        if self._steps >= self.max_steps:
            return "timeout"
        return None

    def _measure(self) -> Framing:
        pose = self.dynamics.camera_pose()
        world = None
        if self.sensor.needs_world:
            world = self._get_world()
            self.dynamics.show_in(world)
        self._camera_pose = pose
        self.framing = self.sensor.measure(pose, world, self.lighting)
        return self.framing

    def _observation(self) -> np.ndarray:
        state = self.dynamics.state
        robot = self.config.robot
        x_error, y_error, area_error = self._last_seen
        values = [
            x_error,
            y_error,
            area_error,
            1.0 if self.framing.visible else 0.0,
            state.speed_m_s / robot.max_speed_m_s,
            state.yaw_rate_rad_s / robot.max_yaw_rate_rad_s,
        ]
        if self.full_control:
            values += [state.pan_rad / robot.pan_limit_rad, state.tilt_rad / robot.tilt_limit_rad]
        values += self._prev_action
        observation = np.array(values, dtype=np.float32)
        return np.clip(observation, self._obs_low, self._obs_high, out=observation)

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        if not self.full_info:
            return {"outcome": self._outcome, "is_success": self._outcome == "success"}
        state = self.dynamics.state
        framing = self.framing
        assert self.start_pose is not None
        return {
            "framing": {
                "x": framing.x,
                "y": framing.y,
                "area": framing.area_pct,
                "visible": framing.visible,
            },
            "robot": {
                "x": state.x_m,
                "y": state.y_m,
                "yaw": state.yaw_rad,
                "speed": state.speed_m_s,
                "yaw_rate": state.yaw_rate_rad_s,
            },
            "turret": {"pan": state.pan_rad, "tilt": state.tilt_rad},
            "reward_terms": terms,
            "outcome": self._outcome,
            "is_success": self._outcome == "success",
            "start": self.start_pose.name,
            "step": self._steps,
        }

    # -- rendering ------------------------------------------------------------------
    def render(self) -> np.ndarray | None:  # type: ignore[override]  # gymnasium's RenderFrame is a TypeVar
        if self.render_mode != "rgb_array":
            return None
        return self.render_camera(self.config.camera.render_width_px)

    def render_camera(self, width_px: int, overlay: bool = True, height_px: int | None = None) -> np.ndarray:
        """The robot's camera view now, at any size, with or without the overlay."""
        if self._camera_pose is None:
            raise RuntimeError("call reset() before rendering")
        world = self._get_world()
        self.dynamics.show_in(world)
        rgb = world.render_rgb(self._camera_pose, width_px, self.lighting, height_px)
        if not overlay:
            return rgb
        return draw_framing_overlay(rgb, self.framing, self.config.targets)
