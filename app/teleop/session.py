"""A teleop session: one operator driving the simulated robot and recording takes.

The session steps the env once per `tick` (the WebSocket route calls it at 30 Hz on
the server's clock) with the latest controller input, and answers each step with
telemetry and a JPEG of the camera view. It is synchronous and knows nothing of
sockets, so it is tested directly.

Recording states: `idle` (free driving, nothing recorded; the episode resets itself
when it ends), `recording` (every step goes to the recorder), `paused` (the gamepad
was unplugged mid-take: the world stands still and nothing is lost until it is back),
`stopped` (the take ended, by the operator or by the episode: save or discard it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from app.library import DemoLibrary
from app.models import DemoSource
from app.recorder import Recorder
from app.teleop import protocol as p
from app.teleop.mapping import StickMapping, deadman_held, rate_limited, target_action
from robot.config import FRAME_HEIGHT_UNITS, FRAME_WIDTH_UNITS
from robot.envs.dolly_in import DollyInEnv
from robot.overlay import draw_framing_overlay
from robot.spaces import ACTION_FIELDS
from robot.video import encode_jpeg

FRAME_WIDTH = 320
FRAME_HEIGHT = 240
JPEG_QUALITY = 80
OPERATOR_INPUT_FIELDS = ("left_x", "left_y", "right_x", "right_y", "lb", "rb")
"""The raw controls stored with every recorded step."""
HUD_COLOUR = (235, 235, 235)
REC_COLOUR = (255, 60, 60)


class SessionError(RuntimeError):
    """A command that the session's state does not allow (the client gets an error message)."""


