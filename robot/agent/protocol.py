"""The robot agent's WebSocket protocol (`/ws/agent`): typed messages both ways.

The agent connects out to the studio (so a robot behind NAT works), with its token in
the `Authorization: Bearer <token>` header; the studio answers `welcome` or closes with
`CLOSE_UNAUTHORISED`. Every message is one JSON text frame whose `type` names it.
Both sides share these models: the agent (`robot.agent`) and the studio
(`app.robots`). `docs/robot.md` documents every field.

Agent to studio: `hello` (once, first), `heartbeat`, `deploy_status`, `run_started`,
`telemetry` (every control step), `frame` (a JPEG, rate-limited), `safety` (a safety
layer event), `takeover_event` (the operator took over or handed back), `run_finished`,
`error`.
Studio to agent: `welcome`, `deploy`, `run`, `takeover` (the operator's command while
they take over a run), `estop`, `error`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 512 * 1024
"""A message over this is refused (JPEG frames are the largest, about 10-30 kB)."""
CLOSE_UNAUTHORISED = 4401
"""Close code for a missing, wrong or revoked token."""
CLOSE_REPLACED = 4409
"""Close code when the same robot connects again (the newer connection wins)."""

Finite = Annotated[float, Field(allow_inf_nan=False)]
ActionValue = Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]
"""One action field's value: finite, in [-1, 1] (the policy's own range)."""
MAX_ACTION_FIELDS = 8
StartName = Annotated[str, Field(pattern="^(P[1-5]|left|centre|right|random|here)$")]
"""Where a run starts: a start position of `robot.starts`, or `here` (a real robot)."""
Driver = Literal["policy", "operator"]
"""Who chose a step's action: the deployed policy, or the operator taking over from the studio."""
SAFETY_EVENTS = ("estop", "watchdog", "subject_lost", "studio_lost", "max_time", "clamped")
SafetyEvent = Literal["estop", "watchdog", "subject_lost", "studio_lost", "max_time", "clamped"]
STOPPING_EVENTS = frozenset({"estop", "watchdog", "subject_lost", "studio_lost", "max_time"})
"""Safety events that stop the robot and end the run (`clamped` only limits a command)."""


class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid")


# -- agent to studio ---------------------------------------------------------------------


class Capabilities(_Message):
    tasks: list[Literal["base", "full"]] = Field(min_length=1)
    control_hz: int = Field(ge=1, le=1000)
    starts: list[StartName] = Field(default_factory=list)
    """The starts this robot can run from (the twin: all; a real robot: `here`)."""


class Deployed(_Message):
    policy_id: int
    sha256: str = Field(pattern="^[0-9a-f]{64}$")


class Hello(_Message):
    type: Literal["hello"] = "hello"
    protocol: int = PROTOCOL_VERSION
    name: str = Field(min_length=1, max_length=64)
    backend: Literal["twin", "ros2"]
    capabilities: Capabilities
    deployed: Deployed | None = None
    """The policy the agent still holds from before (it survives a reconnect)."""


class Heartbeat(_Message):
    type: Literal["heartbeat"] = "heartbeat"
    t: Finite
    """The agent's monotonic clock, seconds."""


class DeployStatus(_Message):
    type: Literal["deploy_status"] = "deploy_status"
    policy_id: int
    status: Literal["ready", "refused", "error"]
    reason: str = Field(default="", max_length=2000)
    sha256: str = Field(default="", max_length=64)


class RunStarted(_Message):
    type: Literal["run_started"] = "run_started"
    run_id: int
    start: StartName
    seed: int | None = None


class FramingSample(_Message):
    x: Finite
    y: Finite
    area: Finite
    visible: bool


class PoseSample(_Message):
    x: Finite
    y: Finite
    yaw: Finite
    pan: Finite = 0.0
    tilt: Finite = 0.0


class Telemetry(_Message):
    """One control step of a run: what the robot saw and did."""

    type: Literal["telemetry"] = "telemetry"
    run_id: int
    step: int = Field(ge=0)
    t: Finite
    """Seconds since the run started (the agent's clock)."""
    framing: FramingSample
    pose: PoseSample
    action: list[Finite] = Field(max_length=MAX_ACTION_FIELDS)
    """The command sent after the safety layer, in [-1, 1] per contract field."""
    driver: Driver = "policy"
    """Who chose this step's action (before the safety layer, which filters either alike)."""
    reward: Finite
    """The handcrafted reward of this step (the paper scores real runs per step too)."""
    inference_ms: Finite = 0.0
    loop_ms: Finite = 0.0
    """Time since the previous command was sent to the robot: the loop's period, for jitter."""


class Frame(_Message):
    type: Literal["frame"] = "frame"
    run_id: int
    step: int = Field(ge=0)
    jpeg_b64: str = Field(max_length=MAX_MESSAGE_BYTES)


class Safety(_Message):
    type: Literal["safety"] = "safety"
    run_id: int | None = None
    event: SafetyEvent
    detail: str = Field(default="", max_length=500)
    step: int | None = None


