"""What `dolly experiment takeover` shows: its seeds summed up round by round, its goals
checked, and its report written (results.json, report.md with the tables, takeover.png).

The runs are `app.experiments.takeover`'s; this module reads their JSON only, so a report
can be rewritten from a `results.json` without running anything again.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

GOAL_FRAMED = 0.9
"""The framed rate a policy is ready at (`app.library.policies.readiness`)."""


def _mean_std(values: list[float]) -> dict[str, float]:
    mean = sum(values) / len(values)
    return {"mean": mean, "std": math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))}


def summary(chains: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per round, over the seeds: the policy's framed rate and the share of steps you drove."""
    rows = []
    for index in range(len(chains[0]["rounds"])):
        at = [chain["rounds"][index] for chain in chains]
        row: dict[str, Any] = {"round": index, "framed_rate": _mean_std([r["framed_rate"] for r in at])}
        if index > 0:
            row["intervention_rate"] = _mean_std([r["intervention_rate"] for r in at])
            row["human_steps_so_far"] = _mean_std([float(r["human_steps_so_far"]) for r in at])
        rows.append(row)
    return rows


def _falls(rates: list[float]) -> bool:
    """Each round's rate below the round before, or nothing left to fall (0% after 0%)."""
    return all(b < a or a == b == 0 for a, b in itertools.pairwise(rates))


def _chain_goals(chain: dict[str, Any]) -> dict[str, Any]:
    start, corrected = chain["rounds"][0], chain["rounds"][1:]
    rates = [r["intervention_rate"] for r in corrected]
    reached = next((r for r in corrected if r["framed_rate"] >= GOAL_FRAMED), None)
    same_steps = chain["fresh_demos"][0]
    matched = next((f for f in chain["fresh_demos"] if f["framed_rate"] >= GOAL_FRAMED), None)
    return {
        "start_below_half": start["framed_rate"] < 0.5,
        "round_reaching_90": reached["round"] if reached else None,
        "intervention_falls_each_round": _falls(rates),
        "human_steps_to_90": reached["human_steps_so_far"] if reached else None,
        "fresh_demos_with_those_steps_framed": same_steps["framed_rate"],
        "fresh_demo_steps_to_90": matched["human_steps"] if matched else None,
    }


def goals(chains: list[dict[str, Any]]) -> dict[str, Any]:
    per_seed = [_chain_goals(chain) for chain in chains]
    mean_rates = [row["intervention_rate"]["mean"] for row in summary(chains)[1:]]
    return {
        "per_seed": per_seed,
        "every_start_below_half": all(g["start_below_half"] for g in per_seed),
        "framed_90_within_3_rounds_every_seed": all(
            g["round_reaching_90"] is not None and g["round_reaching_90"] <= 3 for g in per_seed
        ),
        "mean_intervention_falls_each_round": _falls(mean_rates),
        "intervention_falls_each_round_every_seed": all(g["intervention_falls_each_round"] for g in per_seed),
    }


