"""/api/robots: register robot agents, manage their tokens, deploy policies, run them.

A robot's token is answered once, when the robot is made or its token rotated; the
agent presents it on `/ws/agent` and to download the deployed policy's files here
(`Authorization: Bearer <token>`). Commands to a robot (deploy, run, estop, campaigns)
go through its agent connection (`app.robots.hub`), so the robot must be online.

Roles: anyone signed in sees the robots; an operator can e-stop one (stopping a robot is
never gated higher than needed); registering, tokens, deploying, runs and campaigns are
for admins.
"""

from __future__ import annotations

import asyncio
from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, HTTPException, Path, Response, status
from fastapi.responses import FileResponse
from pydantic import BaseModel, Field, StringConstraints

from app.api.deps import AdminOnly, HubDep, bearer_token
from app.api.error_responses import conflict, not_found
from app.api.routes.runs import RunPublic, public_run
from app.api.stored_files import stored_file_response
from app.core.storage import StorageKeyError
from app.library.policies import PolicyNotFoundError
from app.models import RequestModel, Robot, RobotBackend, TextInJson
from app.robots.campaign import DEFAULT_RANDOM_RUNS, DEFAULT_RUNS_PER_START, Campaign, CampaignPlan
from app.robots.hub import RobotHub
from app.robots.registry import RobotNotFoundError
from app.robots.run_request import RunRequest
from robot.agent import protocol as p

router = APIRouter(prefix="/robots", tags=["robots"])

RobotId = Annotated[int, Path(ge=1, le=2**31 - 1, description="a robot's id")]
RobotName = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=64)]


class RobotCreate(RequestModel):
    name: RobotName
    backend: Annotated[RobotBackend, TextInJson]
    """`twin` (the simulated robot) or `ros2` (a real ROSbot)."""


class RobotCreated(BaseModel):
    """A robot and its token: the only time the token is shown (store it on the robot)."""

    id: int
    name: str
    backend: str
    token: str


class RobotPublic(BaseModel):
    id: int
    name: str
    backend: str
    online: bool
    """Connected, and heard from within three heartbeat periods."""
    capabilities: dict[str, Any]
    """What the agent's last `hello` said: tasks, control_hz, starts."""
    deployed_policy_id: int | None
    deploy_status: str
    """none, pending, ready, refused or error."""
    deploy_reason: str
    last_heartbeat_at: datetime | None
    created_at: datetime
    token_created_at: datetime
    token_revoked: bool
    run_id: int | None
    """The run in progress, if any."""
    campaign_running: bool
    campaign_id: int | None
    """The robot's newest campaign since the studio started (GET /{id}/sim2real has its
    progress); None before its first, so a page need not ask and be answered 404."""


class RobotList(BaseModel):
    items: list[RobotPublic]
    total: int


class DeployRequest(RequestModel):
    policy_id: int = Field(ge=1, le=2**31 - 1)
    force: bool = False
    """Deploy even a policy that is not ready (PolicyPublic.ready: not evaluated, or framing
    under 90% of its evaluation shots); without it such a policy is refused with 409."""


class RunCreate(RequestModel):
    start: p.StartName = "P3"
    """P1..P5, left, centre, right, random, or here (a real robot where it stands: no sim twin)."""
    seed: int | None = Field(default=None, ge=0, le=2**31 - 1)
    """Drawn by the studio when not given, so that the sim twin starts exactly as the robot."""
    max_seconds: float = Field(default=60.0, gt=0, le=600)
    realtime: bool = True
    frame_hz: float = Field(default=10.0, ge=0, le=30)


class EStopRequest(RequestModel):
    reason: str = Field(default="", max_length=500)


class EStopResult(BaseModel):
    robot_id: int
    sent: bool
    run_id: int | None
    """The run in progress when the estop was sent."""


class CampaignCreate(RequestModel):
    runs_per_start: int = Field(default=DEFAULT_RUNS_PER_START, ge=0, le=100)
    """Runs from each of P1 (left), P3 (centre) and P5 (right)."""
    random_runs: int = Field(default=DEFAULT_RANDOM_RUNS, ge=0, le=1000)
    max_seconds: float = Field(default=60.0, gt=0, le=600)
    seed: int | None = Field(default=None, ge=0, le=2**31 - 10_000)
    """Run i gets seed + i; drawn when not given."""
    frame_hz: float = Field(default=0.0, ge=0, le=30)


