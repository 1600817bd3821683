"""Shots in the studio: recording one through a teleop session, refusing a shot the
session cannot drive, and finding, exporting and importing demos by shot."""

from __future__ import annotations

import json

import pytest

from app.library.exports import export_imitation, export_lerobot, task_description
from app.library.imports import UploadError, read_imitation_dataset
from app.models import Demo, ShotName
from app.teleop import protocol as p
from app.teleop.session import SessionError, TeleopSession
from app.teleop.view import PROGRESS_SHOTS
from robot.shots import SHOT_NAMES
from tests.app.test_teleop import FORWARD, FakeClock, drive, next_of, read_until


@pytest.fixture
def session(studio):
    clock = FakeClock()
    session = TeleopSession(studio.library, clock=clock, seed=0)
    session.clock_ = clock
    yield session
    session.close()


def test_the_api_s_shots_are_the_robot_s():
    assert tuple(shot.value for shot in ShotName) == SHOT_NAMES
    assert sorted(PROGRESS_SHOTS) == ["arc", "follow", "truck_left", "truck_right"]  # the dolly shots end on size


def test_a_truck_right_take_is_recorded_as_a_truck_right(session, studio):
    session.handle(p.TaskMessage(task="full", shot="truck_right"))
    assert session.hello().shot == "truck_right" and session.env.config.targets.area_pct == 5.0
    session.handle(p.RecordMessage(operator="ana"))
    first = drive(session, 1, axes=FORWARD)
    later = drive(session, 40, axes=FORWARD)  # along the truck's line, at the start's heading
    assert later.shot == "truck_right" and later.targets.area == 5.0
    assert 0.0 <= first.progress < later.progress <= 1.0
    session.handle(p.StopMessage())
    (saved,) = session.handle(p.SaveMessage(tags=["truck"]))
    demo = studio.library.get(saved.demo_id)
    assert (demo.shot, demo.task, demo.length) == ("truck_right", "full", 41)
    assert studio.library.load(demo).meta["shot"] == "truck_right"
    # Framed against the truck's targets (5%), not the dolly-in's 10%.
    assert demo.final_area_error == pytest.approx(abs(studio.library.load(demo).infos[-1]["framing"]["area"] - 5.0))


def test_a_dolly_in_says_no_progress_its_size_says_it(session):
    telemetry = drive(session, 2)
    assert (telemetry.shot, telemetry.progress, telemetry.targets.area) == ("dolly_in", None, 10.0)


@pytest.mark.parametrize(
    "message, complaint",
    [
        (p.ShotMessage(shot="zoom"), "unknown shot 'zoom'"),
        (p.ShotMessage(shot="truck_right"), "Truck right needs Full control, not Base"),
        (p.TaskMessage(task="base", shot="arc"), "Arc needs Full control, not Base"),
    ],
)
def test_a_shot_the_session_cannot_drive_is_refused_and_changes_nothing(session, message, complaint):
    env = session.env
    with pytest.raises(SessionError, match=complaint):
        session.handle(message)
    assert (session.task, session.shot, session.env) == ("base", "dolly_in", env)


def test_base_control_is_refused_while_the_shot_needs_full(session):
    session.handle(p.TaskMessage(task="full"))
    session.handle(p.ShotMessage(shot="arc"))
    with pytest.raises(SessionError, match="Arc needs Full control"):
        session.handle(p.TaskMessage(task="base"))
    assert (session.task, session.shot) == ("full", "arc")
    session.handle(p.TaskMessage(task="base", shot="follow"))  # both at once: allowed
    assert (session.task, session.shot, session.env.shot_name) == ("base", "follow", "follow")


def test_the_shot_cannot_change_during_a_take(session):
    session.handle(p.RecordMessage())
    with pytest.raises(SessionError, match="cannot change the shot while a take is recording"):
        session.handle(p.ShotMessage(shot="dolly_out"))
    assert session.shot == "dolly_in"


def test_websocket_a_bad_shot_is_answered_with_an_error_about_shot(client):
    with client.websocket_connect("/ws/teleop") as ws:
        assert ws.receive_json()["shot"] == "dolly_in"
        ws.send_text(json.dumps({"type": "shot", "shot": "truck_left"}))
        error = next_of(ws, "error")
        assert error["about"] == "shot" and "Truck left needs Full control" in error["message"]
        ws.send_text(json.dumps({"type": "task", "task": "full", "shot": "truck_left"}))
        seen, _ = read_until(ws, lambda body: body["type"] == "telemetry" and body["shot"] == "truck_left")
        assert seen[-1]["task"] == "full" and seen[-1]["progress"] == pytest.approx(0.0, abs=0.05)


def test_the_library_filters_by_shot_and_refuses_an_unknown_one(client, add_demo):
    trucks = [add_demo("full", i, shot="truck_right").id for i in range(2)]
    add_demo("full", 2)
    add_demo("base", 3, shot="follow")
    answer = client.get("/api/demos", params={"shot": "truck_right"}).json()
    assert sorted(d["id"] for d in answer["items"]) == trucks and answer["total"] == 2
    assert {d["shot"] for d in client.get("/api/demos").json()["items"]} == {"truck_right", "dolly_in", "follow"}
    refused = client.get("/api/demos", params={"shot": "zoom"})
    assert refused.status_code == 422 and refused.json()["detail"][0]["loc"] == ["query", "shot"]


def test_a_dataset_says_which_shots_it_holds(client, add_demo):
    ids = [add_demo("full", 0, shot="arc").id, add_demo("full", 1).id]
    dataset = client.post("/api/datasets", json={"name": "mixed", "demo_ids": ids}).json()
    assert client.get(f"/api/datasets/{dataset['id']}").json()["shots"] == ["dolly_in", "arc"]
    made = client.post("/api/datasets", json={"name": "arcs", "filter": {"shot": "arc"}}).json()
    assert made["shots"] == ["arc"] and made["demo_count"] == 1


def test_a_truck_s_shot_survives_an_export_and_an_import(studio, add_demo, tmp_path):
    truck, dolly = add_demo("full", 0, shot="truck_left"), add_demo("full", 1)
    items = [(studio.library.get(d.id), studio.library.load(d)) for d in (truck, dolly)]
    _, back = read_imitation_dataset(export_imitation(items, tmp_path / "imitation"), None)
    assert [d.meta["shot"] for d in back] == ["truck_left", "dolly_in"]
    out = export_lerobot(items, tmp_path / "lerobot")
    tasks = json.loads((out / "meta/info.json").read_text())["total_tasks"]
    assert tasks == 2 and task_description("full", "truck_left") == "truck left, full control"


def test_an_import_naming_a_shot_its_task_cannot_drive_is_refused(studio, add_demo, tmp_path):
    demo = add_demo("base", 0)
    item = (Demo(id=demo.id, task="base", shot="arc", start=demo.start), studio.library.load(demo))
    folder = export_imitation([item], tmp_path / "imitation")
    with pytest.raises(UploadError, match="trajectory 0: the arc shot needs full control"):
        read_imitation_dataset(folder, None)
    with pytest.raises(ValueError, match="needs full control"):
        add_demo("base", 0, shot="truck_left")


def test_a_truck_is_not_judged_against_dolly_ins(client, add_demo):
    add_demo("full", 0)
    truck = add_demo("full", 1, shot="truck_right")
    peers = client.get(f"/api/demos/{truck.id}").json()["outlier_peers"]
    assert (peers["shot"], peers["count"]) == ("truck_right", 1)
