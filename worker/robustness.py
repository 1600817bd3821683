"""Policies beyond their training distribution: farther and wider starts, more heading
noise, and the bullet dynamics (physics instead of the kinematic model they trained on).

`dolly experiment robustness --data DIR --policies 4,5,6 --out FILE` evaluates each
registered policy under every condition on the evaluation's episodes (the same seeds for
every policy) and writes a table of framed rate, completed rate and return.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from app.jobs.scoring import EvalConfig
from robot.config import StartConfig, TaskConfig


@dataclass(frozen=True)
class Condition:
    name: str
    description: str
    starts: StartConfig | None = None
    """The starts instead of the task's (None: as trained)."""
    dynamics: str = "kinematic"
    actuator_offset: float = 0.0
    """Each episode's actions get a constant offset drawn in [-this, this] per stick."""


TRAINED = StartConfig()
CONDITIONS: dict[str, Condition] = {
    condition.name: condition
    for condition in (
        Condition("trained", "the evaluation as in training: P1..P5 at 7 m, random starts 5-8 m within +-45 deg"),
        Condition(
            "far",
            "every start at 9.5 m (P1..P5 on a 9.5 m arc, random ones 9-9.5 m)",
            replace(TRAINED, arc_radius_m=9.5, random_radius_m=(9.0, 9.5)),
        ),
        Condition(
            "wide",
            "bearings to +-55 deg (P1..P5 at -55, -27.5, 0, 27.5, 55; random ones within +-55)",
            replace(TRAINED, bearings_deg=(-55.0, -27.5, 0.0, 27.5, 55.0), random_bearing_deg=55.0),
        ),
        Condition(
            "heading",
            "heading noise +-10 deg at P1..P5 (trained +-3) and +-25 deg at random starts (trained +-15)",
            replace(TRAINED, heading_noise_deg=10.0, random_heading_noise_deg=25.0),
        ),
        Condition(
            "drift",
            "a constant offset per episode on every stick, drawn in +-0.05 (a motor that pulls; GAIL's generator "
            "trains with it, the others never see it)",
            actuator_offset=0.05,
        ),
        Condition("bullet", "the bullet dynamics (PyBullet physics) from the trained starts", dynamics="bullet"),
    )
}


def evaluate_robustness(
    make_policy: Callable[[], Any],
    task: str,
    conditions: list[str] | None = None,
    episodes: int = 100,
    bullet_episodes: int = 20,
) -> dict[str, dict[str, Any]]:
    """The evaluation summary (`worker.evaluation.evaluate`'s "overall") per condition.
    Bullet runs its episodes one by one, hence its own, smaller count."""
    from worker.evaluation import evaluate

    results: dict[str, dict[str, Any]] = {}
    for name in conditions or list(CONDITIONS):
        condition = CONDITIONS[name]
        count = bullet_episodes if condition.dynamics == "bullet" else episodes
        plan = EvalConfig(episodes=count, per_canonical_start=max(1, count // 5))
        task_config = TaskConfig(starts=condition.starts) if condition.starts is not None else None
        make = make_policy
        if condition.actuator_offset > 0:
            make = _with_offsets(make_policy, condition.actuator_offset, count, seed=plan.seed)
        metrics = evaluate(make, task, plan, dynamics=condition.dynamics, task_config=task_config)
        overall = metrics["overall"]
        overall.pop("episode_returns", None)
        results[name] = overall
    return results


def _with_offsets(make_policy: Callable[[], Any], magnitude: float, episodes: int, seed: int) -> Callable[[], Any]:
    """The policy with a constant offset per episode (row of the batched evaluation) added
    to its actions, clipped to the sticks' range."""

    def make() -> Any:
        policy = make_policy()
        offsets: np.ndarray | None = None

        def act(obs: np.ndarray, state: Any, starts: Any) -> tuple[np.ndarray, Any]:
            nonlocal offsets
            actions, state = policy(obs, state, starts)
            actions = np.asarray(actions, dtype=np.float32)
            if offsets is None:
                rng = np.random.default_rng(seed)
                offsets = rng.uniform(-magnitude, magnitude, (episodes, actions.shape[1])).astype(np.float32)
            return np.clip(actions + offsets[: len(actions)], -1.0, 1.0), state

        return act

    return make


def robustness_report(data_dir: Path, policy_ids: list[int], out: Path, bullet_episodes: int = 20) -> Path:
    """Evaluate the registry's policies under every condition; `out` gets the Markdown
    table and, beside it, the JSON behind it."""
    from app.core.config import Settings
    from app.studio import Studio
    from worker.evaluation import sb3_policy_callable
    from worker.jobs import load_sb3_policy

    studio = Studio(Settings(data_dir=data_dir))
    rows: list[dict[str, Any]] = []
    try:
        for policy_id in policy_ids:
            row = studio.policies.get(policy_id)
            assert row.algo is not None and row.task is not None
            policy = load_sb3_policy(studio.policies, policy_id, row.algo)
            results = evaluate_robustness(
                partial(sb3_policy_callable, policy), row.task, bullet_episodes=bullet_episodes
            )
            rows.append({"policy_id": policy_id, "algo": row.algo, "task": row.task, "seed": row.seed, **results})
    finally:
        studio.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(to_markdown(rows))
    out.with_suffix(".json").write_text(json.dumps(rows, indent=1))
    return out


def to_markdown(rows: list[dict[str, Any]]) -> str:
    names = list(CONDITIONS)
    lines = [
        "| policy | " + " | ".join(names) + " |",
        "| --- | " + " | ".join("---" for _ in names) + " |",
    ]
    for row in rows:
        cells = [
            f"{row[name]['framed_rate']:.0%} / {row[name]['success_rate']:.0%} / {row[name]['mean_return']:.1f}"
            if name in row
            else "-"
            for name in names
        ]
        lines.append(
            f"| {row['algo'].upper()} {row['task']} seed {row['seed']} (policy {row['policy_id']}) | "
            + " | ".join(cells)
            + " |"
        )
    lines += ["", "Each cell: framed / completed / return. Conditions:", ""]
    lines += [f"- **{c.name}**: {c.description}" for c in CONDITIONS.values()]
    return "\n".join(lines) + "\n"
