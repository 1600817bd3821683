"""The paper experiment's report, from its collected results (`worker.experiments.collect`):
Table I, the per-seed table, the learning curves and their figure, written as
`results_<name>.md`, `learning_curves_<name>.png` and `results_<name>.json`.

`rewrite_report` makes the same report again from a finished experiment's JSON
(`dolly experiment report`), so a table's new column reaches old runs without training.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from app.jobs.experiment import ExperimentConfig
from robot.shots import SHOT_TITLES


def table_rows(results: dict[str, Any], demos: int = 25) -> list[dict[str, Any]]:
    """Table I: every evaluation episode of every seed, pooled (the paper's mean +- std);
    `demos` per diversity level, as the learners had them."""
    rows = []
    labels = [
        (f"GAIL ({demos} demos, high diversity)", "gail-high"),
        ("PPO (handcrafted reward)", "ppo"),
        (f"BC ({demos} demos)", "bc"),
        ("TD3 (handcrafted reward)", "td3"),
    ]
    for name, label in labels:
        seeds = results["runs"].get(label, {}).get("seeds", [])
        if not seeds:
            continue
        rows.append(_row(name, [s["metrics"]["overall"] for s in seeds], len(seeds)))
    if results.get("expert"):
        rows.append(_row("Expert (scripted, steady operator)", [results["expert"]["overall"]], 1))
    return rows


def _row(name: str, overalls: list[dict[str, Any]], seeds: int) -> dict[str, Any]:
    returns = [r for o in overalls for r in o["episode_returns"]]
    row = {
        "method": name,
        "seeds": seeds,
        "episodes": len(returns),
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
        "success_rate": float(np.mean([o["success_rate"] for o in overalls])),
        # Evaluations stored before the framed metric (docs/task.md) have none.
        "framed_rate": (
            float(np.mean([o["framed_rate"] for o in overalls])) if all("framed_rate" in o for o in overalls) else None
        ),
    }
    for metric in ("area", "x", "y"):
        row[f"{metric}_error"] = float(np.mean([o[f"mean_final_{metric}_error"] for o in overalls]))
    return row


def curves(results: dict[str, Any], grid_points: int = 60) -> dict[str, dict[str, list[float]]]:
    """Mean and std over seeds of each label's learning curve, on a common step grid."""
    out: dict[str, dict[str, list[float]]] = {}
    for label, entry in results["runs"].items():
        seeds = [s["curve"] for s in entry["seeds"] if len(s["curve"]) >= 2]
        if not seeds or entry["algo"] == "bc":
            continue  # BC trains offline: its curve is over epochs, not env steps
        end = min(c[-1][0] for c in seeds)
        grid = np.linspace(min(c[0][0] for c in seeds), end, grid_points)
        values = np.array([np.interp(grid, [t for t, _ in c], [r for _, r in c]) for c in seeds])
        out[label] = {"steps": grid.tolist(), "mean": values.mean(axis=0).tolist(), "std": values.std(axis=0).tolist()}
    return out


def plot_curves(
    task: str,
    curve_data: dict[str, dict[str, list[float]]],
    expert: dict[str, Any] | None,
    path: Path,
    shot: str = "dolly_in",
) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 4.2), dpi=120)
    styles = {
        "gail-low": ("#9ecae1", "GAIL, low diversity (P3)"),
        "gail-moderate": ("#4292c6", "GAIL, moderate (P1, P3, P5)"),
        "gail-high": ("#08306b", "GAIL, high (P1..P5)"),
        "ppo": ("#d94801", "PPO (handcrafted reward)"),
        "td3": ("#238b45", "TD3 (handcrafted reward)"),
    }
    for label, (colour, name) in styles.items():
        if label not in curve_data:
            continue
        data = curve_data[label]
        steps, mean, std = np.array(data["steps"]), np.array(data["mean"]), np.array(data["std"])
        axis.plot(steps, mean, color=colour, label=name, linewidth=1.6)
        axis.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.18, linewidth=0)
    if expert:
        returns = expert["overall"]["episode_returns"]
        axis.axhline(
            float(np.mean(returns)), color="black", linestyle="--", linewidth=1.2, label="expert (mean, range)"
        )
        axis.axhspan(min(returns), max(returns), color="grey", alpha=0.12)
    axis.set_xlabel("environment steps")
    axis.set_ylabel("mean episodic return (handcrafted reward)")
    axis.set_title(f"{SHOT_TITLES[shot]}, {task} control: learning curves (+-1 std over seeds)")
    axis.legend(fontsize=7, loc="lower right")
    axis.grid(alpha=0.3)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    plt.close(figure)
    return path


