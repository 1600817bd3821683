"""The teleop WebSocket protocol (`/ws/teleop`): typed messages both ways.

Client to server: JSON text frames, one message each, `type` naming it. Server to
client: JSON text frames (hello, telemetry, state changes, errors) and binary frames,
each a JPEG of the camera view with its overlay; every binary frame follows the
telemetry message of the same step. `docs/protocol.md` documents every field.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError

PROTOCOL_VERSION = 1
MAX_MESSAGE_BYTES = 16 * 1024
"""A client message over this closes the socket (1009, "message too big")."""
MAX_AXES = 16
MAX_BUTTONS = 32
CLOSE_BUSY = 4409
"""Close code when another tab is already driving the robot."""
CLOSE_TOO_BIG = 1009
MAX_POLICY_ID = 2**31 - 1
"""The largest id a policy row can have (an SQL integer)."""
SHOT_NAME_MAX_LENGTH = 32
"""A shot name's length (the real ones are shorter): a longer one is refused as malformed."""

# -- client to server -------------------------------------------------------------------


class _Message(BaseModel):
    # Strict: these messages move the robot, so a wrongly typed field is refused, never read
    # as a number or a flag ("1" or true as a throttle, "yes" as a connected pad), as ROS 2
    # refuses a wrongly typed message at the wire. JSON's integers still fill float fields.
    model_config = ConfigDict(extra="forbid", strict=True)


class InputMessage(_Message):
    """The controller's state, sent up to 60 times a second."""

    type: Literal["input"] = "input"
    axes: list[Annotated[float, Field(ge=-1.0, le=1.0, allow_inf_nan=False)]] = Field(max_length=MAX_AXES)
    """Gamepad API axes, standard mapping: 0 left x, 1 left y (up is -1), 2 right x, 3 right y."""
    buttons: list[Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]] = Field(
        default_factory=list, max_length=MAX_BUTTONS
    )
    """Button values 0..1, standard mapping (4 = LB, 5 = RB)."""
    t: float = Field(ge=0, allow_inf_nan=False)
    """The client's clock, milliseconds (performance.now()); echoed in telemetry."""
    source: Literal["gamepad", "keyboard"] = "gamepad"
    connected: bool = True
    """False when the gamepad was unplugged: a recording pauses."""
    pad: str = Field(default="", max_length=200)


class ResetMessage(_Message):
    type: Literal["reset"] = "reset"
    start: str = Field(default="P3", pattern="^(P[1-5]|random)$")


class TaskMessage(_Message):
    """Switch the control (and, with `shot`, the shot with it: a truck needs Full control,
    so going back to Base from one names a shot Base allows)."""

    type: Literal["task"] = "task"
    task: Literal["base", "full"]
    shot: str | None = Field(default=None, max_length=SHOT_NAME_MAX_LENGTH)
    """None: keep the session's shot. Checked by the session (unknown, or not allowed with
    `task`: an `error` with `about: "task"`, and nothing changes)."""


class ShotMessage(_Message):
    """Choose the shot to drive and record (`robot.shots.SHOT_NAMES`), between takes."""

    type: Literal["shot"] = "shot"
    shot: str = Field(max_length=SHOT_NAME_MAX_LENGTH)
    """Checked by the session: an unknown shot, or one the session's task does not allow
    (trucks and the arc need Full control), is refused with an `error` (`about: "shot"`)
    and changes nothing."""


class RecordMessage(_Message):
    """Reset to the chosen start and record a take from there."""

    type: Literal["record"] = "record"
    operator: str = Field(default="", max_length=64)
    """Who is driving (stored with the demo)."""


class RolloutMessage(_Message):
    """Run a registered policy from the chosen start and record it as a take.

    The policy drives; holding the dead-man (or a keyboard drive key) takes over from the
    next step, and releasing it hands back. The session switches to the policy's task and
    shot.
    Each recorded step says who drove it (the demo's `intervention` flags)."""

    type: Literal["rollout"] = "rollout"
    policy_id: int = Field(ge=1, le=MAX_POLICY_ID)
    start: str = Field(default="P3", pattern="^(P[1-5]|random)$")
    operator: str = Field(default="", max_length=64)


class StopMessage(_Message):
    """End the take; save or discard it next."""

    type: Literal["stop"] = "stop"


class SaveMessage(_Message):
    type: Literal["save"] = "save"
    tags: list[Annotated[str, Field(min_length=1, max_length=64)]] = Field(default_factory=list, max_length=50)
    notes: str = Field(default="", max_length=10_000)
    rating: int | None = Field(default=None, ge=1, le=5)


class DiscardMessage(_Message):
    type: Literal["discard"] = "discard"


class PingMessage(_Message):
    type: Literal["ping"] = "ping"
    t: float = Field(ge=0, allow_inf_nan=False)


ClientMessage = Annotated[
    InputMessage
    | ResetMessage
    | TaskMessage
    | ShotMessage
    | RecordMessage
    | RolloutMessage
    | StopMessage
    | SaveMessage
    | DiscardMessage
    | PingMessage,
    Field(discriminator="type"),
]
CLIENT_MESSAGES: TypeAdapter[Any] = TypeAdapter(ClientMessage)


