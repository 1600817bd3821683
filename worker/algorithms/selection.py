"""Keeping the best policy a run passes through, as SB3's `EvalCallback` keeps its best model.

An adversarial run does not settle: a policy that frames every shot at 600k steps can
drift off the mark by 700k as the discriminator moves on (docs/results.md, Full seed 2).
So every `selection.every` steps the learner's policy is scored on episodes of its own
(the selection episodes: their seeds are not the evaluation's, so the policy the job
reports is still scored on shots the choice never saw), and the run ends with the best
one: the most shots framed, then completed, then the highest return. The policy that
training ended with is evaluated too and reported beside it (`metrics["selection"]`), so
what the choice bought is on record.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from stable_baselines3.common.policies import BasePolicy

from app.jobs.scoring import EvalConfig
from app.jobs.train import TrainConfig

BEST_POLICY_FILE = "best_policy.pt"
SCORE_KEYS = ("framed_rate", "success_rate", "mean_return")


class BestPolicySelection:
    """Scores a learner's policy on the selection episodes and keeps the best weights.

    `consider(steps, policy)` when `due(steps)`; `finish(steps, policy)` at the end puts
    the best weights into `policy`. `save(folder)` / `restore(folder)` carry the choice
    across a checkpoint, so that a resumed job still knows the best policy before it.
    """

    def __init__(self, config: TrainConfig, keys: tuple[str, ...] = SCORE_KEYS) -> None:
        """`keys`: what makes a policy better, in order (the first that differs decides; a
        policy that ties on all of them does not replace the one considered before it)."""
        self.config = config
        self.keys = keys
        settings = config.selection
        self.every = settings.every
        per_start = settings.episodes // 5  # the evaluation's mix: 3/5 canonical starts
        self.episodes = EvalConfig(episodes=settings.episodes, per_canonical_start=per_start, seed=settings.seed)
        self.history: list[dict[str, float]] = []
        self.best: dict[str, float] | None = None
        self.best_weights: dict[str, torch.Tensor] | None = None
        self.last_considered = 0

    @property
    def enabled(self) -> bool:
        return self.every is not None

    def due(self, steps: int) -> bool:
        return self.every is not None and steps - self.last_considered >= self.every

    def consider(self, steps: int, policy: BasePolicy) -> dict[str, float]:
        """Score `policy` (at `steps`) on the selection episodes; keep it if it is the best."""
        from worker.evaluation import evaluate, headline, sb3_policy_callable

        self.last_considered = steps
        metrics = evaluate(
            lambda: sb3_policy_callable(policy), self.config.task, self.episodes, task_config=self.config.task_config
        )
        point = {"steps": float(steps), **headline(metrics["overall"])}
        self.history.append(point)
        if self.best is None or self._score(point) > self._score(self.best):
            self.best = point
            self.best_weights = {name: value.detach().clone() for name, value in policy.state_dict().items()}
        return point

    def _score(self, point: dict[str, float]) -> tuple[float, ...]:
        return tuple(point[key] for key in self.keys)

    def finish(self, steps: int, policy: BasePolicy) -> dict[str, Any] | None:
        """The run's end: the last policy is considered too, then the best is put into
        `policy`. Returns what goes into the job's metrics (None when selection is off)."""
        if not self.enabled:
            return None
        if not self.history or self.history[-1]["steps"] != steps:
            self.consider(steps, policy)
        return self.conclude(steps, policy)

    def conclude(self, steps: int, policy: BasePolicy) -> dict[str, Any]:
        """Put the best of the policies considered so far into `policy` (the one training
        ended with, at `steps`); what goes into the job's metrics."""
        assert self.best is not None and self.best_weights is not None
        summary: dict[str, Any] = {
            "every": self.every,
            "episodes": self.episodes.episodes,
            "seed": self.episodes.seed,
            "chosen_steps": int(self.best["steps"]),
            "history": self.history,
        }
        if self.best["steps"] != steps:
            from worker.evaluation import evaluate, headline, sb3_policy_callable

            # What training ended with, on the evaluation's episodes: the choice's effect.
            metrics = evaluate(
                lambda: sb3_policy_callable(policy),
                self.config.task,
                self.config.eval,
                task_config=self.config.task_config,
            )
            summary["last_policy"] = {"steps": steps, **headline(metrics["overall"])}
            policy.load_state_dict(self.best_weights)
        return summary

    def save(self, folder: Path) -> dict[str, Any]:
        """The best weights into `folder` (atomically); returns the checkpoint state's part."""
        if self.best_weights is not None:
            tmp = folder / f"{BEST_POLICY_FILE}.partial"
            torch.save(self.best_weights, tmp)
            tmp.replace(folder / BEST_POLICY_FILE)
        return {"history": self.history, "best": self.best, "last_considered": self.last_considered}

    def restore(self, folder: Path, state: dict[str, Any]) -> None:
        """The choice saved by `save` (nothing when the checkpoint predates selection)."""
        if not state or not (folder / BEST_POLICY_FILE).exists():
            return
        self.history = list(state["history"])
        self.best = state["best"]
        self.last_considered = int(state["last_considered"])
        self.best_weights = torch.load(folder / BEST_POLICY_FILE, weights_only=True)