def write_takeover_report(report: dict[str, Any], out: Path) -> list[Path]:
    """results.json, report.md (the tables) and takeover.png (framed and intervention per round)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(report, indent=2))
    (out / "report.md").write_text(format_takeover_report(report))
    figure = out / "takeover.png"
    _plot(report, figure)
    return [out / "results.json", out / "report.md", figure]


def format_takeover_report(report: dict[str, Any]) -> str:
    plan, per_round = report["plan"], report["summary"]
    seeds = len(report["chains"])
    lines = [
        f"# Learning from corrections: {plan['task']} control, {plan['rounds']} rounds of "
        f"{plan['rollouts']} corrected rollouts, improve method {plan['method']}, {seeds} seed(s)",
        "",
        "Over the seeds (mean +- std):",
        "",
        "| round | framed (policy, 100 episodes) | you drove (share of rollout steps) | human steps so far |",
        "| --- | --- | --- | --- |",
    ]
    for row in per_round:
        framed = _pct(row["framed_rate"])
        if row["round"] == 0:
            lines.append(f"| start (BC on {plan['base_demos']} demos) | {framed} | - | - |")
        else:
            steps = row["human_steps_so_far"]
            lines.append(
                f"| {row['round']} | {framed} | {_pct(row['intervention_rate'], 1)} | "
                f"{steps['mean']:.0f} +- {steps['std']:.0f} |"
            )
    for chain in report["chains"]:
        lines += [
            "",
            f"Seed {chain['seed']} (its expert demos: {chain['base_demo_steps']} steps):",
            "",
            "| round | policy | framed | completed | rollouts framed | you drove | takeovers | human steps so far "
            "| control: the base alone, as many steps |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in chain["rounds"]:
            if r["round"] == 0:
                lines.append(
                    f"| start | {r['policy_id']} | {r['framed_rate']:.0%} | {r['completed_rate']:.0%} |" + " - |" * 5
                )
                continue
            policy = r["policy_id"] if r.get("improved", True) else f"{r['policy_id']} (kept: nothing to correct)"
            lines.append(
                f"| {r['round']} | {policy} | {r['framed_rate']:.0%} | {r['completed_rate']:.0%} | "
                f"{r['rollouts_framed']}/{r['rollouts']} | {r['intervention_rate']:.1%} ({r['operator_steps']} of "
                f"{r['steps']}) | {r['takeovers']} | {r['human_steps_so_far']} | {_control_cell(r.get('control'))} |"
            )
        lines += [
            "",
            "| fresh expert demos added | their steps | policy | framed | completed |",
            "| --- | --- | --- | --- | --- |",
        ]
        lines += [
            f"| {f['fresh_demos']} | {f['human_steps']} | {f['policy_id']} | {f['framed_rate']:.0%} | "
            f"{f['completed_rate']:.0%} |"
            for f in chain["fresh_demos"]
        ]
    goals = {k: v for k, v in report["goals"].items() if k != "per_seed"}
    lines += [
        "",
        "A round's framed rate is the policy its improve job trained; its rollouts are of the policy "
        "before, corrected.",
        "",
        "Goals: " + ", ".join(f"{k} = {v}" for k, v in goals.items()),
        "",
    ]
    return "\n".join(lines)


def _control_cell(control: dict[str, Any] | None) -> str:
    if control is None:
        return "-"
    return f"{control['framed_rate']:.0%} ({control['epochs']} epochs, policy {control['policy_id']})"


def _pct(stats: dict[str, float], digits: int = 0) -> str:
    return f"{100 * stats['mean']:.{digits}f}% +- {100 * stats['std']:.{digits}f}"


def _plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (rounds_axis, steps_axis) = plt.subplots(1, 2, figsize=(10, 3.8))
    for k, chain in enumerate(report["chains"]):
        rounds, corrected = chain["rounds"], chain["rounds"][1:]
        label = k == 0
        rounds_axis.plot(
            [r["round"] for r in rounds], [100 * r["framed_rate"] for r in rounds], "o-", color="tab:blue",
            alpha=0.7, label="framed (policy)" if label else None,
        )  # fmt: skip
        rounds_axis.plot(
            [r["round"] for r in corrected], [100 * r["intervention_rate"] for r in corrected], "s--",
            color="tab:orange", alpha=0.7, label="you drove (% of rollout steps)" if label else None,
        )  # fmt: skip
        steps_axis.plot(
            [0] + [r["human_steps_so_far"] for r in corrected], [100 * r["framed_rate"] for r in rounds], "o-",
            color="tab:blue", alpha=0.7, label="corrections" if label else None,
        )  # fmt: skip
        fresh = chain["fresh_demos"]
        fresh_framed = [100 * rounds[0]["framed_rate"]] + [100 * f["framed_rate"] for f in fresh]
        steps_axis.plot(
            [0] + [f["human_steps"] for f in fresh], fresh_framed, "s--", color="tab:green", alpha=0.7,
            label="fresh demos" if label else None,
        )  # fmt: skip
    rounds_axis.axhline(100 * GOAL_FRAMED, color="grey", lw=0.8, ls=":")
    rounds_axis.set(xlabel="round", ylabel="percent", title="Framed shots and takeovers per round", ylim=(-3, 105))
    rounds_axis.set_xticks(range(report["plan"]["rounds"] + 1))
    rounds_axis.legend(loc="center right", fontsize=8)
    steps_axis.axhline(100 * GOAL_FRAMED, color="grey", lw=0.8, ls=":")
    steps_axis.set(
        xlabel="human-driven steps beyond the first demos", ylabel="framed (%)", title="Framed per human step",
        ylim=(-3, 105),
    )  # fmt: skip
    steps_axis.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