class TeleopSession:
    def __init__(
        self,
        library: DemoLibrary,
        mapping: StickMapping | None = None,
        task: str = "base",
        start: str = "P3",
        clock: Callable[[], float] = time.monotonic,
        seed: int | None = None,
    ) -> None:
        self.library = library
        self.mapping = mapping or StickMapping()
        self.clock = clock
        self.task = task
        self.start = start
        self.seed = seed
        self.state = "idle"
        self.recorder: Recorder | None = None
        self.operator = ""
        self.latest: p.InputMessage | None = None
        self._latest_at = 0.0
        self._record_started_at = 0.0
        self._paused_for = 0.0
        self._paused_since = 0.0
        self._env: DollyInEnv | None = None
        self._make_env()

    # -- env -----------------------------------------------------------------------------
    def _make_env(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env = DollyInEnv(task=self.task, start=self.start)
        self._reset()

    @property
    def env(self) -> DollyInEnv:
        assert self._env is not None
        return self._env

    def _reset(self) -> None:
        self.obs, self.info = self.env.reset(seed=self.seed, options={"start": self.start})
        self.action = [0.0] * len(ACTION_FIELDS[self.task])
        self.reward = 0.0
        self.terms = {name: 0.0 for name in self.info["reward_terms"]}
        self.step_count = 0
        self.episode_over = False

    def close(self) -> None:
        """End the session; a take in progress is kept as an incomplete demo."""
        if self.recorder is not None and self.state in ("recording", "paused", "stopped") and self.recorder.length:
            self.recorder.flush()
            assert self.recorder.demo_id is not None
            self.library.mark_incomplete(self.recorder.demo_id)
        elif self.recorder is not None and self.state != "idle":
            self.recorder.discard()
        self.recorder = None
        if self._env is not None:
            self._env.close()
            self._env = None

    # -- messages ------------------------------------------------------------------------
    def handle(self, message: Any) -> list[Any]:
        """Apply one client message; returns the messages to answer with."""
        if isinstance(message, p.InputMessage):
            self.latest = message
            self._latest_at = self.clock()
            return []
        if isinstance(message, p.PingMessage):
            return [p.Pong(t=message.t, server_time_s=self.clock())]
        match message:
            case p.ResetMessage():
                return self._on_reset(message)
            case p.TaskMessage():
                return self._on_task(message)
            case p.RecordMessage():
                return self._on_record(message)
            case p.StopMessage():
                return self._on_stop(message)
            case p.SaveMessage():
                return self._on_save(message)
            case p.DiscardMessage():
                return self._on_discard(message)
        raise SessionError(f"unknown message {message!r}")

    def _require_not_recording(self, what: str) -> None:
        if self.state != "idle":
            raise SessionError(f"cannot {what} while a take is {self.state}: save or discard it first")

    def _on_reset(self, message: p.ResetMessage) -> list[Any]:
        self._require_not_recording("reset")
        self.start = message.start
        self._reset()
        return []

    def _on_task(self, message: p.TaskMessage) -> list[Any]:
        self._require_not_recording("change the task")
        if message.task != self.task:
            self.task = message.task
            self._make_env()
        return []

    def _on_record(self, message: p.RecordMessage) -> list[Any]:
        self._require_not_recording("start another take")
        self._reset()
        self.recorder = Recorder(
            self.library,
            self.task,
            start=self.env.start_pose.name if self.env.start_pose else self.start,
            operator=message.operator,
            source=DemoSource.teleop,
            input_fields=OPERATOR_INPUT_FIELDS,
        )
        self.recorder.begin(self.obs, timestamp=0.0)
        self._record_started_at = self.clock()
        self._paused_for = 0.0
        self.state = "recording"
        return []

    def _on_stop(self, message: p.StopMessage) -> list[Any]:
        if self.state not in ("recording", "paused"):
            raise SessionError("nothing is being recorded")
        self.state = "stopped"
        return []

    def _on_save(self, message: p.SaveMessage) -> list[Any]:
        if self.recorder is None or self.state == "idle":
            raise SessionError("there is no take to save: record one first")
        if self.recorder.length == 0:
            raise SessionError("the take has no steps yet: drive a little before saving")
        self.state = "stopped"
        demo = self.recorder.save(tags=message.tags, rating=message.rating, notes=message.notes)
        self.recorder = None
        self.state = "idle"
        self._reset()
        assert demo.id is not None
        return [p.Saved(demo_id=demo.id, steps=demo.length)]

    def _on_discard(self, message: p.DiscardMessage) -> list[Any]:
        if self.recorder is None or self.state == "idle":
            raise SessionError("there is no take to discard")
        self.recorder.discard()
        self.recorder = None
        self.state = "idle"
        self._reset()
        return [p.Discarded()]

    # -- stepping ------------------------------------------------------------------------
    def _input_status(self, now: float) -> tuple[bool, bool, bool]:
        """(fresh, dead-man held, connected) of the latest input."""
        if self.latest is None:
            return False, False, False
        fresh = now - self._latest_at <= self.mapping.stale_input_s
        connected = self.latest.connected
        if self.latest.source == "keyboard":
            held = any(abs(a) > 0 for a in self.latest.axes)  # a held drive key is the dead-man
        else:
            held = deadman_held(self.latest.buttons, self.mapping)
        return fresh, held, connected

    def tick(self) -> tuple[p.Telemetry, bytes]:
        """One control step: apply the latest input, step the env, render the view."""
        now = self.clock()
        fresh, held, connected = self._input_status(now)
        if self.state == "recording" and not connected and self.latest is not None:
            self.state = "paused"  # the pad went away: hold everything until it is back
            self._paused_since = now
        elif self.state == "paused" and connected:
            self.state = "recording"
            self._paused_for += now - self._paused_since
        moving = self.state in ("idle", "recording") and not self.episode_over
        if moving:
            if fresh and held and connected and self.latest is not None:
                target = target_action(self.task, self.latest.axes, self.mapping)
                self.action = rate_limited(self.action, target, self.mapping.max_change_per_step)
            else:
                self.action = [0.0] * len(self.action)  # stale input or dead-man released: stop now
            self._step(now)
        return self._telemetry(now, fresh, held, connected), self._frame(now)

    def _step(self, now: float) -> None:
        action = np.array(self.action, dtype=np.float32)
        self.obs, self.reward, terminated, truncated, self.info = self.env.step(action)
        self.terms = self.info["reward_terms"]
        self.step_count += 1
        if self.state == "recording" and self.recorder is not None:
            raw = self._raw_input()
            self.recorder.add_step(
                action,
                self.obs,
                self.reward,
                self.info,
                terminal=terminated,
                operator_input=raw,
                timestamp=self._take_time(now),
            )
        if terminated or truncated:
            if self.state == "recording":
                self.state = "stopped"  # the take is over: the operator saves or discards it
                self.episode_over = True
            else:
                self._reset()  # free driving: start again

    def _raw_input(self) -> list[float]:
        latest = self.latest
        axes = list(latest.axes[:4]) if latest else []
        buttons = latest.buttons if latest else []
        axes += [0.0] * (4 - len(axes))
        return axes + [buttons[i] if i < len(buttons) else 0.0 for i in (4, 5)]

    def _take_time(self, now: float) -> float:
        return now - self._record_started_at - self._paused_for

    # -- output ----------------------------------------------------------------------------
    def _telemetry(self, now: float, fresh: bool, held: bool, connected: bool) -> p.Telemetry:
        framing = self.info["framing"]
        targets = self.env.config.targets
        robot, turret = self.info["robot"], self.info["turret"]
        recorder = self.recorder
        recording = p.RecordingTelemetry(
            state=self.state,  # type: ignore[arg-type]
            steps=recorder.length if recorder else 0,
            duration_s=recorder.duration_s if recorder else 0.0,
            demo_id=recorder.demo_id if recorder else None,
        )
        return p.Telemetry(
            step=self.step_count,
            time_s=self.step_count * self.env.config.control_dt_s,
            task=self.task,
            start=self.start,
            framing=p.FramingTelemetry(**framing),
            errors=p.ErrorsTelemetry(
                x=framing["x"] - targets.x if framing["visible"] else 0.0,
                y=framing["y"] - targets.y if framing["visible"] else 0.0,
                area=framing["area"] - targets.area_pct if framing["visible"] else -targets.area_pct,
            ),
            speed_m_s=robot["speed"],
            yaw_rate_rad_s=robot["yaw_rate"],
            pan_rad=turret["pan"],
            tilt_rad=turret["tilt"],
            action=list(self.action),
            reward=float(self.reward),
            reward_terms=dict(self.terms),
            outcome=self.info["outcome"],
            recording=recording,
            input=p.InputTelemetry(
                fresh=fresh,
                deadman=held,
                connected=connected,
                t=self.latest.t if self.latest else None,
                source=self.latest.source if self.latest else "none",
            ),
        )

    def _frame(self, now: float) -> bytes:
        """The camera view (3:2, with the framing overlay) above a status strip, as JPEG."""
        camera_height = round(FRAME_WIDTH * FRAME_HEIGHT_UNITS / FRAME_WIDTH_UNITS)
        view = self.env.render_camera(FRAME_WIDTH, overlay=False, height_px=camera_height)
        view = draw_framing_overlay(view, self.env.framing, self.env.config.targets, rule_of_thirds=True)
        frame = np.zeros((FRAME_HEIGHT, FRAME_WIDTH, 3), dtype=np.uint8)
        frame[:camera_height] = view
        status = f"{self.task.upper()}  {self.start}  step {self.step_count}"
        cv2.putText(frame, status, (6, FRAME_HEIGHT - 9), cv2.FONT_HERSHEY_SIMPLEX, 0.38, HUD_COLOUR, 1, cv2.LINE_AA)
        if self.state in ("recording", "paused") and self.recorder is not None:
            label = f"REC {self._take_time(now):5.1f}s" if self.state == "recording" else "PAUSED"
            cv2.circle(frame, (FRAME_WIDTH - 92, FRAME_HEIGHT - 13), 5, REC_COLOUR, -1, cv2.LINE_AA)
            cv2.putText(
                frame,
                label,
                (FRAME_WIDTH - 82, FRAME_HEIGHT - 9),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.38,
                REC_COLOUR,
                1,
                cv2.LINE_AA,
            )
        return encode_jpeg(frame, JPEG_QUALITY)

    def hello(self) -> p.Hello:
        return p.Hello(
            task=self.task,
            start=self.start,
            frame_width=FRAME_WIDTH,
            frame_height=FRAME_HEIGHT,
            control_hz=self.env.config.control_hz,
            mapping=self.mapping.model_dump(),
        )