class CampaignPublic(BaseModel):
    id: int
    robot_id: int
    policy_id: int
    status: Literal["running", "finished", "cancelled", "failed"]
    error: str
    seed: int
    runs_total: int
    runs_done: int
    current_run_id: int | None
    run_ids: list[int]
    starts: list[str]
    """The plan: each run's start, in order (run i has seed + i)."""
    created_at: datetime
    finished_at: datetime | None


def _public(hub: RobotHub, robot: Robot) -> RobotPublic:
    assert robot.id is not None
    return RobotPublic(
        id=robot.id,
        name=robot.name,
        backend=robot.backend,
        online=hub.online(robot.id),
        capabilities=robot.capabilities,
        deployed_policy_id=robot.deployed_policy_id,
        deploy_status=robot.deploy_status,
        deploy_reason=robot.deploy_reason,
        last_heartbeat_at=hub.last_heartbeat_at(robot),
        created_at=robot.created_at,
        token_created_at=robot.token_created_at,
        token_revoked=robot.token_revoked_at is not None,
        run_id=hub.active_run_id(robot.id),
        campaign_running=hub.campaign_running(robot.id),
        campaign_id=campaign.id if (campaign := hub.campaigns.get(robot.id)) is not None else None,
    )


def _campaign(campaign: Campaign) -> CampaignPublic:
    return CampaignPublic(
        id=campaign.id,
        robot_id=campaign.robot_id,
        policy_id=campaign.policy_id,
        status=campaign.status,  # type: ignore[arg-type]  # one of the four, by construction
        error=campaign.error,
        seed=campaign.seed,
        runs_total=len(campaign.starts),
        runs_done=campaign.runs_done,
        current_run_id=campaign.current_run_id,
        run_ids=list(campaign.run_ids),
        starts=list(campaign.starts),
        created_at=campaign.created_at,
        finished_at=campaign.finished_at,
    )


# -- robots ------------------------------------------------------------------------------


@router.post(
    "",
    response_model=RobotCreated,
    status_code=status.HTTP_201_CREATED,
    dependencies=[AdminOnly],
    responses=conflict("a robot of that name exists already (nothing is made)."),
)
async def create_robot(hub: HubDep, request: RobotCreate) -> RobotCreated:
    """Register a robot; the answer holds its token, shown this once. 409 on a taken name."""
    robot, token = await asyncio.to_thread(hub.registry.create, request.name, request.backend)
    assert robot.id is not None
    return RobotCreated(id=robot.id, name=robot.name, backend=robot.backend, token=token)


@router.get("", response_model=RobotList)
async def list_robots(hub: HubDep) -> RobotList:
    robots = await asyncio.to_thread(hub.registry.all)
    return RobotList(items=[_public(hub, r) for r in robots], total=len(robots))


@router.get("/{robot_id}", response_model=RobotPublic)
async def get_robot(hub: HubDep, robot_id: RobotId) -> RobotPublic:
    return _public(hub, await asyncio.to_thread(hub.registry.get, robot_id))