def markdown_report(
    config: ExperimentConfig,
    rows: list[dict[str, Any]],
    results: dict[str, Any],
    command: str,
    wall_s: float,
    figure: str,
) -> str:
    lines = [
        f"### {SHOT_TITLES[config.shot]}, {config.task} control",
        "",
        f"Command: `{command}`  ",
        f"Budget: {config.total_timesteps:,} env steps per run, {config.seeds} seeds, "
        f"{config.demos_per_level} demos per diversity level, {config.eval_episodes} evaluation episodes per policy "
        f"(20 each from left, centre, right, the rest random).  ",
        f"Wall time: {wall_s / 60:.1f} min.",
    ]
    if config.preset:
        lines[-1] += "  "
        lines.append(f"Preset: every run is the Train page's one-click `{config.preset}` job.")
    for algo, overrides in config.algo_overrides.items():
        lines[-1] += "  "
        settings = ", ".join(f"{name}={json.dumps(value)}" for name, value in overrides.items())
        lines.append(f"{algo.upper()} only: {settings}.")
    lines += [
        "",
        "| method | return (mean +- std) | framed | completed | area error | x error | y error | seeds x episodes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        framed = "-" if row["framed_rate"] is None else f"{row['framed_rate']:.0%}"
        lines.append(
            f"| {row['method']} | {row['return_mean']:.2f} +- {row['return_std']:.2f} | {framed} | "
            f"{row['success_rate']:.0%} | "
            f"{row['area_error']:.2f} | {row['x_error']:.2f} | {row['y_error']:.2f} | {row['seeds']} x "
            f"{row['episodes'] // max(1, row['seeds'])} |"
        )
    if results["failed"]:
        lines += [
            "",
            "Runs that did not finish: "
            + ", ".join(f"{f['label']} seed {f['seed']} ({f['status']})" for f in results["failed"]),
        ]
    lines += ["", *per_seed_table(results), "", f"![learning curves]({figure})", ""]
    return "\n".join(lines)


def per_seed_table(results: dict[str, Any]) -> list[str]:
    """Framed / completed / return of every run, the checkpoint it kept and what the last
    one framed (worker.algorithms.selection), and its BC warm start alone (the ablation)."""
    lines = [
        "| run | seed | framed | completed | return | kept at (last policy: framed / return) "
        "| warm start alone: framed / completed / return |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for label, entry in results["runs"].items():
        for run in entry["seeds"]:
            metrics = run["metrics"]
            overall, warm = metrics["overall"], metrics.get("warm_start")
            framed = f"{overall['framed_rate']:.0%}" if "framed_rate" in overall else "-"
            ablation = (
                f"{warm['framed_rate']:.0%} / {warm['success_rate']:.0%} / {warm['mean_return']:.2f}" if warm else "-"
            )
            lines.append(
                f"| {label} | {run['seed']} | {framed} | {overall['success_rate']:.0%} | "
                f"{overall['mean_return']:.2f} | {_kept(metrics.get('selection'))} | {ablation} |"
            )
    return lines


def _kept(selection: dict[str, Any] | None) -> str:
    """ "600k (1000k: 0% / 3.51)": the kept checkpoint, and the last one when it differs."""
    if not selection:
        return "-"
    kept = f"{selection['chosen_steps'] // 1000}k"
    last = selection.get("last_policy")
    if last is None:
        return f"{kept} (the last)"
    return f"{kept} ({int(last['steps']) // 1000}k: {last['framed_rate']:.0%} / {last['mean_return']:.2f})"


def write_report(out: Path, config: ExperimentConfig, results: dict[str, Any], command: str, wall_s: float) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(results, config.demos_per_level)
    curve_data = curves(results)
    figure = plot_curves(
        config.task, curve_data, results.get("expert"), out / f"learning_curves_{config.name}.png", config.shot
    )
    report = markdown_report(config, rows, results, command, wall_s, figure.name)
    (out / f"results_{config.name}.md").write_text(report)
    (out / f"results_{config.name}.json").write_text(
        json.dumps(
            {
                "config": asdict(config),
                "table": rows,
                "curves": curve_data,
                "results": results,
                "wall_s": wall_s,
                "command": command,
            },
            indent=1,
            default=str,
        )
    )
    return out / f"results_{config.name}.md"


def rewrite_report(results_json: Path, out: Path) -> Path:
    """The report (Markdown, figure, JSON) of a finished experiment again, from its results
    JSON: what `write_report` makes of the same runs with today's tables."""
    try:
        saved = json.loads(results_json.read_text())
        config_data = dict(saved["config"])
        results, command, wall_s = saved["results"], saved["command"], float(saved["wall_s"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{results_json} is not the results JSON of `dolly experiment paper`: {error}") from error
    for name in ("algos", "diversity"):
        config_data[name] = tuple(config_data[name])
    return write_report(out, ExperimentConfig(**config_data), results, command, wall_s)