MESSAGE_TYPES = frozenset(
    model.model_fields["type"].default
    for model in (
        InputMessage, ResetMessage, TaskMessage, ShotMessage, RecordMessage, RolloutMessage, StopMessage,
        SaveMessage, DiscardMessage, PingMessage,
    )
)  # fmt: skip
"""The `type` of every client message."""


class ProtocolError(ValueError):
    """A client message that is not valid JSON or not one of the protocol's messages."""

    def __init__(self, message: str, about: str | None = None) -> None:
        super().__init__(message)
        self.about = about
        """The message type that was refused (a known `type` with a bad field); None when
        the frame was not JSON or named no message of the protocol."""


def parse_client_message(raw: str | bytes) -> Any:
    """Parse one client frame into its message model, or raise ProtocolError saying why."""
    try:
        return CLIENT_MESSAGES.validate_json(raw)
    except ValidationError as error:
        errors = error.errors()
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc']) or 'message'}: {e['msg']}" for e in errors[:5])
        # A tagged union's errors start at the tag: `input.axes.0` is an input message's.
        tags = {e["loc"][0] for e in errors if e["loc"]}
        about = next(iter(tags)) if len(tags) == 1 and tags <= MESSAGE_TYPES else None
        raise ProtocolError(f"invalid message: {problems}", about=str(about) if about else None) from None


# -- server to client -------------------------------------------------------------------


class FramingTelemetry(BaseModel):
    x: float
    y: float
    area: float
    visible: bool


class ErrorsTelemetry(BaseModel):
    """Framing errors from the shot's targets (`Telemetry.targets`; dolly-in's: area 10,
    x 60, y 40), in frame units."""

    x: float
    y: float
    area: float


PauseReason = Literal["gamepad", "storage"]
"""Why a take is paused: the gamepad was unplugged, or the take cannot be written to storage."""


class RecordingTelemetry(BaseModel):
    state: Literal["idle", "recording", "paused", "stopped"]
    """idle: free driving; recording; paused (see `paused_reason`); stopped: save or discard next."""
    steps: int = 0
    duration_s: float = 0.0
    demo_id: int | None = None
    paused_reason: PauseReason | None = None
    """While paused: "storage" when the take's flush failed (it resumes by itself once a
    retry succeeds), else "gamepad" (it resumes when the pad is back). None otherwise."""
    storage_error: str | None = None
    """Why the take cannot be written, from the failed flush until a retry succeeds (or
    the take is saved or discarded); None while the storage is fine."""
    intervention_steps: int = 0
    """In a policy rollout: the steps of the take so far that the operator drove."""


Driver = Literal["you", "policy"]
"""Who chose this step's action: the operator's controller, or the policy of a rollout."""


class InputTelemetry(BaseModel):
    fresh: bool
    """An input arrived within the last 250 ms (else the robot stops)."""
    deadman: bool
    """The dead-man button is held (else the robot stops)."""
    connected: bool
    t: float | None
    """The client time of the input this step applied, echoed for latency measurement."""
    source: str


class TargetsTelemetry(BaseModel):
    """The shot's framing targets, in frame units (x, y; 120 x 80) and percent (area)."""

    x: float
    y: float
    area: float


class Telemetry(BaseModel):
    type: Literal["telemetry"] = "telemetry"
    step: int
    """Env steps since the last reset."""
    time_s: float
    task: str
    shot: str
    """The shot being driven (`robot.shots.SHOT_NAMES`)."""
    progress: float | None = None
    """How much of the shot is done, 0 to 1, for the shots that end on distance, angle or
    time (trucks, arc, follow); None for the shots that end on the subject's size (the
    dolly shots: `framing.area` against `targets.area` says how far they are)."""
    targets: TargetsTelemetry
    """The shot's targets (the overlay's green box): the area differs per shot."""
    start: str
    framing: FramingTelemetry
    errors: ErrorsTelemetry
    speed_m_s: float
    yaw_rate_rad_s: float
    pan_rad: float
    tilt_rad: float
    action: list[float]
    reward: float
    reward_terms: dict[str, float]
    outcome: str | None
    recording: RecordingTelemetry
    input: InputTelemetry
    driver: Driver = "you"
    """Who drove this step: "policy" while a rollout's policy drives, "you" when the
    operator drives (always, outside a rollout)."""
    policy_id: int | None = None
    """The policy of the rollout in progress (None outside one)."""


class Hello(BaseModel):
    type: Literal["hello"] = "hello"
    protocol: int = PROTOCOL_VERSION
    task: str
    shot: str
    start: str
    frame_width: int
    frame_height: int
    control_hz: int
    mapping: dict[str, Any]


class Saved(BaseModel):
    type: Literal["saved"] = "saved"
    demo_id: int
    steps: int


class Discarded(BaseModel):
    type: Literal["discarded"] = "discarded"


class Error(BaseModel):
    type: Literal["error"] = "error"
    message: str
    about: str | None = None
    """The type of the client message that caused it, when known; or what the server
    itself was doing: "connect" (the studio is busy), "flush" (writing the take in
    progress failed: the take pauses), "tick" (a control step failed)."""


class Pong(BaseModel):
    type: Literal["pong"] = "pong"
    t: float
    server_time_s: float
