"""/api/viewer: what the 3D view (viser) shows and plays, and where to find it.

`PUT /selection` shows demos, `PUT /rollouts` a policy's rollouts, `PUT /playback` any mix
of demos, policy rollouts and robot runs side by side (e.g. a demo and a policy from the
same start); each replaces what was shown, and all of it plays on the viewer's timeline
(`app.viewer.playback_panel`). `GET /playback` reports the timeline and where each robot
stands at the shown frame.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Annotated, Literal

from fastapi import APIRouter, HTTPException, status
from pydantic import BaseModel, Field, model_validator

from app.api.deps import HubDep, StudioDep, ViewerDep
from app.api.error_responses import conflict, not_found
from app.models import MAX_ROW_ID, RequestModel, RowId
from robot.starts import START_SPECS

if TYPE_CHECKING:
    from app.models import Policy
    from app.robots.hub import RobotHub
    from app.studio import Studio
    from app.viewer.server import StudioViewer
    from app.viewer.tracks import Track
    from robot.evaluation import EpisodeResult, EpisodeTrace

router = APIRouter(prefix="/viewer", tags=["viewer"])


StartSpec = Annotated[str, Field(pattern="^(" + "|".join(START_SPECS) + ")$")]
"""Where a rollout starts: P1..P5, left, centre, right, the diversity levels, or random."""


class TrackSummary(BaseModel):
    """One shot the 3D view shows and plays."""

    key: str
    label: str
    """As the viewer names it: `demo 4`, `policy 3 (gail) from P1`, `run 5 (real)`."""
    kind: Literal["demo", "rollout", "run"]
    steps: int
    """Control steps (30 a second): the timeline is as long as the longest."""


class ViewerInfo(BaseModel):
    available: bool
    """False when the studio runs without its 3D viewer (`dolly serve`)."""
    url: str | None
    """As the studio binds it; a browser on another machine uses `port` on the host it used."""
    port: int | None
    demo_ids: list[int]
    tracks: list[TrackSummary] = Field(default_factory=list)
    """What the view shows and plays now, in the order of the Playback panel."""


class RolloutRequest(RequestModel):
    policy_id: int = Field(ge=1, le=MAX_ROW_ID)
    starts: list[StartSpec] = Field(default_factory=lambda: ["left", "centre", "right"], min_length=1, max_length=10)
    """One episode from each (left, centre, right, P1..P5, random)."""


class RolloutSummary(BaseModel):
    start: str
    outcome: str
    episode_return: float
    length: int


class ViewerRollouts(ViewerInfo):
    rollouts: list[RolloutSummary]


class ViewerSelection(RequestModel):
    demo_ids: list[RowId] = Field(max_length=50)
    """The demos whose paths the 3D view draws (at most 50)."""


class PlaybackRollout(RequestModel):
    policy_id: int = Field(ge=1, le=MAX_ROW_ID)
    start: StartSpec = "centre"
    """A start spec (P1..P5, left, centre, right, random; a demo's `start` for the same start)."""


class PlaybackRequest(RequestModel):
    """What to show side by side and play on one timeline (at least one thing)."""

    demo_ids: list[RowId] = Field(default_factory=list, max_length=10)
    rollouts: list[PlaybackRollout] = Field(default_factory=list, max_length=6)
    """Each runs the policy's ONNX file in the simulator from its start, once."""
    run_ids: list[RowId] = Field(default_factory=list, max_length=4)
    """Robot runs: each shows the real robot and, when it had one, its sim twin."""

    @model_validator(mode="after")
    def _something(self) -> PlaybackRequest:
        if not (self.demo_ids or self.rollouts or self.run_ids):
            raise ValueError("name at least one demo, rollout or run to play")
        return self


class ViewerPlayback(ViewerInfo):
    rollouts: list[RolloutSummary]
    """How each asked-for rollout went, in the order asked."""


class TrackAtFrame(TrackSummary):
    step: int
    """The step shown: the frame, or the track's last step once it ended."""
    x: float
    """Where its robot stands (the viewer's robot node): metres, world frame."""
    y: float
    yaw: float
    """Radians."""


class PlaybackStatePublic(BaseModel):
    frames: int
    """0 when nothing is shown."""
    frame: int
    playing: bool
    speed: float
    """A multiple of real time (0.25 to 4)."""
    frame_rate_hz: float
    camera: str | None
    """The track whose camera image the Playback panel shows."""
    tracks: list[TrackAtFrame]


def _summaries(viewer: StudioViewer) -> list[TrackSummary]:
    return [TrackSummary(key=t.key, label=t.label, kind=t.kind, steps=t.steps) for t in viewer.playback_state().tracks]


def _info(viewer: StudioViewer) -> ViewerInfo:
    return ViewerInfo(
        available=True, url=viewer.url, port=viewer.port, demo_ids=viewer.demo_ids, tracks=_summaries(viewer)
    )


@router.get("", response_model=ViewerInfo)
def viewer_info(viewer: ViewerDep) -> ViewerInfo:
    if viewer is None:
        return ViewerInfo(available=False, url=None, port=None, demo_ids=[])
    return _info(viewer)


VIEWER_NOT_RUNNING = conflict("the 3D viewer is not running (the studio was started without it).")


def _running_viewer(viewer: StudioViewer | None) -> StudioViewer:
    if viewer is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "the 3D viewer is not running (start the studio with dolly up)")
    return viewer


