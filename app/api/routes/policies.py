"""/api/policies: the registry of trained policies, their metrics, artifacts and lineage.

An improved policy (an improve job's: `POST /api/jobs` with kind "improve") names its
parent and its lineage; `GET /api/policies/{id}/correction-datasets` lists the dataset
versions the Policies page offers to improve a policy with."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Path, Query, status
from fastapi.responses import FileResponse, PlainTextResponse, Response
from pydantic import BaseModel

from app.api.camera_paths import (
    FORMAT_DESCRIPTION,
    CameraPathFormat,
    camera_path_response,
    camera_path_responses,
    no_poses,
)
from app.api.deps import AdminOnly, StudioDep
from app.api.stored_files import stored_file_response
from app.core.storage import StorageKeyError
from app.jobs.improve import CorrectionDataset, correction_datasets
from app.library.policies import PolicyNotFoundError, readiness
from app.models import Policy, PolicyLineage, ShotName
from app.robots.runs import RunStore
from app.robots.sim2real import RunRecord, Sim2RealReport, make_report, to_markdown
from robot.starts import START_SPECS

router = APIRouter(prefix="/policies", tags=["policies"])

PolicyId = Annotated[int, Path(ge=1, le=2**31 - 1, description="a policy's id")]


class PolicyPublic(BaseModel):
    id: int
    algo: str
    task: str
    shot: ShotName
    """The move the policy performs: a rollout of it on the Capture page runs this shot."""
    dataset_version_id: int | None
    job_id: int | None
    seed: int
    total_timesteps: int
    metrics: dict[str, Any]
    """The evaluation: `overall` and `by_start[group]` summaries (`framed_rate`, `success_rate`
    (completed), returns, framing errors), `onnx_parity_max_abs_error`, and for GAIL with a
    BC warm start `warm_start` (the warm-started policy's evaluation alone)."""
    artifacts: dict[str, Any]
    created_at: datetime
    ready: bool
    """Ready to deploy: evaluated, and framing at least `app.library.policies.READY_FRAMED_RATE` (90%)
    of its evaluation shots. Deploying one that is not needs `force` (POST /api/robots/{id}/deploy)."""
    readiness: str
    """Why it is not ready ("frames 40% of evaluation shots, below 90%", "not evaluated",
    "no framed rate measured ..."); empty when it is."""
    parent_policy_id: int | None = None
    """The policy this one improves on (learning from a person's corrections), or None."""
    lineage: PolicyLineage | None = None
    """How an improved policy was made: its parent, the dataset versions it learned from
    (the base ones, then the corrections), the method and the steps each gave."""


class PolicyList(BaseModel):
    items: list[PolicyPublic]
    total: int


class CorrectionDatasetList(BaseModel):
    items: list[CorrectionDataset]
    """Newest version first."""


def _public(policy: Policy) -> PolicyPublic:
    ready, reason = readiness(policy.metrics)
    fields = {name: getattr(policy, name) for name in PolicyPublic.model_fields if name not in ("ready", "readiness")}
    return PolicyPublic(**fields, ready=ready, readiness=reason)


@router.get("", response_model=PolicyList)
def list_policies(
    studio: StudioDep,
    task: Annotated[str | None, Query(pattern="^(base|full)$")] = None,
    algo: Annotated[str | None, Query(pattern="^(gail|ppo|bc|td3)$")] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> PolicyList:
    policies, total = studio.policies.page(task, algo, limit, offset)
    return PolicyList(items=[_public(p) for p in policies], total=total)


@router.get("/{policy_id}", response_model=PolicyPublic)
def get_policy(studio: StudioDep, policy_id: PolicyId) -> PolicyPublic:
    try:
        return _public(studio.policies.get(policy_id))
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error


@router.get("/{policy_id}/correction-datasets", response_model=CorrectionDatasetList)
def get_correction_datasets(studio: StudioDep, policy_id: PolicyId) -> CorrectionDatasetList:
    """The datasets whose newest version holds demos of the policy's task only, newest
    version first, each with its corrected rollouts (all, and this policy's) and the steps
    an improve job would learn from it: what to improve the policy with."""
    try:
        policy = studio.policies.get(policy_id)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    return CorrectionDatasetList(items=correction_datasets(studio, policy))


def _artifact(studio: Any, policy_id: int, name: str, media_type: str) -> Response:
    """The artifact from the storage (streamed from a remote one), its sha256 in a header."""
    registry = studio.policies
    try:
        key = registry.artifact_key(policy_id, name)
        sha = registry.get(policy_id).artifacts[name]["sha256"]
        return stored_file_response(
            studio.storage,
            key,
            media_type=media_type,
            filename=f"policy-{policy_id}-{key.rpartition('/')[2]}",
            headers={"X-Content-SHA256": sha},
        )
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except StorageKeyError as error:  # the row names a file the storage lacks (its message would name the storage)
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"policy {policy_id} has no {name} file") from error


@router.get("/{policy_id}/onnx", response_class=FileResponse)
def get_onnx(studio: StudioDep, policy_id: PolicyId) -> Response:
    """The ONNX model: observations (float32, batch x fields) in, deterministic actions out."""
    return _artifact(studio, policy_id, "onnx", "application/octet-stream")


@router.get("/{policy_id}/contract", response_class=FileResponse)
def get_contract(studio: StudioDep, policy_id: PolicyId) -> Response:
    """What a robot agent checks before running the policy: fields, units, limits, rate, sha256."""
    return _artifact(studio, policy_id, "contract", "application/json")


@router.get("/{policy_id}/model", response_class=FileResponse, dependencies=[AdminOnly])
def get_model(studio: StudioDep, policy_id: PolicyId) -> Response:
    """The SB3 zip, for further training or analysis; admins only. **Loading it runs code**:
    SB3's zip holds pickles, so load only files of a studio you trust. Robots never get it:
    they run the ONNX file."""
    return _artifact(studio, policy_id, "model", "application/zip")


@router.get(
    "/{policy_id}/camera",
    response_class=Response,
    responses=camera_path_responses(
        "the policy's ONNX file cannot run in the simulator, or the rollout's steps lack the robot's pose."
    ),
)
def get_camera_path(
    studio: StudioDep,
    policy_id: PolicyId,
    output: Annotated[CameraPathFormat, Query(alias="format", description=FORMAT_DESCRIPTION)] = CameraPathFormat.json,
    start: Annotated[
        str, Query(pattern="^(" + "|".join(START_SPECS) + ")$", description="where the rollout starts")
    ] = "centre",
    seed: Annotated[int, Query(ge=0, le=2**31 - 1, description="the episode's seed (start noise, random starts)")] = 0,
) -> Response:
    """The camera path of one rollout of the policy (its ONNX file) in the simulator, from
    `start` with `seed`: the same rollout for the same arguments. Frame 0 is the reset;
    `policy-<id>-<start>-seed<seed>-camera.chan`, `.usda` or `.json` (docs/camera_paths.md).
    The rollout runs for this request: up to an episode's 1500 steps, a second or two."""
    from app.viewer.rollouts import PolicyRunError, roll_out
    from robot.camera_path import CameraPathError, camera_path_from_infos

    registry = studio.policies
    try:
        policy = registry.get(policy_id)
        with registry.materialise_artifact(policy_id, "onnx") as onnx:  # a cached copy from a remote storage
            [(_, trace)] = roll_out(onnx, policy.task, [start], seed, shot=policy.shot)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except StorageKeyError as error:  # the row names a file the storage lacks
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"policy {policy_id} has no onnx file") from error
    except PolicyRunError as error:
        raise HTTPException(status.HTTP_409_CONFLICT, f"policy {policy_id}: {error}") from error
    what = f"policy {policy_id}'s rollout from {start} (seed {seed})"
    try:
        path = camera_path_from_infos(trace.infos, first_frame=0, source=what)
    except CameraPathError as error:
        raise no_poses(what, error) from error
    return camera_path_response(path, output, f"policy-{policy_id}-{start}-seed{seed}")


