"""/api/demos: browse, inspect, curate, trash, restore, purge and import demonstrations."""

from __future__ import annotations

from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, HTTPException, Path, Query, UploadFile, status
from fastapi.responses import FileResponse, Response
from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from app.api.camera_paths import (
    FORMAT_DESCRIPTION,
    CameraPathFormat,
    camera_path_response,
    camera_path_responses,
    no_poses,
)
from app.api.deps import AdminOnly, StudioDep
from app.api.error_responses import STORAGE_FAILED, conflict, not_found
from app.api.stored_files import stored_file_response
from app.core.storage import StorageKeyError
from app.library.filters import SORT_FIELDS, DemoFilter
from app.models import (
    MAX_ROW_ID,
    TAG_MAX_LENGTH,
    TAGS_PER_DEMO_MAX,
    BulkExcludeRequest,
    BulkResult,
    BulkTagRequest,
    DemoList,
    DemoPublic,
    DemoStatus,
    DemoUpdate,
)

router = APIRouter(prefix="/demos", tags=["demos"])

DemoId = Annotated[int, Path(ge=1, le=MAX_ROW_ID, description="a demo's id")]
ImportTag = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=TAG_MAX_LENGTH)]
MAX_SERIES_POINTS = 500
"""Summary series are subsampled to at most this many points: enough for a plot."""


class DemoQuery(DemoFilter):
    """The library's filters plus sort and pagination, read from the query string: text,
    so read laxly (`rating_min=4`, `success=true`); `app.api.parameters` refuses numbers
    not written as numbers, and `IsoDatetime` a time written as one."""

    model_config = ConfigDict(strict=False)

    sort: str = Field(
        default="-created_at",
        pattern="^-?(" + "|".join(SORT_FIELDS) + ")$",
        description="a field, '-' first for descending",
    )
    limit: int = Field(default=50, ge=1, le=500)
    offset: int = Field(default=0, ge=0, le=MAX_ROW_ID)


class DemoSeries(BaseModel):
    """Per-step series of a demo for plotting (subsampled)."""

    step: list[int]
    time_s: list[float]
    x: list[float | None]
    y: list[float | None]
    area: list[float | None]
    robot_x: list[float | None]
    robot_y: list[float | None]
    robot_yaw: list[float | None]
    subject_x: list[float | None]
    subject_y: list[float | None]
    """Where the subject stood, in metres (it walks in a follow); None in demos recorded
    before the subject could move (it stood at the origin)."""
    speed: list[float | None]
    reward: list[float]
    actions: dict[str, list[float]]


class DemoDetail(DemoPublic):
    series: DemoSeries


class ImportResult(BaseModel):
    task: str
    created: list[int]


SOME_MISSING = not_found("one of the ids names no demo (nothing changed).")


@router.get("", response_model=DemoList)
def list_demos(studio: StudioDep, query: Annotated[DemoQuery, Query()]) -> DemoList:
    """Demos matching every filter given; `items` is one page, `total` counts them all."""
    demo_filter = DemoFilter(**query.model_dump(exclude={"sort", "limit", "offset"}))
    demos, total = studio.library.search(demo_filter, query.sort, query.limit, query.offset)
    return DemoList(items=studio.library.public_demos(demos), total=total)


@router.post(
    "/bulk/tags",
    response_model=BulkResult,
    responses=SOME_MISSING | conflict(f"a demo would end with more than {TAGS_PER_DEMO_MAX} tags (nothing changed)."),
)
def bulk_tag(studio: StudioDep, request: BulkTagRequest) -> BulkResult:
    """Add and remove tags on many demos at once (all ids must exist, or nothing changes)."""
    return BulkResult(updated=studio.library.bulk_tag(request.ids, request.add, request.remove))


@router.post("/bulk/exclude", response_model=BulkResult, responses=SOME_MISSING)
def bulk_exclude(studio: StudioDep, request: BulkExcludeRequest) -> BulkResult:
    return BulkResult(updated=studio.library.bulk_exclude(request.ids, request.excluded))


