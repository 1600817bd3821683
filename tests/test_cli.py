"""The `dolly` command, run as a user runs it: the installed console script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image

DOLLY = shutil.which("dolly", path=str(Path(sys.executable).parent)) or "dolly"


def dolly(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([DOLLY, *args], capture_output=True, text=True, timeout=timeout, check=False)


def test_sim_json_reports_the_papers_metrics():
    result = dolly("sim", "--task", "base", "--start", "P3", "--episodes", "3", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    for key in (
        "success_rate",
        "mean_return",
        "mean_final_area_error",
        "mean_final_x_error",
        "mean_final_y_error",
        "mean_length",
    ):
        assert isinstance(summary[key], float), key
    assert summary["episodes"] == 3
    assert summary["success_rate"] == 1.0
    assert summary["mean_final_area_error"] < 0.5


def test_sim_table_and_video(tmp_path):
    video = tmp_path / "shot.gif"
    result = dolly("sim", "--task", "full", "--start", "moderate", "--episodes", "2", "--video", str(video))
    assert result.returncode == 0, result.stderr
    assert "success" in result.stdout and "area err" in result.stdout
    assert str(video) in result.stdout
    with Image.open(video) as gif:
        assert gif.size == (360, 240)
        assert gif.n_frames > 100  # two whole shots, a frame per control step


def test_sim_refuses_bad_arguments():
    assert dolly("sim", "--episodes", "0").returncode == 2
    result = dolly("sim", "--start", "P7")
    assert result.returncode == 2 and "invalid choice" in result.stderr
    result = dolly("sim", "--episodes", "1", "--video", "shot.webm")
    assert result.returncode != 0 and ".mp4" in result.stderr


@pytest.mark.parametrize("dynamics, sensor", [("bullet", "detector")])
def test_sim_runs_with_other_dynamics_and_sensors(dynamics, sensor):
    result = dolly(
        "sim", "--start", "P1", "--episodes", "1", "--dynamics", dynamics, "--sensor", sensor, "--json"
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["dynamics"] == dynamics and summary["sensor"] == sensor
    assert summary["success_rate"] == 1.0


def test_bench_env_prints_every_figure_next_to_pendulum():
    result = dolly("bench", "env", "--seconds", "0.2")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    pairs = {(row["dynamics"], row["sensor"]) for row in report["env_steps"]}
    assert pairs == {
        (d, s) for d in ("kinematic", "bullet") for s in ("analytic", "segmentation", "detector")
    }
    for row in report["env_steps"] + report["render"]:
        assert row["pendulum_steps_per_s"] > 0
    assert {(row["width"], row["height"]) for row in report["render"]} == {(120, 80), (320, 240)}


def test_tune_reward_reports_its_choice():
    result = dolly("tune-reward", "--episodes", "2", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert set(report["chosen"]) == {"area", "centre", "steer", "cam", "success", "failure"}
    assert (
        report["returns_with_chosen"]["base"]["expert"]["mean"]
        > report["returns_with_chosen"]["base"]["random"]["mean"]
    )
