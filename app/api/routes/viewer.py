"""/api/viewer: what the 3D view (viser) shows, and where to find it."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import StudioDep
from app.api.error_responses import conflict, not_found
from app.models import MAX_ROW_ID, RowId

router = APIRouter(prefix="/viewer", tags=["viewer"])


class ViewerInfo(BaseModel):
    available: bool
    """False when the studio runs without its 3D viewer (`dolly serve`)."""
    url: str | None
    """As the studio binds it; a browser on another machine uses `port` on the host it used."""
    port: int | None
    demo_ids: list[int]


class RolloutRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    policy_id: int = Field(ge=1, le=MAX_ROW_ID)
    starts: list[Annotated[str, Field(max_length=16)]] = Field(
        default_factory=lambda: ["left", "centre", "right"], min_length=1, max_length=10
    )
    """One episode from each (left, centre, right, P1..P5, random)."""


class RolloutSummary(BaseModel):
    start: str
    outcome: str
    episode_return: float
    length: int


class ViewerRollouts(ViewerInfo):
    rollouts: list[RolloutSummary]


class ViewerSelection(BaseModel):
    model_config = ConfigDict(extra="forbid")

    demo_ids: list[RowId] = Field(max_length=50)
    """The demos whose paths the 3D view draws (at most 50)."""


@router.get("", response_model=ViewerInfo)
def viewer_info(studio: StudioDep) -> ViewerInfo:
    viewer = studio.viewer
    if viewer is None:
        return ViewerInfo(available=False, url=None, port=None, demo_ids=[])
    return ViewerInfo(available=True, url=viewer.url, port=viewer.port, demo_ids=viewer.demo_ids)


VIEWER_NOT_RUNNING = conflict("the 3D viewer is not running (the studio was started without it).")


@router.put(
    "/selection", response_model=ViewerInfo, responses=VIEWER_NOT_RUNNING | not_found("a demo id names no demo.")
)
def select_demos(studio: StudioDep, selection: ViewerSelection) -> ViewerInfo:
    """Draw these demos' paths (with heading arrows) in the 3D view, replacing the last ones."""
    viewer = studio.viewer
    if viewer is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "the 3D viewer is not running (start the studio with dolly up)")
    demos = [studio.library.get(demo_id) for demo_id in dict.fromkeys(selection.demo_ids)]
    viewer.show_demos([(demo, studio.library.load(demo)) for demo in demos])
    return ViewerInfo(available=True, url=viewer.url, port=viewer.port, demo_ids=viewer.demo_ids)


@router.put(
    "/rollouts",
    response_model=ViewerRollouts,
    responses=VIEWER_NOT_RUNNING | not_found("the policy does not exist or has no ONNX file."),
)
def show_rollouts(studio: StudioDep, request: RolloutRequest) -> ViewerRollouts:
    """Run a policy (its ONNX file) from each start in the simulator and draw the paths."""
    from app.core.storage import StorageKeyError
    from app.library.policies import PolicyNotFoundError
    from app.viewer.rollouts import roll_out
    from robot.starts import validate_start_spec

    viewer = studio.viewer
    if viewer is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "the 3D viewer is not running (start the studio with dolly up)")
    registry = studio.policies
    try:
        policy = registry.get(request.policy_id)
        registry.artifact_key(request.policy_id, "onnx")
        for start in request.starts:
            validate_start_spec(start)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except ValueError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from error
    try:
        with registry.materialise_artifact(request.policy_id, "onnx") as onnx:  # a cached copy from a remote storage
            episodes = roll_out(onnx, policy.task, request.starts)
    except StorageKeyError as error:  # the row names a file the storage lacks
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"policy {policy.id} has no onnx file") from error
    viewer.show_rollouts(f"policy {policy.id} ({policy.algo})", [trace for _, trace in episodes])
    return ViewerRollouts(
        available=True,
        url=viewer.url,
        port=viewer.port,
        demo_ids=viewer.demo_ids,
        rollouts=[
            RolloutSummary(start=r.start, outcome=r.outcome, episode_return=r.episode_return, length=r.length)
            for r, _ in episodes
        ],
    )
