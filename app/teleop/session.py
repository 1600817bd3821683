"""A teleop session: one operator driving the simulated robot and recording takes.

The session steps the env once per `tick` (the WebSocket route calls it at 30 Hz on
the server's clock) with the latest controller input, and answers each step with
telemetry and a JPEG of the camera view. It is synchronous and knows nothing of
sockets, so it is tested directly.

Recording states: `idle` (free driving, nothing recorded; the episode resets itself
when it ends), `recording` (every step goes to the recorder), `paused` (the world
stands still and nothing is lost: the gamepad was unplugged mid-take, until it is back;
or the take's periodic flush failed, until a retry succeeds), `stopped` (the take
ended, by the operator or by the episode: save or discard it).

The session drives one shot of `robot.shots` (dolly-in by default; `shot` and `task`
messages choose it between takes): its env, its targets on the overlay, and the shot a
recorded take is tagged with. A shot the session's task does not allow (a truck or the
arc in Base control) or an unknown one is refused and changes nothing.

A rollout (`rollout` message) is a take that a registered policy drives: each step the
policy acts on the observation, unless the operator holds the dead-man (or a keyboard
drive key), when the controller's action replaces the policy's from that step on, rate
limited from the action the robot had; releasing hands back. Every recorded step says
who drove it (the demo's `intervention` flags), and telemetry's `driver` says so live.
Outside a take the policy does nothing: free driving is the operator's alone.

A flush that fails does not end the session: the session logs it, tells the client
once (an `error` with `about: "flush"`, from `pop_messages`), keeps the steps in memory
and tries the flush again every `STORAGE_RETRY_S` on its clock
(`app.teleop.storage_outage`); telemetry says `paused_reason: "storage"` meanwhile.

What the operator sees of each step, the camera frame and the telemetry, is drawn by
`app.teleop.view`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from app.library.demos import DemoLibrary
from app.library.recorder import FlushError, Recorder
from app.models import DemoSource
from app.teleop import protocol as p
from app.teleop.mapping import StickMapping, drive_held, rate_limited, target_action
from app.teleop.rollout import PolicyLoader, RolloutPolicyError
from app.teleop.storage_outage import StorageOutage
from app.teleop.view import FRAME_HEIGHT, FRAME_WIDTH, render_frame, step_telemetry
from robot.agent.policy import OnnxPolicy
from robot.envs.dolly_in import DollyInEnv
from robot.shots import DEFAULT_SHOT, SHOT_NAMES, SHOT_TITLES, SHOTS
from robot.spaces import ACTION_FIELDS

OPERATOR_INPUT_FIELDS = ("left_x", "left_y", "right_x", "right_y", "lb", "rb")
"""The raw controls stored with every recorded step."""

log = logging.getLogger(__name__)


class SessionError(RuntimeError):
    """A command that the session's state does not allow (the client gets an error message)."""


def checked_shot(shot: str, task: str) -> str:
    """`shot`, if it is one of the vocabulary and `task` allows it; else SessionError saying why."""
    if shot not in SHOT_NAMES:
        raise SessionError(f"unknown shot {shot!r}; choose one of {', '.join(SHOT_NAMES)}")
    allowed = SHOTS[shot].tasks
    if task not in allowed:
        needs = " or ".join(t.capitalize() for t in allowed)
        raise SessionError(
            f"{SHOT_TITLES[shot]} needs {needs} control, not {task.capitalize()}: change the control first"
        )
    return shot