class TakeoverEvent(_Message):
    """The operator took over a run (`start`) or handed it back to the policy (`end`)."""

    type: Literal["takeover_event"] = "takeover_event"
    run_id: int
    event: Literal["start", "end"]
    step: int = Field(ge=0)
    """`start`: the first step the operator drove; `end`: the last one."""
    t: Finite
    """Seconds since the run started (the agent's clock), at that step."""
    steps: int = Field(default=0, ge=0)
    """`end`: the steps the operator drove in this takeover (`step` - first step + 1)."""
    reason: Literal["", "released", "stale", "run_ended"] = ""
    """`end`: the dead-man was released, no takeover message came for `stale_s` (the
    studio or the browser went quiet), or the run ended while the operator drove."""


class RunFinished(_Message):
    type: Literal["run_finished"] = "run_finished"
    run_id: int
    outcome: str = Field(max_length=64)
    """`success`, a failure of the task (`subject_lost`, `too_close`, `left_arena`),
    `timeout`, or `stopped` (a safety layer stop: `reason` says which)."""
    reason: str = Field(default="", max_length=500)
    steps: int = Field(ge=0)
    total_reward: Finite


class AgentError(_Message):
    type: Literal["error"] = "error"
    detail: str = Field(max_length=2000)
    run_id: int | None = None
    """The run the error is about (a run the agent refused to start), if any."""


AgentMessage = Annotated[
    Hello
    | Heartbeat
    | DeployStatus
    | RunStarted
    | Telemetry
    | Frame
    | Safety
    | TakeoverEvent
    | RunFinished
    | AgentError,
    Field(discriminator="type"),
]

# -- studio to agent ---------------------------------------------------------------------


class Welcome(_Message):
    type: Literal["welcome"] = "welcome"
    protocol: int = PROTOCOL_VERSION
    robot_id: int
    heartbeat_s: Finite = 1.0
    """How often the studio expects a heartbeat; three missed and the robot shows offline."""


class Deploy(_Message):
    """Fetch the policy's ONNX file and contract (with the robot's token), check, load."""

    type: Literal["deploy"] = "deploy"
    policy_id: int
    onnx_url: str = Field(max_length=500)
    contract_url: str = Field(max_length=500)
    sha256: str = Field(pattern="^[0-9a-f]{64}$")


class Run(_Message):
    type: Literal["run"] = "run"
    run_id: int
    start: StartName = "P3"
    seed: int | None = None
    max_seconds: Finite = Field(default=60.0, gt=0, le=600)
    frame_hz: Finite = Field(default=10.0, ge=0, le=30)
    """JPEG frames a second streamed back (0: none)."""
    realtime: bool = True
    """False: the twin steps as fast as it can (sim-to-real campaigns); a real robot
    always runs in real time and ignores it."""


class Takeover(_Message):
    """The operator's command for the run in progress, sent while they take over.

    While `held` and fresh (the latest takeover message is under `stale_s` old: 250 ms by
    default, `robot.agent.takeover.TakeoverLimits`), the control loop drives with `action`
    instead of the policy's, rate-limited per step and through the same safety layer;
    `held: false`, or no takeover message for `stale_s`, hands back to the policy."""

    type: Literal["takeover"] = "takeover"
    run_id: int
    """The run it is for: a takeover for any other run is refused."""
    held: bool
    """The operator holds the dead-man (LB or RB, or a keyboard drive key)."""
    action: list[ActionValue] = Field(default_factory=list, max_length=MAX_ACTION_FIELDS)
    """While held: one value per action field of the deployed policy (throttle, steering
    [, pan, tilt]), in [-1, 1]; ignored otherwise."""


class EStop(_Message):
    type: Literal["estop"] = "estop"
    reason: str = Field(default="", max_length=500)


class StudioError(_Message):
    type: Literal["error"] = "error"
    detail: str = Field(max_length=2000)


StudioMessage = Annotated[Welcome | Deploy | Run | Takeover | EStop | StudioError, Field(discriminator="type")]

_AGENT_MESSAGES: TypeAdapter[Any] = TypeAdapter(AgentMessage)
_STUDIO_MESSAGES: TypeAdapter[Any] = TypeAdapter(StudioMessage)


class ProtocolError(ValueError):
    """A message that is not JSON, too big, or not one of the protocol's."""


def _parse(adapter: TypeAdapter[Any], text: str | bytes) -> Any:
    size = len(text.encode() if isinstance(text, str) else text)
    if size > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message of {size} bytes is over the limit of {MAX_MESSAGE_BYTES}")
    try:
        return adapter.validate_json(text)
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or 'message'}: {e['msg']}" for e in error.errors()[:5]
        )
        raise ProtocolError(f"invalid message: {problems}") from None


def parse_agent_message(text: str | bytes) -> Any:
    """An agent-to-studio message, validated; raises ProtocolError."""
    return _parse(_AGENT_MESSAGES, text)


def parse_studio_message(text: str | bytes) -> Any:
    """A studio-to-agent message, validated; raises ProtocolError."""
    return _parse(_STUDIO_MESSAGES, text)
