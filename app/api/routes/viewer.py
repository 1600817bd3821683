"""/api/viewer: what the 3D view (viser) shows, and where to find it."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status
from pydantic import BaseModel, ConfigDict, Field

from app.api.deps import StudioDep

router = APIRouter(prefix="/viewer", tags=["viewer"])


class ViewerInfo(BaseModel):
    available: bool
    """False when the studio runs without its 3D viewer (`dolly serve`)."""
    url: str | None
    """As the studio binds it; a browser on another machine uses `port` on the host it used."""
    port: int | None
    demo_ids: list[int]


class ViewerSelection(BaseModel):
    model_config = ConfigDict(extra="forbid")

    demo_ids: list[int] = Field(max_length=50)
    """The demos whose paths the 3D view draws (at most 50)."""


@router.get("", response_model=ViewerInfo)
def viewer_info(studio: StudioDep) -> ViewerInfo:
    viewer = studio.viewer
    if viewer is None:
        return ViewerInfo(available=False, url=None, port=None, demo_ids=[])
    return ViewerInfo(available=True, url=viewer.url, port=viewer.port, demo_ids=viewer.demo_ids)


@router.put("/selection", response_model=ViewerInfo)
def select_demos(studio: StudioDep, selection: ViewerSelection) -> ViewerInfo:
    """Draw these demos' paths (with heading arrows) in the 3D view, replacing the last ones."""
    viewer = studio.viewer
    if viewer is None:
        raise HTTPException(status.HTTP_409_CONFLICT, "the 3D viewer is not running (start the studio with dolly up)")
    demos = [studio.library.get(demo_id) for demo_id in dict.fromkeys(selection.demo_ids)]
    viewer.show_demos([(demo, studio.library.load(demo)) for demo in demos])
    return ViewerInfo(available=True, url=viewer.url, port=viewer.port, demo_ids=viewer.demo_ids)
