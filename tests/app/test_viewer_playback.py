"""Playback in the 3D view: the timeline, paths coloured by framing error, the robots moved
along their shots, the camera image at a step, and `PUT /api/viewer/playback`."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from app.viewer.framing_colours import (
    FAR_OFF,
    FRAMED,
    OFF_CENTRE,
    UNSEEN,
    centre_errors,
    error_colours,
    linear_rgb,
)
from app.viewer.playback import Timeline
from app.viewer.server import StudioViewer
from app.viewer.tracks import Track, track_from_infos, track_from_run_series
from tests.app.test_serve import free_port


@pytest.fixture
def viewer():
    viewer = StudioViewer(port=free_port())
    yield viewer
    viewer.close()


def straight_track(key: str, steps: int, y_m: float = -6.0) -> Track:
    """A robot driving along +x at 1 cm a step, the subject always framed."""
    robot = np.column_stack([np.arange(steps) * 0.01, np.full(steps, y_m), np.zeros((steps, 3))])
    framing = np.tile([1.0, 60.0, 40.0, 5.0], (steps, 1))
    return Track(key=key, label=key, kind="demo", robot=robot, framing=framing)


def test_the_timeline_plays_at_its_speed_steps_and_clamps_what_is_scrubbed():
    timeline = Timeline(frames=91)  # three seconds at 30 frames a second
    assert (timeline.frame, timeline.playing, timeline.duration_s) == (0, False, 3.0)
    assert not timeline.advance(1.0)  # paused: time passing changes nothing
    timeline.play()
    assert timeline.advance(0.5) and timeline.frame == 15
    timeline.set_speed(2.0)
    timeline.advance(0.25)
    assert timeline.frame == 30 and timeline.time_s == 1.0
    timeline.set_speed(0.25)
    timeline.advance(0.1)  # 0.75 of a frame: not yet the next one
    assert timeline.frame == 30
    assert timeline.step(1) == 31 and not timeline.playing  # a step pauses
    assert timeline.step(-100) == 0
    assert timeline.seek(10_000) == 90 and timeline.seek(-5) == 0 and timeline.seek(12.7) == 12
    timeline.set_speed(4.0)
    timeline.play()
    timeline.advance(10.0)
    assert (timeline.frame, timeline.playing) == (90, False)  # stops at the end
    timeline.play()
    assert timeline.frame == 0 and timeline.playing  # Play at the end plays from the start
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError):
            timeline.set_speed(bad)
    with pytest.raises(ValueError):
        timeline.seek(math.inf)


def test_a_path_is_green_where_framed_and_turns_red_as_the_subject_leaves_the_centre():
    # visible, x, y, area: on target, at the framed box's edge, just out, far out, unseen.
    framing = np.array(
        [[1, 60, 40, 5], [1, 72, 40, 5], [1, 60, 50, 5], [1, 108, 40, 5], [0, 0, 0, 0]], dtype=np.float64
    )
    errors = centre_errors(framing)
    assert errors[:4] == pytest.approx([0.0, 1.0, 1.25, 4.0]) and math.isnan(errors[4])
    colours = [tuple(int(c) for c in row) for row in error_colours(errors)]
    assert colours[0] == colours[1] == FRAMED
    assert colours[3] == FAR_OFF and colours[4] == UNSEEN
    assert colours[2] != OFF_CENTRE and colours[2][1] > FAR_OFF[1]  # amber, a little towards red


def test_tracks_are_read_from_infos_and_from_a_runs_series():
    infos = [
        {"robot": {"x": 1.0, "y": -5.0, "yaw": 0.5}, "turret": {"pan": 0.1, "tilt": 0.2},
         "framing": {"x": 61.0, "y": 41.0, "area": 3.0, "visible": True}},
        {"robot": {"x": 1.1, "y": -4.9, "yaw": 0.5}, "subject": {"x": 0.2, "y": 0.0, "yaw": -1.0},
         "framing": {"x": 0.0, "y": 0.0, "area": 0.0, "visible": False}},
        {"outcome": "success"},  # no pose: left out
    ]  # fmt: skip
    track = track_from_infos("demo-1", "demo 1", "demo", infos)
    assert track is not None and track.steps == 2
    assert track.robot[0].tolist() == [1.0, -5.0, 0.5, 0.1, 0.2] and track.robot[1, 3:].tolist() == [0.0, 0.0]
    assert track.framing[:, 0].tolist() == [1.0, 0.0]
    assert track.subject is not None and track.subject[1].tolist() == [0.2, 0.0, -1.0]
    assert track.subject[0].tolist() == [0.0, 0.0, -math.pi / 2]  # home until it says otherwise
    assert track_from_infos("demo-2", "demo 2", "demo", [{"outcome": "success"}]) is None

    series = {"pose_x": [0.0, 0.1], "pose_y": [-6.0, -5.9], "yaw": [1.5, 1.5], "pan": [0, 0], "tilt": [0, 0],
              "x": [60.0, 59.0], "y": [40.0, 41.0], "area": [2.0, 2.1], "visible": [True, True]}  # fmt: skip
    run = track_from_run_series("run-3-real", "run 3 (real)", series)
    assert run is not None and run.steps == 2 and run.subject is None and run.robot[1, 1] == -5.9
    assert track_from_run_series("run-3-sim", "run 3 (sim twin)", {name: [] for name in series}) is None
    assert track_from_run_series("run-3-sim", "run 3 (sim twin)", {}) is None


def wait_for(check, what: str, timeout_s: float = 60.0):
    deadline = time.monotonic() + timeout_s
    while not (result := check()):
        assert time.monotonic() < deadline, f"never happened: {what}"
        time.sleep(0.01)
    return result


def test_one_timeline_moves_every_robot_and_shows_the_chosen_cameras_image(viewer):
    viewer.show_tracks([straight_track("a", 31), straight_track("b", 11, y_m=-4.0)])
    path = viewer._demo_nodes[0]
    assert path.colors.shape == (30, 2, 3) and (path.colors == linear_rgb(np.array(FRAMED))).all()  # green all along
    panel = viewer.playback
    state = viewer.playback_state()
    assert (state.frames, state.frame, state.camera) == (31, 0, "a")
    blank = panel._gui["image"].image.copy()
    wait_for(lambda: not np.array_equal(panel._gui["image"].image, blank), "the camera image of frame 0")

    panel.seek(20)
    a, b = viewer.playback_state().tracks
    assert (a.step, a.x_m) == (20, pytest.approx(0.20)) and (b.step, b.x_m, b.y_m) == (10, pytest.approx(0.10), -4.0)
    assert panel._gui["timeline"].value == 20
    assert np.allclose(panel._robots[0].frustum.position[:2], (0.20 + 0.04, -6.0), atol=0.05)  # the turret, ahead

    panel.set_speed(4.0)
    panel.play()
    wait_for(lambda: not viewer.playback_state().playing, "the playback reached the end")
    assert viewer.playback_state().frame == 30 and viewer.playback_state().tracks[0].x_m == pytest.approx(0.30)
    assert panel._gui["play"].label == "Play"

    panel.choose_camera("b")
    assert viewer.playback_state().camera == "b"
    viewer.show_tracks([])
    assert viewer.playback_state().frames == 0 and not panel._gui["folder"].visible


def test_a_walking_subject_is_moved_with_the_chosen_shot(viewer):
    track = straight_track("walk", 3)
    subject = np.array([[0.0, 0.0, -math.pi / 2], [0.5, 0.0, -math.pi / 2], [1.0, 0.2, 0.0]])
    viewer.show_tracks(
        [Track(key="walk", label="walk", kind="demo", robot=track.robot, framing=track.framing, subject=subject)]
    )
    viewer.playback.seek(2)
    assert np.allclose(viewer._subject.position, (1.0, 0.2, 0.0))
    # Facing +x: a quarter turn from its home pose (facing -y).
    assert np.allclose(viewer._subject.wxyz, (math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)))
    viewer.show_tracks([straight_track("still", 3)])
    assert np.allclose(viewer._subject.position, 0.0)  # back home


def test_a_demo_and_a_policy_from_its_start_play_side_by_side(client, studio, add_demo, viewer):
    from app.core.storage import sha256_of_file
    from tests.robot.agent.conftest import export_policy_folder

    client.app.state.viewer = viewer
    demo = add_demo("base", 0)  # from P1
    policy = studio.policies.create(algo="ppo", task="base")
    folder = export_policy_folder(studio.policies.folder(policy.id), policy_id=policy.id)
    files = {"onnx": folder / "policy.onnx", "contract": folder / "contract.json"}
    studio.policies.update(
        policy.id, artifacts={k: {"file": f.name, "sha256": sha256_of_file(f)} for k, f in files.items()}
    )
    body = {"demo_ids": [demo.id], "rollouts": [{"policy_id": policy.id, "start": demo.start}]}
    answer = client.put("/api/viewer/playback", json=body)
    assert answer.status_code == 200, answer.text
    shown = answer.json()
    assert [t["label"] for t in shown["tracks"]] == [f"demo {demo.id}", f"policy {policy.id} (ppo) from P1"]
    assert shown["demo_ids"] == [demo.id] and shown["rollouts"][0]["start"] == "P1"
    assert len(viewer._demo_nodes) == 2 * 3  # a path, its arrows and its label each

    state = client.get("/api/viewer/playback").json()
    assert state["frame"] == 0 and state["frames"] == max(t["steps"] for t in shown["tracks"])
    take = studio.library.load(demo)
    assert state["tracks"][0]["x"] == pytest.approx(take.infos[0]["robot"]["x"])
    viewer.playback.seek(state["frames"] - 1)
    moved = client.get("/api/viewer/playback").json()["tracks"][0]
    assert moved["x"] == pytest.approx(take.infos[-1]["robot"]["x"]) and moved["step"] == len(take.infos) - 1
    assert client.get("/api/viewer").json()["tracks"] == shown["tracks"]


def test_playing_a_robot_run_shows_the_robot_and_its_sim_twin(client, viewer):
    from tests.app.test_robots_api import register

    client.app.state.viewer = viewer
    robot_id, _ = register(client)
    runs = client.app.state.robots.runs
    run = runs.create(robot_id, policy_id=1, start="P3", seed=0)
    sample = {"t": [0.0, 0.033], "x": [60.0, 61.0], "y": [40.0, 40.0], "area": [2.0, 2.2], "visible": [True, True],
              "pose_x": [0.0, 0.0], "pose_y": [-7.0, -6.98], "yaw": [1.57, 1.57], "pan": [0.0, 0.0],
              "tilt": [0.0, 0.0], "reward": [0.0, 0.1]}  # fmt: skip
    runs.write_series(run.id, {"format": 1, "run_id": run.id, "real": sample, "sim": sample, "sim_outcome": None})
    answer = client.put("/api/viewer/playback", json={"run_ids": [run.id]})
    assert answer.status_code == 200, answer.text
    assert [t["label"] for t in answer.json()["tracks"]] == [f"run {run.id} (real)", f"run {run.id} (sim twin)"]

    empty = runs.create(robot_id, policy_id=1, start="P3", seed=1)
    refused = client.put("/api/viewer/playback", json={"run_ids": [empty.id]})
    assert refused.status_code == 409 and "no recorded steps" in refused.json()["detail"]


def test_playback_requests_are_checked_before_anything_is_shown(client, studio, add_demo, viewer):
    client.app.state.viewer = viewer
    demo = add_demo("base", 0)
    assert client.put("/api/viewer/playback", json={"demo_ids": [demo.id]}).status_code == 200
    for body, code in (
        ({}, 422),  # nothing to play
        ({"demo_ids": [999]}, 404),
        ({"run_ids": [999]}, 404),
        ({"rollouts": [{"policy_id": 999, "start": "P1"}]}, 404),
        ({"demo_ids": [demo.id], "extra": 1}, 422),
        ({"demo_ids": list(range(1, 12))}, 422),  # more than the view plays at once
    ):
        answer = client.put("/api/viewer/playback", json=body)
        assert answer.status_code == code, (body, answer.text)
    assert [t["label"] for t in client.get("/api/viewer").json()["tracks"]] == [f"demo {demo.id}"]  # unchanged
    client.app.state.viewer = None
    assert client.put("/api/viewer/playback", json={"demo_ids": [demo.id]}).status_code == 409
    assert client.get("/api/viewer/playback").status_code == 409