def _checked_policy(studio: Studio, policy_id: int, starts: list[str]) -> Policy:
    """The policy, once it is known to have an ONNX file and the starts are valid (404, 422)."""
    from app.library.policies import PolicyNotFoundError
    from robot.starts import validate_start_spec

    registry = studio.policies
    try:
        policy = registry.get(policy_id)
        registry.artifact_key(policy_id, "onnx")
        for start in starts:
            validate_start_spec(start)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from error
    return policy


def _roll_out(studio: Studio, policy: Policy, starts: list[str]) -> list[tuple[EpisodeResult, EpisodeTrace]]:
    """One episode of the policy from each start, from its ONNX file (404 when the storage lacks it)."""
    from app.core.storage import StorageKeyError
    from app.viewer.rollouts import PolicyRunError, roll_out

    assert policy.id is not None
    try:
        with studio.policies.materialise_artifact(policy.id, "onnx") as onnx:  # a cached copy from a remote storage
            return roll_out(onnx, policy.task, starts, shot=policy.shot)
    except StorageKeyError as error:  # the row names a file the storage lacks
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"policy {policy.id} has no onnx file") from error
    except PolicyRunError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, f"policy {policy.id}: {error}") from error


@router.put(
    "/selection", response_model=ViewerInfo, responses=VIEWER_NOT_RUNNING | not_found("a demo id names no demo.")
)
def select_demos(studio: StudioDep, viewer: ViewerDep, selection: ViewerSelection) -> ViewerInfo:
    """Draw these demos' paths (with heading arrows) in the 3D view and play them, replacing the last ones."""
    viewer = _running_viewer(viewer)  # 409 when none runs
    demos = [studio.library.get(demo_id) for demo_id in dict.fromkeys(selection.demo_ids)]
    viewer.show_demos([(demo, studio.library.load(demo)) for demo in demos])
    return _info(viewer)


@router.put(
    "/rollouts",
    response_model=ViewerRollouts,
    responses=conflict("the 3D viewer is not running, or the policy's ONNX file cannot run in the simulator.")
    | not_found("the policy does not exist or has no ONNX file."),
)
def show_rollouts(studio: StudioDep, viewer: ViewerDep, request: RolloutRequest) -> ViewerRollouts:
    """Run a policy (its ONNX file) from each start in the simulator, draw the paths and play them."""
    viewer = _running_viewer(viewer)  # 409 when none runs
    policy = _checked_policy(studio, request.policy_id, request.starts)
    episodes = _roll_out(studio, policy, request.starts)
    viewer.show_rollouts(f"policy {policy.id} ({policy.algo})", [trace for _, trace in episodes])
    return ViewerRollouts(
        **_info(viewer).model_dump(),
        rollouts=[
            RolloutSummary(start=r.start, outcome=r.outcome, episode_return=r.episode_return, length=r.length)
            for r, _ in episodes
        ],
    )


def _unique(labels: list[str]) -> list[str]:
    """`policy 3 (ppo) from P1`, `policy 3 (ppo) from P1 #2`: the Playback panel names each once."""
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label} #{seen[label]}")
    return out


