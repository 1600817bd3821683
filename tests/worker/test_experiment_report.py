"""The paper experiment's report from collected results, without training: what
`dolly experiment report` rewrites from a finished run's JSON."""

from __future__ import annotations

from app.jobs.experiment import ExperimentConfig
from worker.experiment_report import rewrite_report, write_report


def _overall(returns: list[float], framed: float) -> dict:
    return {
        "episode_returns": returns,
        "mean_return": sum(returns) / len(returns),
        "success_rate": 1.0,
        "framed_rate": framed,
        "mean_final_area_error": 0.1,
        "mean_final_x_error": 0.2,
        "mean_final_y_error": 0.3,
    }


def test_the_report_is_written_again_from_its_json(tmp_path):
    config = ExperimentConfig(seeds=1, demos_per_level=2, algos=("ppo",), diversity=(), eval_episodes=2)
    run = {"seed": 0, "job_id": 1, "config": {}, "policy_id": 1, "curve": [(0, 1.0), (100, 3.0)]}
    results = {
        "runs": {
            "ppo": {
                "algo": "ppo",
                "diversity": None,
                "seeds": [{**run, "metrics": {"overall": _overall([2.0, 4.0], 0.5)}}],
            }
        },
        "failed": [],
        "expert": {"overall": _overall([5.0, 5.0], 1.0)},
    }
    first = write_report(tmp_path / "first", config, results, "dolly experiment paper", 60.0)
    text = first.read_text()
    assert "| PPO (handcrafted reward) | 3.00 +- 1.00 | 50% |" in text
    assert (tmp_path / "first" / "learning_curves_base.png").stat().st_size > 0

    again = rewrite_report(tmp_path / "first" / "results_base.json", tmp_path / "again")
    assert again.read_text() == text