@router.post("/import", response_model=ImportResult, status_code=status.HTTP_201_CREATED, responses=STORAGE_FAILED)
async def import_demos(
    studio: StudioDep,
    file: Annotated[UploadFile, File(description="a zip of an imitation-format dataset")],
    task: Annotated[str | None, Query(pattern="^(base|full)$")] = None,
    operator: Annotated[str, Query(max_length=TAG_MAX_LENGTH)] = "",
    tag: Annotated[list[ImportTag] | None, Query(max_length=TAGS_PER_DEMO_MAX - 1)] = None,
) -> ImportResult:
    """Import an imitation dataset; it is validated whole before anything is written, and an
    import that fails part way (507 when the storage cannot be written) leaves nothing.
    Each demo is tagged `imported` and `tag` (at most 49 more).

    The body is refused (413) as soon as it passes the upload limit (`app.api.validation`);
    the zip is read from its spooled file, never copied whole into memory."""
    from starlette.concurrency import run_in_threadpool

    from app.library.imports import UploadError

    if file.size is not None and file.size > studio.settings.max_upload_bytes:
        raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE, f"upload over {studio.settings.max_upload_mb} MB")
    try:
        task_name, created = await run_in_threadpool(
            studio.library.import_upload, file.file, task, operator, list(dict.fromkeys(tag or []))
        )
    except UploadError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from error
    return ImportResult(task=task_name, created=created)


@router.get("/{demo_id}", response_model=DemoDetail)
def get_demo(studio: StudioDep, demo_id: DemoId) -> DemoDetail:
    """A demo's metadata and quality, with its per-step series for plotting."""
    demo = studio.library.get(demo_id)
    series = _series(studio.library.load(demo)) if demo.file_path else _empty_series()
    return DemoDetail(**studio.library.public_demo(demo).model_dump(), series=series)


@router.get("/{demo_id}/trajectory", response_class=FileResponse)
def get_trajectory(studio: StudioDep, demo_id: DemoId) -> Response:
    """The demo file itself (`.npz`, see docs/data.md); its sha256 is in `X-Content-SHA256`."""
    demo = studio.library.get(demo_id)
    if not demo.file_path:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demo {demo_id} has no file yet")
    try:
        return stored_file_response(
            studio.storage,
            demo.file_path,
            media_type="application/octet-stream",
            filename=f"demo-{demo_id:06d}.npz",
            headers={"X-Content-SHA256": demo.sha256},
        )
    except StorageKeyError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demo {demo_id} has no file yet") from error


@router.get(
    "/{demo_id}/camera",
    response_class=Response,
    responses=camera_path_responses(
        "the demo is not saved (being recorded, or incomplete), or its steps lack the robot's pose."
    ),
)
def get_camera_path(
    studio: StudioDep,
    demo_id: DemoId,
    output: Annotated[CameraPathFormat, Query(alias="format", description=FORMAT_DESCRIPTION)] = CameraPathFormat.json,
) -> Response:
    """The camera's pose and field of view at every step of the demo (30 fps; frame f is
    step f), for a film tool: `demo-<id>-camera.chan`, `.usda` or `.json` (docs/camera_paths.md)."""
    from robot.camera_path import CameraPathError, camera_path_from_infos

    demo = studio.library.get(demo_id)
    what = f"demo {demo_id}"
    if demo.status != DemoStatus.saved.value or not demo.file_path:
        raise no_poses(what, CameraPathError(f"it is {demo.status}, not saved"))
    try:
        infos = studio.library.load(demo).infos
    except StorageKeyError as error:  # the row names a file the storage lacks
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demo {demo_id}'s file is missing") from error
    try:
        path = camera_path_from_infos(infos, first_frame=1, source=what)
    except CameraPathError as error:
        raise no_poses(what, error) from error
    return camera_path_response(path, output, f"demo-{demo_id}")


