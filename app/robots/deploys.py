"""Deploying a policy to a robot: the checks, the `deploy` message, the agent's answer.

The studio sends `deploy` with the URLs of the policy's ONNX file and contract; the
robot's deploy status is pending until the agent answers `deploy_status` (ready, or an
error with the reason). A robot that reconnects gets its deployment back
(`Deploys.resume`).
"""

from __future__ import annotations

import asyncio
import json
from typing import Any

from app.library.policies import PolicyNotFoundError, readiness
from app.models import DeployState, Robot
from app.robots.connection import AgentConnection, AgentMessageError, RobotOfflineError
from app.robots.hub_state import HubState
from app.robots.live_status import publish_status
from app.robots.registry import RobotConflictError
from robot.agent import protocol as p


class PolicyNotReadyError(RobotConflictError):
    """The policy's evaluation says it is not ready (`app.library.policies.readiness`) and the deploy
    was not forced."""


class Deploys:
    def __init__(self, state: HubState) -> None:
        self.state = state

    async def deploy(self, robot_id: int, policy_id: int, force: bool = False) -> Robot:
        """Send `deploy`; the robot's deploy status is pending until the agent answers.

        A policy that is not ready (`app.library.policies.readiness`: not evaluated, or framing
        under 90% of its evaluation shots) is refused unless `force`. That check comes
        last, so that a refusal `force` would not lift (offline, busy, another task) says
        so instead of asking for `force`."""
        state = self.state
        robot = await asyncio.to_thread(state.registry.get, robot_id)
        policy = await asyncio.to_thread(state.policies.get, policy_id)  # PolicyNotFoundError: 404
        connection = state.connection(robot_id)
        tasks = list(robot.capabilities.get("tasks") or [])
        if policy.task not in tasks:
            raise RobotConflictError(f"policy {policy_id} is a {policy.task} policy; robot {robot_id} runs {tasks}")
        if robot_id in state.active or robot_id in state.starting or state.campaign_running(robot_id):
            raise RobotConflictError(f"robot {robot_id} has a run in progress")
        contract = await asyncio.to_thread(self.contract, policy_id)
        if contract is None:
            raise RobotConflictError(f"policy {policy_id} has no ONNX file and contract to deploy")
        control_hz = robot.capabilities.get("control_hz")
        if control_hz is not None and contract.get("control_hz") != control_hz:
            raise RobotConflictError(
                f"policy {policy_id} runs at {contract.get('control_hz')} Hz; robot {robot_id} at {control_hz} Hz"
            )
        ready, reason = readiness(policy.metrics)
        if not ready and not force:
            raise PolicyNotReadyError(
                f"policy {policy_id} is not ready ({reason}): nothing was sent to robot {robot_id}; "
                'deploy it anyway with "force": true'
            )
        before = robot
        robot = await asyncio.to_thread(state.registry.set_deploy, robot_id, policy_id, DeployState.pending)
        try:
            await connection.send(self.deploy_message(robot_id, policy_id, contract["onnx"]["sha256"]))
        except Exception as error:  # the socket went away between the check and the send: undo
            await asyncio.to_thread(
                state.registry.update,
                robot_id,
                deployed_policy_id=before.deployed_policy_id,
                deploy_status=before.deploy_status,
                deploy_reason=before.deploy_reason,
            )
            raise RobotOfflineError(f"robot {robot_id} went offline") from error
        await publish_status(state, robot_id)
        return robot

    async def resume(self, connection: AgentConnection, robot: Robot, held: p.Deployed | None) -> None:
        """The agent still holding the deployed policy is ready at once; one that lost it
        (a restart, a new disk) is sent it again. Its readiness is not asked again: it was
        deployed (forced or not) already, and this only restores that."""
        registry = self.state.registry
        assert robot.id is not None
        if robot.deployed_policy_id is None:
            return
        contract = await asyncio.to_thread(self.contract, robot.deployed_policy_id)
        if contract is None:
            await asyncio.to_thread(
                registry.set_deploy,
                robot.id,
                robot.deployed_policy_id,
                DeployState.error,
                f"policy {robot.deployed_policy_id} is no longer in the registry",
            )
            return
        sha = contract["onnx"]["sha256"]
        if held is not None and held.policy_id == robot.deployed_policy_id and held.sha256 == sha:
            await asyncio.to_thread(registry.set_deploy, robot.id, held.policy_id, DeployState.ready)
            return
        await asyncio.to_thread(registry.set_deploy, robot.id, robot.deployed_policy_id, DeployState.pending)
        await connection.send(self.deploy_message(robot.id, robot.deployed_policy_id, sha))

    async def on_deploy_status(self, connection: AgentConnection, message: p.DeployStatus) -> None:
        registry = self.state.registry
        robot_id = connection.robot_id
        robot = await asyncio.to_thread(registry.get, robot_id)
        if message.policy_id != robot.deployed_policy_id:
            raise AgentMessageError(
                f"deploy_status for policy {message.policy_id}, but policy {robot.deployed_policy_id} is deployed"
            )
        deploy_state, reason = DeployState(message.status), message.reason
        if deploy_state is DeployState.ready and message.sha256:
            contract = await asyncio.to_thread(self.contract, message.policy_id)
            if contract is not None and message.sha256 != contract["onnx"]["sha256"]:
                deploy_state, reason = DeployState.error, f"the agent loaded a file of sha256 {message.sha256[:12]}..."
        await asyncio.to_thread(registry.set_deploy, robot_id, message.policy_id, deploy_state, reason)
        await publish_status(self.state, robot_id)

    def deploy_message(self, robot_id: int, policy_id: int, sha256: str) -> p.Deploy:
        # Paths relative to the studio's root: the agent joins them to the URL it connected to.
        return p.Deploy(
            policy_id=policy_id,
            onnx_url=f"/api/robots/{robot_id}/policy/onnx",
            contract_url=f"/api/robots/{robot_id}/policy/contract",
            sha256=sha256,
        )

    def contract(self, policy_id: int) -> dict[str, Any] | None:
        """The policy's contract, if it has an ONNX file and a readable contract naming its sha256."""
        policies = self.state.policies
        try:
            policies.artifact_key(policy_id, "onnx")
            contract: dict[str, Any] = json.loads(policies.read_artifact(policy_id, "contract"))
            sha = contract["onnx"]["sha256"]
        except (PolicyNotFoundError, OSError, ValueError, KeyError, TypeError):
            return None
        return contract if isinstance(sha, str) and len(sha) == 64 else None