def _demo_and_rollout_tracks(studio: Studio, request: PlaybackRequest) -> tuple[list[Track], list[RolloutSummary]]:
    """The demos' tracks, then the rollouts' (run here, one batch of starts per policy)."""
    from app.viewer.tracks import track_from_infos

    tracks: list[Track] = []
    for demo_id in dict.fromkeys(request.demo_ids):
        demo = studio.library.get(demo_id)  # 404 for an unknown id
        track = track_from_infos(f"demo-{demo_id}", f"demo {demo_id}", "demo", studio.library.load(demo).infos)
        if track is None:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"demo {demo_id} has no robot poses to play")
        tracks.append(track)
    policies = {r.policy_id: _checked_policy(studio, r.policy_id, [r.start]) for r in request.rollouts}
    ran: dict[int, tuple[EpisodeResult, EpisodeTrace]] = {}
    for policy_id, policy in policies.items():
        asked = [i for i, r in enumerate(request.rollouts) if r.policy_id == policy_id]
        ran.update(zip(asked, _roll_out(studio, policy, [request.rollouts[i].start for i in asked]), strict=True))
    episodes = [ran[i] for i in range(len(request.rollouts))]
    labels = _unique(
        [
            f"policy {r.policy_id} ({policies[r.policy_id].algo}) from {result.start}"
            for r, (result, _) in zip(request.rollouts, episodes, strict=True)
        ]
    )
    for index, (label, (_, trace)) in enumerate(zip(labels, episodes, strict=True)):
        track = track_from_infos(f"rollout-{index}", label, "rollout", trace.infos)
        assert track is not None  # an env's infos always hold the robot's pose
        tracks.append(track)
    summaries = [
        RolloutSummary(start=r.start, outcome=r.outcome, episode_return=r.episode_return, length=r.length)
        for r, _ in episodes
    ]
    return tracks, summaries


async def _run_tracks(hub: RobotHub, run_ids: list[int]) -> list[Track]:
    """Each run's real robot and its sim twin (when it had one). A run in progress plays
    what it did so far (the hub's series, read here on the event loop where it changes)."""
    from app.viewer.tracks import track_from_run_series

    tracks: list[Track] = []
    for run_id in dict.fromkeys(run_ids):
        await asyncio.to_thread(hub.runs.get, run_id)  # 404 for an unknown id
        document = hub.series_of(run_id) or await asyncio.to_thread(hub.runs.read_series, run_id)
        found = []
        for side, name in (("real", "real"), ("sim", "sim twin")):
            series = (document or {}).get(side)
            track = track_from_run_series(f"run-{run_id}-{side}", f"run {run_id} ({name})", series or {})
            if track is not None:
                found.append(track)
        if not found:
            raise HTTPException(status.HTTP_409_CONFLICT, f"run {run_id} has no recorded steps to play yet")
        tracks += found
    return tracks


@router.put(
    "/playback",
    response_model=ViewerPlayback,
    responses=conflict(
        "the 3D viewer is not running, a run has no recorded steps yet, or a policy's ONNX file cannot run in the "
        "simulator."
    )
    | not_found("a demo, policy or run id names none, or the policy has no ONNX file."),
)
async def show_playback(studio: StudioDep, hub: HubDep, viewer: ViewerDep, request: PlaybackRequest) -> ViewerPlayback:
    """Show demos, policy rollouts and robot runs side by side in the 3D view, replacing
    what it showed, and play them on one timeline (the viewer's Playback panel): e.g. a
    demo and a policy rolled out from the demo's start."""
    viewer = _running_viewer(viewer)  # 409 when none runs
    runs = await _run_tracks(hub, request.run_ids)
    tracks, rollouts = await asyncio.to_thread(_demo_and_rollout_tracks, studio, request)
    demo_ids = [int(t.key.removeprefix("demo-")) for t in tracks if t.kind == "demo"]
    await asyncio.to_thread(viewer.show_tracks, [*tracks, *runs], demo_ids)
    return ViewerPlayback(**_info(viewer).model_dump(), rollouts=rollouts)


@router.get("/playback", response_model=PlaybackStatePublic, responses=VIEWER_NOT_RUNNING)
def playback_state(viewer: ViewerDep) -> PlaybackStatePublic:
    """The timeline (frame, playing, speed) and where each shown robot stands at the frame."""
    state = _running_viewer(viewer).playback_state()
    return PlaybackStatePublic(
        frames=state.frames,
        frame=state.frame,
        playing=state.playing,
        speed=state.speed,
        frame_rate_hz=state.frame_rate_hz,
        camera=state.camera,
        tracks=[
            TrackAtFrame(
                key=t.key,
                label=t.label,
                kind=t.kind,
                steps=t.steps,
                step=t.step,
                x=t.x_m,
                y=t.y_m,
                yaw=t.yaw_rad,
            )
            for t in state.tracks
        ],
    )