class TeleopSession:
    def __init__(
        self,
        library: DemoLibrary,
        mapping: StickMapping | None = None,
        task: str = "base",
        start: str = "P3",
        clock: Callable[[], float] = time.monotonic,
        seed: int | None = None,
        load_policy: PolicyLoader | None = None,
        shot: str = DEFAULT_SHOT,
    ) -> None:
        """`load_policy` gives rollouts their policy (`app.teleop.rollout.registry_loader`);
        without it the session refuses rollouts. `shot` must allow `task` (`checked_shot`)."""
        self.library = library
        self.load_policy = load_policy
        self.policy: OnnxPolicy | None = None
        """The policy of the rollout in progress (None outside one)."""
        self.policy_id: int | None = None
        """Its id in the registry (the rollout message's, which names the row)."""
        self.driver: p.Driver = "you"
        self.mapping = mapping or StickMapping()
        self.clock = clock
        self.task = task
        self.shot = checked_shot(shot, task)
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
        self.paused_reason: p.PauseReason | None = None
        """Why the take is paused (None unless `state` is "paused")."""
        self.storage = StorageOutage()
        self._pad_lost = False
        self._outbox: list[Any] = []
        self._stepped_at = 0.0
        self._env: DollyInEnv | None = None
        self._make_env()

    @property
    def storage_error(self) -> str | None:
        """Why the take in progress cannot be written, until a flush succeeds again."""
        return self.storage.error

    # -- env -----------------------------------------------------------------------------
    def _make_env(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env = DollyInEnv(task=self.task, shot=self.shot, start=self.start)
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
        """End the session; a take in progress is kept as an incomplete demo.

        A storage that cannot be written keeps what the last good flush wrote; the
        env is closed whatever happens, so the robot is freed for the next tab.
        """
        recorder, self.recorder = self.recorder, None
        try:
            if recorder is not None and self.state in ("recording", "paused", "stopped") and recorder.length:
                try:
                    recorder.flush()
                except Exception as error:
                    log.warning("teleop: the take's last flush failed (%s); it keeps its last flushed steps", error)
                assert recorder.demo_id is not None
                self.library.mark_incomplete(recorder.demo_id)
            elif recorder is not None and self.state != "idle":
                recorder.discard()
        finally:
            self._close_env()

    def _close_env(self) -> None:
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
            case p.ShotMessage():
                return self._on_shot(message)
            case p.RecordMessage():
                return self._on_record(message)
            case p.RolloutMessage():
                return self._on_rollout(message)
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
        self._switch(message.task, checked_shot(message.shot or self.shot, message.task))
        return []

    def _on_shot(self, message: p.ShotMessage) -> list[Any]:
        self._require_not_recording("change the shot")
        self._switch(self.task, checked_shot(message.shot, self.task))
        return []

    def _switch(self, task: str, shot: str) -> None:
        """Drive `task` and `shot` (checked) from now on: a new env when either changes."""
        if (task, shot) != (self.task, self.shot):
            self.task, self.shot = task, shot
            self._make_env()

    def pop_messages(self) -> list[Any]:
        """What the session has to tell the client beyond telemetry (a failed flush), once."""
        messages, self._outbox = self._outbox, []
        return messages

    def _on_record(self, message: p.RecordMessage) -> list[Any]:
        self._require_not_recording("start another take")
        self._begin_take(message.operator, policy=None, policy_id=None)
        return []

    def _on_rollout(self, message: p.RolloutMessage) -> list[Any]:
        self._require_not_recording("start a rollout")
        if self.load_policy is None:
            raise SessionError("this studio cannot run policies in teleop sessions")
        try:
            policy, shot = self.load_policy(message.policy_id)
        except RolloutPolicyError as error:
            raise SessionError(str(error)) from None
        self._switch(policy.task, checked_shot(shot, policy.task))  # a truck policy runs a truck
        self.start = message.start
        self._begin_take(message.operator, policy=policy, policy_id=message.policy_id)
        return []

    def _begin_take(self, operator: str, policy: OnnxPolicy | None, policy_id: int | None) -> None:
        self._reset()
        self.policy, self.policy_id = policy, policy_id
        self.driver = "policy" if policy is not None else "you"
        self.recorder = Recorder(
            self.library,
            self.task,
            start=self.env.start_pose.name if self.env.start_pose else self.start,
            operator=operator,
            source=DemoSource.teleop,
            input_fields=OPERATOR_INPUT_FIELDS,
            policy_id=policy_id,
            shot=self.shot,
        )
        self.recorder.begin(self.obs, timestamp=0.0)
        self._record_started_at = self.clock()
        self._paused_for = 0.0
        self.storage.clear()
        self.state = "recording"

    def _end_take(self) -> None:
        """Back to free driving after a save or a discard: the rollout's policy lets go."""
        self.recorder = None
        self.policy, self.policy_id = None, None
        self.driver = "you"
        self.state = "idle"
        self.paused_reason = None
        self.storage.clear()
        self._reset()

    def _on_stop(self, message: p.StopMessage) -> list[Any]:
        if self.state not in ("recording", "paused"):
            raise SessionError("nothing is being recorded")
        self.state = "stopped"  # from paused too: the steps kept in memory are the take
        self.paused_reason = None
        return []

    def _on_save(self, message: p.SaveMessage) -> list[Any]:
        if self.recorder is None or self.state == "idle":
            raise SessionError("there is no take to save: record one first")
        if self.recorder.length == 0:
            raise SessionError("the take has no steps yet: drive a little before saving")
        self.state = "stopped"  # a save that fails keeps the take here: save again, or discard
        self.paused_reason = None
        demo = self.recorder.save(tags=message.tags, rating=message.rating, notes=message.notes)
        self._end_take()
        assert demo.id is not None
        return [p.Saved(demo_id=demo.id, steps=demo.length)]

    def _on_discard(self, message: p.DiscardMessage) -> list[Any]:
        if self.recorder is None or self.state == "idle":
            raise SessionError("there is no take to discard")
        replies: list[Any] = [p.Discarded()]
        try:
            self.recorder.discard()
        except Exception as error:
            # The operator threw the take away: it ends here whatever the storage says (the
            # library removes the row before the partial file, so keeping the take would
            # leave one that can be neither saved nor discarded). Say what was left behind.
            log.warning("teleop: discarding demo %s failed: %s", self.recorder.demo_id, error)
            replies.append(
                p.Error(message=f"the take was discarded, but removing its files failed: {error}", about="discard")
            )
        self._end_take()
        return replies

    # -- stepping ------------------------------------------------------------------------
    def _input_status(self, now: float) -> tuple[bool, bool, bool]:
        """(fresh, dead-man held, connected) of the latest input."""
        if self.latest is None:
            return False, False, False
        fresh = now - self._latest_at <= self.mapping.stale_input_s
        return fresh, drive_held(self.latest, self.mapping), self.latest.connected

    def tick(self) -> tuple[p.Telemetry, bytes]:
        """One control step: apply the latest input, step the env, render the view."""
        return self.step(), self.frame()

    def step(self) -> p.Telemetry:
        """One control step without its picture: apply the latest input, step the env.

        The WebSocket sends this step's telemetry before it renders the frame (`frame`), so
        that the client learns the robot obeyed a takeover a render sooner."""
        now = self.clock()
        self._stepped_at = now
        fresh, held, connected = self._input_status(now)
        self._pad_lost = not connected and self.latest is not None
        if self.storage.due(now):
            self.storage.retry(now, self.recorder)
        self._update_pause(now)
        moving = self.state in ("idle", "recording") and not self.episode_over
        if moving:
            operator_drives = fresh and held and connected and self.latest is not None
            if operator_drives and self.latest is not None:
                target = target_action(self.task, self.latest.axes, self.mapping)
                self.action = rate_limited(self.action, target, self.mapping.max_change_per_step)
                self.driver = "you"
            elif self.policy is not None and self.state == "recording":
                # The rollout's policy drives whenever the operator does not (released, or
                # input gone stale): it needs no pad to go on.
                self.action = [float(a) for a in self.policy.act(self.obs)]
                self.driver = "policy"
            else:
                self.action = [0.0] * len(self.action)  # stale input or dead-man released: stop now
                self.driver = "you"
            self._step(now)
        return self._telemetry(now, fresh, held, connected)

    def frame(self) -> bytes:
        """The camera view of the latest step, as `step` left it (JPEG)."""
        return self._frame(self._stepped_at)

    def _update_pause(self, now: float) -> None:
        """Pause a take while it cannot go on (no pad, or no storage); resume when it can."""
        if self.state not in ("recording", "paused"):
            return
        # Storage first: a pad plugged back in does not make the take writable again.
        reason: p.PauseReason | None = (
            "storage" if self.storage_error is not None else "gamepad" if self._pad_lost else None
        )
        if reason is not None and self.state == "recording":
            self.state = "paused"  # hold everything: nothing moves, nothing more is recorded
            self._paused_since = now
        elif reason is None and self.state == "paused":
            self.state = "recording"
            self._paused_for += now - self._paused_since
        self.paused_reason = reason

    def _storage_failed(self, now: float, error: Exception) -> None:
        notice = self.storage.failed(now, error, self._demo_id())
        if notice is not None:
            self._outbox.append(notice)

    def _demo_id(self) -> int | None:
        return self.recorder.demo_id if self.recorder is not None else None

    def _step(self, now: float) -> None:
        action = np.array(self.action, dtype=np.float32)
        self.obs, self.reward, terminated, truncated, self.info = self.env.step(action)
        self.terms = self.info["reward_terms"]
        self.step_count += 1
        if self.state == "recording" and self.recorder is not None:
            raw = self._raw_input()
            try:
                self.recorder.add_step(
                    action,
                    self.obs,
                    self.reward,
                    self.info,
                    terminal=terminated,
                    operator_input=raw,
                    timestamp=self._take_time(now),
                    intervention=self.driver == "you",
                )
            except FlushError as error:  # the step is kept; the take pauses until it can be written
                self._storage_failed(now, error)
        if terminated or truncated:
            if self.state == "recording":
                self.state = "stopped"  # the take is over: the operator saves or discards it
                self.episode_over = True
            else:
                self._reset()  # free driving: start again
        elif self.storage_error is not None:
            # A flush that just failed pauses at once (this step's telemetry says so). This
            # step was recorded, so the pause starts where the next one would have been:
            # the take's clock goes on from there when it resumes, one step later.
            self._update_pause(now + self.env.config.control_dt_s)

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
        recorder = self.recorder
        recording = p.RecordingTelemetry(
            state=self.state,  # type: ignore[arg-type]
            steps=recorder.length if recorder else 0,
            duration_s=recorder.duration_s if recorder else 0.0,
            demo_id=recorder.demo_id if recorder else None,
            paused_reason=self.paused_reason if self.state == "paused" else None,
            storage_error=self.storage_error if recorder else None,
            intervention_steps=recorder.intervention_steps if recorder else 0,
        )
        operator_input = p.InputTelemetry(
            fresh=fresh,
            deadman=held,
            connected=connected,
            t=self.latest.t if self.latest else None,
            source=self.latest.source if self.latest else "none",
        )
        return step_telemetry(
            self.env,
            self.info,
            task=self.task,
            shot=self.shot,
            start=self.start,
            step=self.step_count,
            action=self.action,
            reward=self.reward,
            reward_terms=self.terms,
            recording=recording,
            operator_input=operator_input,
            driver=self.driver,
            policy_id=self.policy_id,
        )

    def _frame(self, now: float) -> bytes:
        take_label = None
        if self.state in ("recording", "paused") and self.recorder is not None:
            take_label = f"REC {self._take_time(now):5.1f}s" if self.state == "recording" else "PAUSED"
        return render_frame(
            self.env,
            task=self.task,
            start=self.start,
            step=self.step_count,
            rollout_driver=self.driver if self.policy is not None else None,
            take_label=take_label,
        )

    def hello(self) -> p.Hello:
        return p.Hello(
            task=self.task,
            shot=self.shot,
            start=self.start,
            frame_width=FRAME_WIDTH,
            frame_height=FRAME_HEIGHT,
            control_hz=self.env.config.control_hz,
            mapping=self.mapping.model_dump(),
        )