@router.get(
    "/{policy_id}/sim2real",
    response_model=Sim2RealReport,
    responses={200: {"content": {"text/markdown": {"schema": {"type": "string"}}}}},
)
def get_sim2real(
    studio: StudioDep,
    policy_id: PolicyId,
    output: Annotated[Literal["json", "markdown"], Query(alias="format")] = "json",
    robot_id: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
    campaign_id: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
) -> Any:
    """The paper's sim-to-real tables (II-V) from the policy's runs that ran to an outcome
    (finished, or stopped by the safety layer), on one robot or all, in one campaign or
    all: per canonical start, sim vs real reward, final framing and SRCC; the framing
    errors; the completed and framed rates, per start and from random starts.
    `format=markdown` answers the tables."""
    try:
        studio.policies.get(policy_id)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    store = RunStore(studio.db, studio.storage)
    records = []
    for run in store.ended(policy_id, robot_id, campaign_id):
        assert run.id is not None
        document = store.read_series(run.id) or {}
        records.append(
            RunRecord(
                start=run.start,
                outcome=run.outcome,
                total_reward=run.total_reward,
                sim_total_reward=run.sim_total_reward,
                real=document.get("real", {}),
                sim=document.get("sim", {}),
                sim_outcome=document.get("sim_outcome"),
            )
        )
    report = make_report(records, policy_id, robot_id, campaign_id)
    if output == "markdown":
        return PlainTextResponse(to_markdown(report), media_type="text/markdown")
    return report