@router.delete("/{robot_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[AdminOnly])
async def delete_robot(hub: HubDep, robot_id: RobotId) -> Response:
    """Delete the robot with its runs and their series; its agent is stopped and disconnected."""
    await asyncio.to_thread(hub.registry.revoke, robot_id)  # first: no reconnecting while it goes
    await hub.forget_robot(robot_id)
    await asyncio.to_thread(hub.runs.delete_files_of_robot, robot_id)
    await asyncio.to_thread(hub.registry.delete, robot_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


# -- tokens ------------------------------------------------------------------------------


@router.post("/{robot_id}/token", response_model=RobotCreated, dependencies=[AdminOnly])
async def rotate_token(hub: HubDep, robot_id: RobotId) -> RobotCreated:
    """A new token, shown this once; the old one stops working now and its connection closes."""
    robot, token = await asyncio.to_thread(hub.registry.rotate, robot_id)
    await hub.close_robot(robot_id, p.CLOSE_UNAUTHORISED, "the robot's token was rotated")
    return RobotCreated(id=robot_id, name=robot.name, backend=robot.backend, token=token)


@router.delete("/{robot_id}/token", response_model=RobotPublic, dependencies=[AdminOnly])
async def revoke_token(hub: HubDep, robot_id: RobotId) -> RobotPublic:
    """Refuse the robot's token from now on (rotate to let it back); its connection closes."""
    robot = await asyncio.to_thread(hub.registry.revoke, robot_id)
    await hub.close_robot(robot_id, p.CLOSE_UNAUTHORISED, "the robot's token was revoked")
    return _public(hub, robot)


# -- the deployed policy, for agents -------------------------------------------------------


async def _deployed_file(hub: HubDep, robot_id: int, authorization: str | None, name: str, media: str) -> Response:
    if not await asyncio.to_thread(hub.registry.verify, robot_id, bearer_token(authorization)):
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "a missing, wrong or revoked robot token",
            headers={"WWW-Authenticate": "Bearer"},
        )
    robot = await asyncio.to_thread(hub.registry.get, robot_id)
    if robot.deployed_policy_id is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"nothing is deployed on robot {robot_id}")
    policy_id = robot.deployed_policy_id
    try:
        key = await asyncio.to_thread(hub.policies.artifact_key, policy_id, name)
        policy = await asyncio.to_thread(hub.policies.get, policy_id)
        headers = {"X-Content-SHA256": policy.artifacts[name]["sha256"], "X-Policy-Id": str(policy_id)}
        filename = f"policy-{policy_id}-{key.rpartition('/')[2]}"
        return await asyncio.to_thread(stored_file_response, hub.policies.storage, key, media, filename, headers)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    except StorageKeyError as error:  # the row names a file the storage lacks (its message would name the storage)
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"policy {policy_id} has no {name} file") from error


Authorization = Annotated[str | None, Header(description="Bearer <the robot's token>")]


@router.get("/{robot_id}/policy/onnx", response_class=FileResponse)
async def get_deployed_onnx(hub: HubDep, robot_id: RobotId, authorization: Authorization = None) -> Response:
    """The deployed policy's ONNX file, for the robot's agent (its token required)."""
    return await _deployed_file(hub, robot_id, authorization, "onnx", "application/octet-stream")


@router.get("/{robot_id}/policy/contract", response_class=FileResponse)
async def get_deployed_contract(hub: HubDep, robot_id: RobotId, authorization: Authorization = None) -> Response:
    """The deployed policy's contract, for the robot's agent (its token required)."""
    return await _deployed_file(hub, robot_id, authorization, "contract", "application/json")


# -- commands ----------------------------------------------------------------------------


@router.post(
    "/{robot_id}/deploy",
    response_model=RobotPublic,
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[AdminOnly],
    responses=not_found("the policy does not exist.")
    | conflict(
        "the robot is offline or busy, does not run the policy's task or control rate, or the policy is not "
        "ready (PolicyPublic.readiness says why) and `force` is not true. Nothing is sent to the robot."
    ),
)
async def deploy(hub: HubDep, robot_id: RobotId, request: DeployRequest) -> RobotPublic:
    """Push a policy to the robot: its deploy status is pending until the agent answers
    ready, refused or error. 404 for an unknown policy; 409 when the robot is offline,
    busy, or does not run the policy's task, or when the policy is not ready (not
    evaluated, or framing under 90% of its evaluation shots) and `force` is not true."""
    try:
        robot = await hub.deploy(robot_id, request.policy_id, force=request.force)
    except PolicyNotFoundError as error:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(error)) from error
    return _public(hub, robot)


