"""The recorder: step-by-step takes, periodic flushes, and nothing lost when a process dies."""

from __future__ import annotations

import signal
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from app.library import demo_files
from app.library.recorder import Recorder, RecorderError
from app.models import DemoStatus
from app.studio import Studio
from robot.envs.dolly_in import DollyInEnv
from robot.expert import ScriptedExpert
from tests.loopback import LoopbackClient

pytestmark = pytest.mark.both_databases  # SQLite and PostgreSQL


def drive(recorder: Recorder, task: str = "base", seed: int = 0, steps: int | None = None):
    """Feed the recorder an expert take; returns what was fed."""
    env = DollyInEnv(task=task, start="P2")
    expert = ScriptedExpert(task, "steady", seed=seed)
    obs, _ = env.reset(seed=seed)
    fed = {"obs": [obs], "acts": [], "rews": [], "infos": []}
    recorder.begin(obs)
    while steps is None or len(fed["acts"]) < steps:
        action = expert.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        recorder.add_step(action, obs, reward, info, terminal=terminated, operator_input=[action[0], action[1], 1.0])
        for key, value in (("obs", obs), ("acts", action), ("rews", reward), ("infos", info)):
            fed[key].append(value)
        if terminated or truncated:
            break
    env.close()
    return fed


def test_a_recorded_take_is_saved_exactly_with_its_quality(studio):
    recorder = Recorder(studio.library, "base", start="P2", operator="ana", input_fields=("lx", "ly", "rb"))
    fed = drive(recorder)
    demo = recorder.save(tags=["first"], rating=4, notes="nice")
    assert (demo.status, demo.rating, demo.notes, [t.name for t in demo.tags]) == (
        "saved",
        4,
        "nice",
        ["first"],
    )
    take = studio.library.load(demo)
    np.testing.assert_array_equal(take.obs, np.array(fed["obs"], dtype=np.float32))
    np.testing.assert_array_equal(take.acts, np.array(fed["acts"], dtype=np.float32))
    np.testing.assert_array_equal(take.rews, np.array(fed["rews"]))
    assert take.infos == fed["infos"] and take.terminal
    assert take.operator_input.shape == (len(fed["acts"]), 3)
    assert take.meta["operator_input_fields"] == ["lx", "ly", "rb"]
    assert np.all(np.diff(take.timestamps) >= 0)
    # Quality metrics, computed on save.
    assert demo.length == len(fed["acts"]) and demo.success
    assert demo.final_area_error < 0.5 and demo.final_x_error < 10
    assert 3.0 < demo.path_length_m < 7.0  # from 7 m out to about 3 m from the subject
    assert set(demo.jerk_per_action) == {"throttle", "steering"} and demo.jerk > 0
    assert demo.sha256 == demo_files.sha256_of(studio.library.file_of(demo).read_bytes())


def test_recording_in_progress_is_flushed_every_second(studio):
    recorder = Recorder(studio.library, "full", flush_steps=30, input_fields=("lx", "ly", "rb"))
    drive(recorder, task="full", steps=75)
    demo = studio.library.get(recorder.demo_id)
    assert demo.status == DemoStatus.recording and demo.length == 60  # flushed at 30 and 60
    partial = demo_files.load(studio.library.file_of(demo))
    assert len(partial) == 60 and not partial.terminal
    recorder.discard()
    assert not studio.library.file_of(demo).exists()
    with pytest.raises(Exception, match="no demo"):
        studio.library.get(demo.id)


def test_recorder_refuses_steps_out_of_order(studio):
    recorder = Recorder(studio.library, "base")
    with pytest.raises(RecorderError, match="begin"):
        recorder.add_step(np.zeros(2), np.zeros(8), 0.0, {})
    recorder.begin(np.zeros(8))
    with pytest.raises(RecorderError, match="at least one step"):
        recorder.save()
    with pytest.raises(ValueError, match="finite"):
        recorder.add_step(np.array([np.nan, 0.0]), np.zeros(8), 0.0, {})
    with pytest.raises(ValueError, match="2 values"):
        recorder.add_step(np.zeros(4), np.zeros(8), 0.0, {})
    with pytest.raises(ValueError, match="operator input"):
        recorder.add_step(np.zeros(2), np.zeros(8), 0.0, {}, operator_input=[1.0])
    assert recorder.length == 0  # nothing bad got in
    recorder.discard()
    with pytest.raises(RecorderError):
        recorder.save()


RECORD_THEN_HANG = textwrap.dedent(
    """
    import sys, time
    from app.core.config import Settings
    from app.library.recorder import Recorder
    from app.studio import Studio
    from robot.envs.dolly_in import DollyInEnv
    from robot.expert import ScriptedExpert

    studio = Studio(Settings(data_dir=sys.argv[1], database_url=sys.argv[2] or None))
    recorder = Recorder(studio.library, "base", start="P1", operator="ana", flush_steps=30)
    env = DollyInEnv(task="base", start="P1")
    expert = ScriptedExpert("base", "steady", seed=0)
    obs, _ = env.reset(seed=0)
    recorder.begin(obs)
    for step in range(1, 1000):
        action = expert.act(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        recorder.add_step(action, obs, reward, info, terminal=terminated)
        if step == 100:
            print(recorder.demo_id, flush=True)  # 90 steps are on disk now
            time.sleep(60)  # mid-take: the operator is still driving
    """
)


def kill_mid_take(settings) -> int:
    """Run a recording in a subprocess and SIGKILL it mid-demo; returns the demo's id."""
    process = subprocess.Popen(
        [sys.executable, "-c", RECORD_THEN_HANG, str(settings.data_dir), settings.database_url],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = process.stdout.readline()
        assert line.strip().isdigit(), f"recording subprocess failed: {line!r}"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL
    return int(line)


def test_a_recording_killed_mid_demo_is_recoverable(settings):
    demo_id = kill_mid_take(settings)
    if settings.database_url.startswith("sqlite"):
        db_file = settings.data_dir / "studio.db"
        assert sqlite3.connect(db_file).execute("PRAGMA integrity_check").fetchone() == ("ok",)
    studio = Studio(settings)  # starting up finds the orphaned recording
    try:
        assert studio.recovered == [demo_id]
        demo = studio.library.get(demo_id)
        assert demo.status == DemoStatus.incomplete and demo.length == 90
        kept = studio.library.keep_incomplete(demo_id)
        assert kept.status == DemoStatus.saved and kept.length == 90
        assert "interrupted" in [t.name for t in kept.tags]
        take = studio.library.load(kept)
        assert len(take) == 90 and take.obs.shape == (91, 8) and not take.terminal
    finally:
        studio.close()


def test_an_interrupted_recording_can_be_discarded_through_the_api(settings):

    from app.api.main import create_app

    demo_id = kill_mid_take(settings)
    with LoopbackClient(create_app(settings)) as client:
        listed = client.get("/api/demos?status=incomplete").json()
        assert [item["id"] for item in listed["items"]] == [demo_id]
        assert client.delete(f"/api/demos/{demo_id}").status_code == 200  # to the trash, as any demo
        assert client.post(f"/api/demos/{demo_id}/discard").status_code == 204
        assert client.get(f"/api/demos/{demo_id}").status_code == 404
    assert not list(settings.demos_dir.glob(f"demo-{demo_id:06d}*"))


def test_a_live_recording_is_not_taken_for_an_interrupted_one(studio):
    recorder = Recorder(studio.library, "base", input_fields=("lx", "ly", "rb"))
    drive(recorder, steps=40)
    assert studio.library.recover_interrupted() == []  # its process (this one) is alive

    recorder.discard()
