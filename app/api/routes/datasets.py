"""/api/datasets: named, versioned, frozen selections of demos, and their exports."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

from fastapi import APIRouter, Path, Query, status
from fastapi.responses import FileResponse, Response

from app.api.deps import StudioDep
from app.api.error_responses import STORAGE_FAILED, conflict, not_found
from app.api.stored_files import stored_file_response
from app.library.datasets import DatasetChange, DatasetCreate, DatasetWithSelection
from app.models import MAX_ROW_ID, DatasetList, DatasetPublic, DatasetVersion, DatasetVersionPublic

router = APIRouter(prefix="/datasets", tags=["datasets"])

DatasetId = Annotated[int, Path(ge=1, le=MAX_ROW_ID, description="a dataset's id")]
VersionId = Annotated[int, Path(ge=1, le=MAX_ROW_ID, description="a dataset version's id")]
UNUSABLE_DEMOS = conflict(
    "the selection is empty (or, with leave_out, nothing is left), or holds demos not saved or in the trash."
)


class ExportFormat(StrEnum):
    imitation = "imitation"
    lerobot = "lerobot"


def _version_public(version: DatasetVersion) -> DatasetVersionPublic:
    return DatasetVersionPublic.model_validate(version, from_attributes=True)


@router.post(
    "",
    response_model=DatasetWithSelection,
    status_code=status.HTTP_201_CREATED,
    responses=not_found("a demo id names no demo.")
    | conflict(
        "a dataset of that name exists, or the selection is empty (or, with leave_out, nothing is left) "
        "or holds demos not saved or trashed."
    ),
)
def create_dataset(studio: StudioDep, request: DatasetCreate) -> DatasetWithSelection:
    """A new dataset from demo ids or a filter; answers its `id`, first `version_id`, and
    what of the selection was left out (`leave_out`) or went in though excluded."""
    return studio.datasets.answer(studio.datasets.create_reporting(request))


@router.get("", response_model=DatasetList)
def list_datasets(
    studio: StudioDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_ROW_ID)] = 0,
) -> DatasetList:
    items, total = studio.datasets.page(limit, offset)
    return DatasetList(items=items, total=total)


@router.get("/{dataset_id}", response_model=DatasetPublic)
def get_dataset(studio: StudioDep, dataset_id: DatasetId) -> DatasetPublic:
    return studio.datasets.public(dataset_id)


@router.patch(
    "/{dataset_id}",
    response_model=DatasetWithSelection,
    responses=UNUSABLE_DEMOS | not_found("the dataset does not exist, or a demo id names no demo."),
)
def change_dataset(studio: StudioDep, dataset_id: DatasetId, request: DatasetChange) -> DatasetWithSelection:
    """Every change makes a new immutable version; older versions stay as they were."""
    return studio.datasets.answer(studio.datasets.change_reporting(dataset_id, request))


@router.get("/{dataset_id}/versions", response_model=list[DatasetVersionPublic])
def list_versions(studio: StudioDep, dataset_id: DatasetId) -> list[DatasetVersionPublic]:
    return [_version_public(v) for v in studio.datasets.versions(dataset_id)]


@router.get("/{dataset_id}/versions/{version_id}", response_model=DatasetVersionPublic)
def get_version(studio: StudioDep, dataset_id: DatasetId, version_id: VersionId) -> DatasetVersionPublic:
    return _version_public(studio.datasets.version(version_id, dataset_id))


@router.get(
    "/{dataset_id}/versions/{version_id}/export",
    response_class=FileResponse,
    responses=STORAGE_FAILED | conflict("a demo of the version no longer matches its content hash."),
)
def export_version(
    studio: StudioDep,
    dataset_id: DatasetId,
    version_id: VersionId,
    format: Annotated[ExportFormat, Query()] = ExportFormat.imitation,
) -> Response:
    """A zip of the version in imitation's format (`imitation.data.serialize.load` reads the
    unzipped folder) or in LeRobot v3's layout."""
    version = studio.datasets.version(version_id, dataset_id)
    key = studio.datasets.export_zip(version, format.value)
    name = studio.datasets.dataset_name(dataset_id)
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:64] or "dataset"
    filename = f"{safe}-v{version.number}-{format.value}.zip"
    return stored_file_response(studio.storage, key, media_type="application/zip", filename=filename)