@router.post(
    "/{robot_id}/run",
    response_model=RunPublic,
    status_code=status.HTTP_201_CREATED,
    dependencies=[AdminOnly],
    responses=conflict(
        "the robot is offline, has no policy ready, has a run or a sim-to-real campaign in progress, does not "
        "offer the start, or the sim twin cannot run its policy. Nothing is sent to the robot."
    ),
)
async def start_run(hub: HubDep, robot_id: RobotId, request: RunCreate) -> RunPublic:
    """Run the deployed policy once. 409 when the robot is offline, has no policy ready,
    or a run (or a campaign) is in progress."""
    run = await hub.start_run(
        robot_id,
        RunRequest(
            start=request.start,
            seed=request.seed,
            max_seconds=request.max_seconds,
            realtime=request.realtime,
            frame_hz=request.frame_hz,
        ),
    )
    return public_run(run, None)


@router.post(
    "/{robot_id}/estop",
    response_model=EStopResult,
    status_code=status.HTTP_202_ACCEPTED,
    responses=conflict("the robot is not connected: nothing to stop (a campaign of it is cancelled all the same)."),
)
async def estop(hub: HubDep, robot_id: RobotId, request: EStopRequest | None = None) -> EStopResult:
    """Stop the robot now (with or without a run) and cancel its campaign. The message is
    sent before anything else is looked up; 409 when the robot is not connected."""
    run_id = hub.active_run_id(robot_id)
    if await hub.estop(robot_id, request.reason if request else ""):
        return EStopResult(robot_id=robot_id, sent=True, run_id=run_id)
    await asyncio.to_thread(hub.registry.get, robot_id)  # 404 for a robot that does not exist
    raise HTTPException(status.HTTP_409_CONFLICT, f"robot {robot_id} is not connected: nothing to stop")


# -- sim-to-real campaigns ---------------------------------------------------------------


@router.post(
    "/{robot_id}/sim2real",
    response_model=CampaignPublic,
    status_code=status.HTTP_202_ACCEPTED,
    dependencies=[AdminOnly],
    responses=conflict(
        "the robot is offline, has no policy ready, has a run or a campaign in progress, or does not offer the "
        "campaign's starts. Nothing is sent to the robot."
    ),
)
async def start_campaign(hub: HubDep, robot_id: RobotId, request: CampaignCreate | None = None) -> CampaignPublic:
    """Run the paper's sim-to-real evaluation on the robot: `runs_per_start` runs from
    each of P1, P3 and P5, then `random_runs` from random starts. 409 when the robot is
    offline, has no policy ready, is busy, or cannot start from those starts."""
    request = request or CampaignCreate()
    plan = CampaignPlan(
        runs_per_start=request.runs_per_start,
        random_runs=request.random_runs,
        max_seconds=request.max_seconds,
        seed=request.seed,
        frame_hz=request.frame_hz,
    )
    if not plan.starts():
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "a campaign needs at least one run")
    return _campaign(await hub.start_campaign(robot_id, plan))


def _campaign_of(hub: RobotHub, robot_id: int) -> Campaign:
    campaign = hub.campaigns.get(robot_id)
    if campaign is None:
        raise RobotNotFoundError(f"robot {robot_id} has run no campaign since the studio started")
    return campaign


@router.get(
    "/{robot_id}/sim2real",
    response_model=CampaignPublic,
    responses=not_found("the robot does not exist, or has run no campaign since the studio started."),
)
async def get_campaign(hub: HubDep, robot_id: RobotId) -> CampaignPublic:
    """The robot's newest campaign's progress (the tables: GET /api/policies/{id}/sim2real)."""
    await asyncio.to_thread(hub.registry.get, robot_id)
    return _campaign(_campaign_of(hub, robot_id))


@router.delete(
    "/{robot_id}/sim2real",
    response_model=CampaignPublic,
    dependencies=[AdminOnly],
    responses=conflict("the campaign has ended already (finished, cancelled or failed)."),
)
async def cancel_campaign(hub: HubDep, robot_id: RobotId) -> CampaignPublic:
    """Cancel the running campaign: its run in progress is stopped (estop), no other starts."""
    await asyncio.to_thread(hub.registry.get, robot_id)
    campaign = _campaign_of(hub, robot_id)
    if not campaign.running:
        raise HTTPException(status.HTTP_409_CONFLICT, f"campaign {campaign.id} has {campaign.status} already")
    await hub.cancel_campaign(robot_id)
    return _campaign(campaign)
