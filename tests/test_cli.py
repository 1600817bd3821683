"""The `dolly` command, run as a user runs it: the installed console script.

One smoke run per entry point. The benches run on the smallest budget that still
exercises every figure they print (`--min-calls`, `--demos`, `--eval-episodes`, seconds or
minutes): their figures here prove the code path, not a speed; the measured figures come
from full-size runs in docs/benchmarks.md.
"""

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


def test_shots_scores_every_shot_and_draws_them(tmp_path):
    figure = tmp_path / "shots.png"
    result = dolly("shots", "--episodes", "2", "--json", "--figure", str(figure))
    assert result.returncode == 0, result.stderr
    rows = json.loads(result.stdout.splitlines()[0])
    shots = {(row["shot"], row["task"]) for row in rows}
    assert shots >= {("truck_right", "full"), ("follow", "base"), ("arc", "full")}
    assert all(row["success_rate"] == 1.0 for row in rows)
    with Image.open(figure) as image:
        assert image.size[0] > 1000  # six panels


def test_sim_takes_a_shot_and_refuses_one_its_control_cannot_do():
    result = dolly("sim", "--task", "full", "--shot", "dolly_out", "--episodes", "2", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["shot"] == "dolly_out" and summary["success_rate"] == 1.0
    refused = dolly("sim", "--task", "base", "--shot", "arc")
    assert refused.returncode != 0 and "needs full control" in refused.stderr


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
    assert summary["framed_rate"] == 1.0  # the expert ends its shots centred
    assert 0.0 <= summary["mean_final_second_framing_error"] < 5.0
    assert summary["mean_final_area_error"] < 0.5


def test_sim_table_and_video(tmp_path):
    video = tmp_path / "shot.gif"
    result = dolly("sim", "--task", "full", "--start", "moderate", "--episodes", "1", "--video", str(video))
    assert result.returncode == 0, result.stderr
    assert "success" in result.stdout and "area err" in result.stdout
    assert str(video) in result.stdout
    with Image.open(video) as gif:
        assert gif.size == (360, 240)
        assert gif.n_frames > 100  # a whole shot (about 400 steps), a frame per control step


def test_sim_refuses_bad_arguments():
    assert dolly("sim", "--episodes", "0").returncode == 2
    result = dolly("sim", "--start", "P7")
    assert result.returncode == 2 and "invalid choice" in result.stderr
    result = dolly("sim", "--episodes", "1", "--video", "shot.webm")
    assert result.returncode != 0 and ".mp4" in result.stderr


@pytest.mark.parametrize("dynamics, sensor", [("bullet", "detector")])
def test_sim_runs_with_other_dynamics_and_sensors(dynamics, sensor):
    result = dolly("sim", "--start", "P1", "--episodes", "1", "--dynamics", dynamics, "--sensor", sensor, "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["dynamics"] == dynamics and summary["sensor"] == sensor
    assert summary["success_rate"] == 1.0


def test_bench_env_prints_every_figure_next_to_pendulum():
    result = dolly("bench", "env", "--seconds", "0.01", "--min-calls", "5")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    pairs = {(row["dynamics"], row["sensor"]) for row in report["env_steps"]}
    assert pairs == {(d, s) for d in ("kinematic", "bullet") for s in ("analytic", "segmentation", "detector")}
    for row in report["env_steps"] + report["render"]:
        assert row["pendulum_steps_per_s"] > 0
    assert {(row["width"], row["height"]) for row in report["render"]} == {(120, 80), (320, 240)}
    assert [row["envs"] for row in report["batched"]] == [8, 64, 256]
    assert all(row["steps_per_s"] > 0 and row["single_env_steps_per_s"] > 0 for row in report["batched"])


def test_bench_realtime_counts_the_runs_the_watchdog_stopped_and_where_the_period_went():
    result = dolly("bench", "realtime", "--runs", "2", "--load", "1", "--max-seconds", "0.5", "--nice", "0,5")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["runs"] == 2 and report["load_processes"] == 1 and report["control_hz"] == 30
    # One set of runs per priority, each at the priority asked for (5: no privilege needed).
    assert [level["nice"] for level in report["levels"]] == [0, 5]
    for level in report["levels"]:
        assert level["not_set"] is None and level["deadline_ms"] == 100.0
        assert sum(level["outcomes"].values()) == 2 and level["steps"] > 0
        assert 0 <= level["watchdog_stops"] <= 2 and len(level["stopped_at_steps"]) == level["watchdog_stops"]
        assert 0 < level["observation_ms"]["p50"] <= level["observation_ms"]["max"]
        assert level["sent_kib_per_step"] > 0  # telemetry and frames, serialised as the agent sends them
    assert dolly("bench", "realtime", "--nice", "-30").returncode == 2  # refused before any run


def test_tune_reward_reports_its_choice():
    result = dolly("tune-reward", "--episodes", "2", "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert set(report["chosen"]) == {"area", "centre", "steer", "cam", "success", "failure"}
    assert (
        report["returns_with_chosen"]["base"]["expert"]["mean"]
        > report["returns_with_chosen"]["base"]["random"]["mean"]
    )


def test_demos_seed_list_export_import_round_trip(tmp_path, monkeypatch):
    from app.core.config import Settings
    from app.library.datasets import DatasetCreate
    from app.library.filters import DemoFilter
    from app.studio import Studio

    data = tmp_path / "data"
    monkeypatch.setenv("DOLLY_DATA_DIR", str(data))
    seeded = dolly("demos", "seed", "--task", "full", "--count", "3", "--diversity", "moderate")
    assert seeded.returncode == 0, seeded.stderr
    assert "saved 3 demos" in seeded.stdout
    listed = json.loads(dolly("demos", "list", "--json").stdout)
    assert listed["total"] == 3
    assert [item["start"] for item in sorted(listed["items"], key=lambda i: i["id"])] == ["P1", "P3", "P5"]
    assert all(set(item["tags"]) == {"synthetic", "diversity-moderate"} for item in listed["items"])
    assert "3 of 3 demos" in dolly("demos", "list").stdout

    studio = Studio(Settings(data_dir=data))
    _, version = studio.datasets.create(DatasetCreate(name="seeded", filter=DemoFilter(tag=["synthetic"])))
    studio.close()
    out = tmp_path / "exported"
    exported = dolly("demos", "export", str(version.id), "--format", "imitation", "--out", str(out))
    assert exported.returncode == 0, exported.stderr
    assert (out / "dataset_info.json").exists()
    lerobot = dolly("demos", "export", str(version.id), "--format", "lerobot", "--out", str(tmp_path / "lr"))
    assert lerobot.returncode == 0 and (tmp_path / "lr" / "meta" / "info.json").exists()
    assert dolly("demos", "export", "999", "--out", str(tmp_path / "none")).returncode == 2

    imported = dolly("demos", "import", str(out), "--tag", "round-trip")
    assert imported.returncode == 0, imported.stderr
    assert "imported 3 full demos" in imported.stdout
    listed = json.loads(dolly("demos", "list", "--tag", "round-trip", "--json").stdout)
    assert listed["total"] == 3 and all(item["source"] == "imported" for item in listed["items"])


def test_demos_seed_records_the_shot_asked_for(tmp_path, monkeypatch):
    monkeypatch.setenv("DOLLY_DATA_DIR", str(tmp_path / "data"))
    seeded = dolly("demos", "seed", "--task", "full", "--shot", "truck_right", "--count", "1", "--diversity", "low")
    assert seeded.returncode == 0 and "recording 1 full truck_right demos" in seeded.stdout, seeded.stderr
    listed = json.loads(dolly("demos", "list", "--shot", "truck_right", "--json").stdout)
    assert listed["total"] == 1 and listed["items"][0]["shot"] == "truck_right" and listed["items"][0]["success"]
    refused = dolly("demos", "seed", "--task", "base", "--shot", "arc", "--count", "1")
    assert refused.returncode != 0 and "needs full control" in refused.stderr


def test_bench_teleop_reports_fps_latency_and_takeovers_next_to_the_socket_round_trip():
    result = dolly("bench", "teleop", "--seconds", "2", "--takeovers", "2")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["frames"] > 20 and report["fps"] > 0
    assert report["latency_ms"]["samples"] > 20 and report["baseline_round_trip_ms"]["samples"] >= 1
    takeover = report["takeover"]  # a fresh policy's rollouts, taken over twice with the dead-man
    assert takeover["presses"] == 2 and takeover["latency_ms"]["p50"] > 0
    assert takeover["goal_ms"] == pytest.approx(
        takeover["control_step_ms"] + takeover["round_trip_ms"]["p50"], abs=0.01
    )
    assert "takeover_p95_ms" in report["goals_met"]


@pytest.mark.slow
def test_bench_train_reports_each_learner_next_to_pendulum_and_the_evaluation_time():
    # 2048 steps: one PPO update (the rollout); 2 demos per task: GAIL's demo batch (512) fits.
    result = dolly("bench", "train", "--steps", "2048", "--n-envs", "16", "--no-eval-baseline", "--demos", "2")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert [(row["n_envs"], row["n_steps"]) for row in report["rows"]] == [(16, 128)]
    assert report["demos_per_task"] == 2
    for row in report["rows"]:
        for name in ("pendulum_ppo_fps", "ppo_base_fps", "gail_base_fps", "gail_full_fps"):
            assert row[name] > 0, name
        assert row["ppo_vs_pendulum_ppo"] == pytest.approx(row["ppo_base_fps"] / row["pendulum_ppo_fps"], abs=1e-3)
    assert report["evaluation"]["eval_100_episodes_s"] > 0
    assert set(report["goals_met"]) == {
        "ppo_vs_pendulum_ppo",
        "gail_vs_pendulum_ppo",
        "gail_1m_steps_minutes",
        "eval_100_episodes_s",
    }


def test_bench_td3_trains_each_update_ratio_for_the_same_time():
    result = dolly("bench", "td3", "--minutes", "0.01", "--ratios", "1,0.25", "--eval-episodes", "5")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert [row["updates_per_env_step"] for row in report["rows"]] == [1.0, 0.25]
    assert report["eval_episodes"] == 5
    assert all(row["env_steps"] > 0 and 0.0 <= row["success_rate"] <= 1.0 for row in report["rows"])
    assert report["best_updates_per_env_step"] in (1.0, 0.25)
    refused = dolly("bench", "td3", "--ratios", "1,nan")
    assert refused.returncode == 2 and "positive and finite" in refused.stderr


def test_experiment_robustness_refuses_policy_ids_that_are_not_numbers(tmp_path):
    result = dolly("experiment", "robustness", "--data", str(tmp_path), "--policies", "4,five", "--out", "x.md")
    assert result.returncode == 2
    assert "--policies takes ids" in result.stderr
    assert not (tmp_path / "studio.db").exists()  # nothing was opened or made


def test_the_command_has_every_part_s_commands():
    """`dolly` is assembled from the robot's, the worker's and the studio's own commands."""
    import argparse

    from dolly.cli import build_parser

    def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        return dict(action.choices)

    commands = subcommands(build_parser())
    robot = {"sim", "shots", "tune-reward", "agent"}
    worker = {"train", "worker"}
    studio = {"serve", "up", "demos", "openapi", "users", "tokens", "login-link"}
    assert set(commands) == robot | worker | studio | {"bench", "experiment"}
    assert set(subcommands(commands["bench"])) == {"env", "library", "teleop", "train", "td3", "agent", "realtime"}
    assert set(subcommands(commands["experiment"])) == {"paper", "robustness", "report", "sim2real", "takeover"}