@router.patch(
    "/{demo_id}",
    response_model=DemoPublic,
    responses=conflict("the demo is in the trash (restore it first)."),
)
def update_demo(studio: StudioDep, demo_id: DemoId, changes: DemoUpdate) -> DemoPublic:
    """Change tags (the whole list), rating, notes, excluded or operator."""
    return studio.library.public_demo(studio.library.update(demo_id, changes))


@router.delete("/{demo_id}", response_model=DemoPublic, responses=conflict("the demo is being recorded."))
def trash_demo(studio: StudioDep, demo_id: DemoId) -> DemoPublic:
    """Move a demo to the trash (restore brings it back; purge deletes it for good)."""
    return studio.library.public_demo(studio.library.trash(demo_id))


@router.post("/{demo_id}/restore", response_model=DemoPublic, responses=conflict("the demo is being recorded."))
def restore_demo(studio: StudioDep, demo_id: DemoId) -> DemoPublic:
    return studio.library.public_demo(studio.library.restore(demo_id))


@router.post(
    "/{demo_id}/purge",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=[AdminOnly],
    responses=STORAGE_FAILED | conflict("the demo is not in the trash, or a dataset version holds it."),
)
def purge_demo(studio: StudioDep, demo_id: DemoId) -> None:
    """Delete a trashed demo and its file for good (refused while a dataset holds it). Admins only."""
    studio.library.purge(demo_id)


@router.post(
    "/{demo_id}/keep",
    response_model=DemoPublic,
    responses=STORAGE_FAILED | conflict("the demo is not incomplete, or nothing of it was flushed."),
)
def keep_incomplete(studio: StudioDep, demo_id: DemoId) -> DemoPublic:
    """Save what an interrupted recording flushed before its process died."""
    return studio.library.public_demo(studio.library.keep_incomplete(demo_id))


@router.post(
    "/{demo_id}/discard",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=STORAGE_FAILED | conflict("the demo is saved (delete it to move it to the trash)."),
)
def discard_incomplete(studio: StudioDep, demo_id: DemoId) -> None:
    """Throw away an incomplete recording."""
    studio.library.discard_recording(demo_id)


def _subsample(length: int) -> np.ndarray:
    if length <= MAX_SERIES_POINTS:
        return np.arange(length)
    return np.unique(np.linspace(0, length - 1, MAX_SERIES_POINTS).round().astype(int))


def _series(demonstration: Any) -> DemoSeries:
    from robot.spaces import ACTION_FIELDS

    infos = demonstration.infos
    steps = _subsample(len(infos))

    def field(group: str, key: str) -> list[float | None]:
        values: list[float | None] = []
        for i in steps:
            part = infos[i].get(group)
            visible = group != "framing" or (isinstance(part, dict) and part.get("visible"))
            values.append(float(part[key]) if isinstance(part, dict) and key in part and visible else None)
        return values

    task = demonstration.meta.get("task", "base")
    names = ACTION_FIELDS.get(task, tuple(f"action_{i}" for i in range(demonstration.acts.shape[1])))
    return DemoSeries(
        step=[int(i) + 1 for i in steps],
        time_s=[float(demonstration.timestamps[i + 1]) for i in steps],
        x=field("framing", "x"),
        y=field("framing", "y"),
        area=field("framing", "area"),
        robot_x=field("robot", "x"),
        robot_y=field("robot", "y"),
        robot_yaw=field("robot", "yaw"),
        subject_x=field("subject", "x"),
        subject_y=field("subject", "y"),
        speed=field("robot", "speed"),
        reward=[float(demonstration.rews[i]) for i in steps],
        actions={name: [float(demonstration.acts[i, k]) for i in steps] for k, name in enumerate(names)},
    )


def _empty_series() -> DemoSeries:
    return DemoSeries(
        step=[],
        time_s=[],
        x=[],
        y=[],
        area=[],
        robot_x=[],
        robot_y=[],
        robot_yaw=[],
        subject_x=[],
        subject_y=[],
        speed=[],
        reward=[],
        actions={},
    )
