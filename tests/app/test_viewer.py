"""The 3D view: the stage, demo paths with heading arrows, and the robot during teleop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.teleop import protocol as p
from app.teleop.session import TeleopSession
from app.viewer.server import StudioViewer
from tests.app.test_serve import free_port


@pytest.fixture
def viewer():
    viewer = StudioViewer(port=free_port())
    yield viewer
    viewer.close()


def test_selected_demos_are_drawn_as_paths_with_heading_arrows(client, studio, add_demo, viewer):
    client.app.state.viewer = viewer
    demos = [add_demo("base", i) for i in range(3)]
    response = client.put("/api/viewer/selection", json={"demo_ids": [d.id for d in demos]})
    assert response.status_code == 200 and response.json()["demo_ids"] == [d.id for d in demos]
    assert response.json()["port"] == viewer.port
    # One path, one set of arrows (a heading a second) and one label per demo.
    assert len(viewer._demo_nodes) == 3 * 3
    take = studio.library.load(demos[0])
    arrows = viewer._demo_nodes[1]
    assert len(arrows.points) == math.ceil(len(take) / 30)
    client.put("/api/viewer/selection", json={"demo_ids": [demos[0].id]})
    assert viewer.demo_ids == [demos[0].id] and len(viewer._demo_nodes) == 3  # replaced, not added
    assert client.put("/api/viewer/selection", json={"demo_ids": [999]}).status_code == 404
    client.app.state.viewer = None
    off = {"available": False, "url": None, "port": None, "demo_ids": [], "tracks": []}
    assert client.get("/api/viewer").json() == off


def test_the_robot_and_its_frustum_follow_the_teleop_session(studio, viewer):
    session = TeleopSession(studio.library, clock=lambda: 0.0)
    try:
        session.handle(p.InputMessage(axes=[0.0, -1.0], buttons=[0, 0, 0, 0, 1], t=0.0))
        session.tick()
        viewer.follow(session)
        robot = session.info["robot"]
        assert np.allclose(viewer._robot.position[:2], (robot["x"], robot["y"]))
        camera = session.env.dynamics.camera_pose()
        assert np.allclose(viewer._frustum.position, camera.position)
        # The frustum looks where the camera does: its +z (OpenCV) is the camera's forward.
        import viser.transforms as tf

        rotation = tf.SO3(np.array(viewer._frustum.wxyz)).as_matrix()
        assert np.allclose(rotation[:, 2], camera.forward, atol=1e-6)
        viewer.show_demos([])  # something else to look at: the last teleop's robot steps aside
        assert not viewer._robot.visible and not viewer._frustum.visible
    finally:
        session.close()


def test_a_policys_rollouts_are_drawn_from_its_stored_onnx_file(client, studio, viewer):
    from app.core.storage import sha256_of_file
    from tests.robot.agent.conftest import export_policy_folder

    client.app.state.viewer = viewer
    policy = studio.policies.create(algo="ppo", task="base")
    folder = export_policy_folder(studio.policies.folder(policy.id), policy_id=policy.id)
    files = {"onnx": folder / "policy.onnx", "contract": folder / "contract.json"}
    studio.policies.update(
        policy.id, artifacts={k: {"file": f.name, "sha256": sha256_of_file(f)} for k, f in files.items()}
    )

    answer = client.put("/api/viewer/rollouts", json={"policy_id": policy.id, "starts": ["P1", "P3"]})
    assert answer.status_code == 200, answer.text
    rollouts = answer.json()["rollouts"]
    assert [r["start"] for r in rollouts] == ["P1", "P3"] and all(r["length"] > 0 for r in rollouts)
    assert len(viewer._demo_nodes) >= 2  # a path per rollout, at least

    assert client.put("/api/viewer/rollouts", json={"policy_id": 999}).status_code == 404
    files["onnx"].unlink()  # the row still names it: a clear 404, not a server error
    missing = client.put("/api/viewer/rollouts", json={"policy_id": policy.id, "starts": ["P1"]})
    assert missing.status_code == 404 and "has no onnx file" in missing.json()["detail"]
