"""`dolly experiment takeover`: learning from corrections, round by round, with the
scripted expert as the filmmaker.

The whole path a person takes, in one data folder:

1. **A weak start.** A few expert demos (`seed_demos`), frozen into a dataset version,
   and a BC train job on them: a Full-control policy that frames well under half its
   shots.
2. **Rounds.** Each round runs the current policy N times in a `TeleopSession` (the code
   behind `/ws/teleop`), and the scripted operator (`app.teleop.scripted_operator`)
   watches the telemetry and takes over with the virtual pad when the framing goes wrong,
   handing back when it is right. Each rollout is saved as a corrected demo, the round's
   demos are frozen into a dataset version, and an `improve` job (HG-DAgger) trains the
   next policy from the steps the operator drove plus every earlier round's and the
   original demos. Its evaluation (100 episodes, the job's own) is the round's framed rate.
3. **Fresh demos instead.** The same number of human-driven steps spent on fresh expert
   demos (as many whole demos as those steps buy), and doublings of that, each retrained
   with BC on the original demos plus the fresh ones: what recording from scratch gets
   for the same effort.

Jobs are queued through `app.jobs.submit` (as the Train and Policies pages queue them)
and run by a `dolly worker --exit-when-idle` process on the same data folder, so the
studio never loads torch. The report is JSON plus a Markdown table and a figure.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from app.jobs.queue import JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.library.datasets import DatasetCreate
from app.library.seeding import seed_demos
from app.models import JobStatus
from app.studio import Studio
from app.teleop import protocol as p
from app.teleop.rollout import registry_loader
from app.teleop.scripted_operator import ScriptedOperator, TakeoverRule
from app.teleop.session import TeleopSession

CORRECTED_TAG = "corrected"
ROLLOUT_START = "random"
"""Rollouts start anywhere in the arena, as a filmmaker's shots would (seeds of their own,
never the evaluation's)."""


@dataclass(frozen=True)
class TakeoverPlan:
    task: str = "full"
    base_demos: int = 2
    """Expert demos of the weak starting policy (2: about a third of its shots framed)."""
    base_epochs: int = 30
    rounds: int = 3
    rollouts: int = 10
    """Corrected rollouts per round."""
    method: str = "bc"
    """The improve jobs' learner ("bc" or "gail", `ImproveConfig.method`)."""
    epochs: int = 30
    """BC epochs of every training here (start, improve, fresh demos)."""
    gail_timesteps: int = 100_000
    eval_episodes: int = 100
    operator: str = "none"
    """The scripted expert's operator model while it drives (`robot.expert`): "none" is the
    expert itself; "steady" adds a person's reaction delay and stick noise."""
    rule: TakeoverRule = field(default_factory=TakeoverRule)
    fresh_doublings: int = 3
    """Fresh-demo comparisons: as many demos as the corrections' steps buy, then twice,
    four times, ... that many (`fresh_doublings` in all)."""
    seed: int = 0


@dataclass
class RolloutResult:
    demo_id: int
    start: str
    steps: int
    operator_steps: int
    takeovers: int
    outcome: str | None
    framed: bool


def drive_rollout(
    session: TeleopSession, operator: ScriptedOperator, policy_id: int, start: str, clock: list[float]
) -> RolloutResult:
    """One rollout, taken over where the operator sees fit, saved as a corrected demo.

    The session runs on `clock` (seconds, advanced one control step per tick) rather than
    the wall's: the steps, inputs and their freshness are what a browser at 30 Hz gives,
    only faster than real time."""
    dt = 1.0 / session.env.config.control_hz
    session.handle(p.RolloutMessage(policy_id=policy_id, start=start, operator="scripted expert"))
    telemetry: p.Telemetry | None = None
    while session.state == "recording":
        session.handle(operator.input_for(telemetry, session.obs, clock[0] * 1000.0))
        clock[0] += dt
        telemetry, _ = session.tick()
    assert telemetry is not None and session.recorder is not None
    steps, operator_steps = session.recorder.length, session.recorder.intervention_steps
    targets = session.env.config.targets
    framed = (
        telemetry.outcome == "success"
        and abs(telemetry.errors.x) <= targets.framed_x_tolerance
        and abs(telemetry.errors.y) <= targets.framed_y_tolerance
    )
    (saved,) = session.handle(p.SaveMessage(tags=[CORRECTED_TAG]))
    return RolloutResult(
        demo_id=saved.demo_id,
        start=telemetry.start,
        steps=steps,
        operator_steps=operator_steps,
        takeovers=operator.takeovers,
        outcome=telemetry.outcome,
        framed=framed,
    )


RunJobs = Callable[[Studio], None]
"""Runs every queued job to its end."""


def run_jobs_with_a_worker(studio: Studio) -> None:
    """A `dolly worker` on the studio's data folder until the queue is empty."""
    env = {**os.environ, "DOLLY_DATA_DIR": str(studio.settings.data_dir)}
    if studio.settings.database_url:
        env["DOLLY_DATABASE_URL"] = studio.settings.database_url
    subprocess.run(
        [sys.executable, "-m", "dolly", "worker", "--exit-when-idle"],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )


class TakeoverExperiment:
    def __init__(
        self,
        studio: Studio,
        plan: TakeoverPlan,
        run_jobs: RunJobs = run_jobs_with_a_worker,
        log: Callable[[str], None] = print,
    ) -> None:
        self.studio, self.plan, self.run_jobs, self.log = studio, plan, run_jobs, log

    # -- jobs ------------------------------------------------------------------------------
    def _train(self, request: JobRequest) -> tuple[int, dict[str, Any]]:
        """Queue a job, run it, and return its policy with the policy's overall evaluation."""
        job = submit_job(self.studio, request)
        assert job.id is not None
        self.run_jobs(self.studio)
        done = JobQueue(self.studio.db).get(job.id)
        if done.status != JobStatus.succeeded.value or done.policy_id is None:
            raise RuntimeError(f"job {job.id} ({request.kind}) ended {done.status}: {done.error}")
        return done.policy_id, self.studio.policies.get(done.policy_id).metrics["overall"]

    def _bc_config(self, epochs: int) -> dict[str, Any]:
        return {"bc": {"n_epochs": epochs}, "eval": {"episodes": self.plan.eval_episodes}}

    def _freeze(self, name: str, demo_ids: list[int]) -> int:
        _, version = self.studio.datasets.create(DatasetCreate(name=name, demo_ids=demo_ids))
        assert version.id is not None
        return version.id

    def train_bc(self, name: str, demo_ids: list[int], epochs: int, seed: int) -> tuple[int, dict[str, Any], int]:
        version = self._freeze(name, demo_ids)
        request = JobRequest.model_validate(
            {"kind": "train", "algo": "bc", "task": self.plan.task, "dataset_version": version, "seed": seed,
             "config": self._bc_config(epochs)}
        )  # fmt: skip
        policy_id, overall = self._train(request)
        return policy_id, overall, version

    # -- the experiment --------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        plan = self.plan
        base = seed_demos(self.studio.library, plan.task, plan.base_demos, seed=plan.seed)
        base_ids = [d.id for d in base if d.id is not None]
        policy_id, overall, _ = self.train_bc("takeover: expert demos", base_ids, plan.base_epochs, plan.seed)
        self.log(f"start: policy {policy_id} (BC on {len(base_ids)} demos) framed {overall['framed_rate']:.0%}")
        rounds: list[dict[str, Any]] = [
            {"round": 0, "policy_id": policy_id, "framed_rate": overall["framed_rate"], **_headline(overall)}
        ]
        human_steps = 0
        for index in range(1, plan.rounds + 1):
            results = self._round(index, policy_id)
            steps = sum(r.steps for r in results)
            operator_steps = sum(r.operator_steps for r in results)
            human_steps += operator_steps
            version = self._freeze(f"takeover: round {index} corrections", [r.demo_id for r in results])
            request = JobRequest(
                kind="improve",
                policy_id=policy_id,
                dataset_version=version,
                seed=plan.seed + index,
                config={
                    "method": plan.method,
                    "gail_timesteps": plan.gail_timesteps,
                    **self._bc_config(plan.epochs),
                },
            )
            policy_id, overall = self._train(request)
            rounds.append(
                {
                    "round": index,
                    "rollouts": len(results),
                    "rollouts_framed": sum(r.framed for r in results),
                    "steps": steps,
                    "operator_steps": operator_steps,
                    "intervention_rate": operator_steps / steps if steps else 0.0,
                    "takeovers": sum(r.takeovers for r in results),
                    "human_steps_so_far": human_steps,
                    "dataset_version_id": version,
                    "policy_id": policy_id,
                    "framed_rate": overall["framed_rate"],
                    **_headline(overall),
                    "rollout_results": [asdict(r) for r in results],
                }
            )
            self.log(
                f"round {index}: you drove {operator_steps / steps:.1%} of {steps} steps "
                f"({sum(r.framed for r in results)}/{len(results)} rollouts framed); "
                f"policy {policy_id} framed {overall['framed_rate']:.0%}"
            )
        fresh = self._fresh_demos(base_ids, human_steps, base)
        return {
            "plan": {**asdict(plan), "rule": asdict(plan.rule)},
            "base_demo_steps": sum(d.length for d in base),
            "rounds": rounds,
            "human_steps": human_steps,
            "fresh_demos": fresh,
            "goals": _goals(rounds, fresh),
        }

    def _round(self, index: int, policy_id: int) -> list[RolloutResult]:
        plan = self.plan
        clock = [0.0]
        session = TeleopSession(
            self.studio.library,
            task=plan.task,
            clock=lambda: clock[0],
            load_policy=registry_loader(self.studio.policies),
        )
        results = []
        try:
            for rollout in range(plan.rollouts):
                seed = 1_000_000 + 1000 * index + rollout + plan.seed * 100_000
                session.seed = seed  # each rollout's start draw (random starts) is its own
                operator = ScriptedOperator(plan.task, session.mapping, plan.rule, plan.operator, seed=seed)
                results.append(drive_rollout(session, operator, policy_id, ROLLOUT_START, clock))
        finally:
            session.close()
        return results

    def _fresh_demos(self, base_ids: list[int], human_steps: int, base: list[Any]) -> list[dict[str, Any]]:
        """BC on the original demos plus fresh expert demos worth the corrections' steps (and doublings)."""
        plan = self.plan
        mean_length = sum(d.length for d in base) / len(base)
        bought = max(1, math.floor(human_steps / mean_length))
        counts = [bought * 2**k for k in range(plan.fresh_doublings)]
        fresh = seed_demos(self.studio.library, plan.task, counts[-1], seed=plan.seed + 10_000)
        rows = []
        for count in counts:
            chosen = fresh[:count]
            ids = base_ids + [d.id for d in chosen if d.id is not None]
            policy_id, overall, _ = self.train_bc(f"takeover: {count} fresh demos", ids, plan.epochs, plan.seed)
            rows.append(
                {
                    "fresh_demos": count,
                    "human_steps": sum(d.length for d in chosen),
                    "policy_id": policy_id,
                    "framed_rate": overall["framed_rate"],
                    **_headline(overall),
                }
            )
            self.log(
                f"fresh demos: {count} ({rows[-1]['human_steps']} steps) -> policy {policy_id} "
                f"framed {overall['framed_rate']:.0%}"
            )
        return rows


def _headline(overall: dict[str, Any]) -> dict[str, float]:
    return {
        "completed_rate": float(overall.get("success_rate", 0.0)),
        "mean_return": float(overall.get("mean_return", 0.0)),
    }


def _goals(rounds: list[dict[str, Any]], fresh: list[dict[str, Any]]) -> dict[str, Any]:
    start, corrected = rounds[0], rounds[1:]
    rates = [r["intervention_rate"] for r in corrected]
    best = max((r["framed_rate"] for r in corrected), default=0.0)
    reached = next((r for r in corrected if r["framed_rate"] >= 0.9), None)
    matched_fresh = next((f for f in fresh if f["framed_rate"] >= best), None)
    return {
        "start_below_half": start["framed_rate"] < 0.5,
        "framed_90_within_3_rounds": reached is not None and reached["round"] <= 3,
        "round_reaching_90": reached["round"] if reached else None,
        "intervention_falls_each_round": all(b < a for a, b in itertools.pairwise(rates)),
        "human_steps_to_90": reached["human_steps_so_far"] if reached else None,
        "fresh_demo_steps_to_match": matched_fresh["human_steps"] if matched_fresh else None,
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
    plan = report["plan"]
    lines = [
        f"# Learning from corrections: {plan['task']} control, {plan['rounds']} rounds of "
        f"{plan['rollouts']} corrected rollouts ({plan['method']})",
        "",
        "| round | policy | framed (100 episodes) | completed | rollouts framed | you drove | takeovers | "
        "human steps so far |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in report["rounds"]:
        if r["round"] == 0:
            lines.append(
                f"| start (BC on {plan['base_demos']} demos) | {r['policy_id']} | {r['framed_rate']:.0%} | "
                f"{r['completed_rate']:.0%} | - | - | - | {report['base_demo_steps']} (the demos) |"
            )
            continue
        lines.append(
            f"| {r['round']} | {r['policy_id']} | {r['framed_rate']:.0%} | {r['completed_rate']:.0%} | "
            f"{r['rollouts_framed']}/{r['rollouts']} | {r['intervention_rate']:.1%} ({r['operator_steps']} of "
            f"{r['steps']} steps) | {r['takeovers']} | {r['human_steps_so_far']} |"
        )
    lines += [
        "",
        "The round's framed rate is its improved policy's; the rollouts are the policy before it, corrected.",
        "",
        "| fresh expert demos added | their steps | policy | framed | completed |",
        "| --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {f['fresh_demos']} | {f['human_steps']} | {f['policy_id']} | {f['framed_rate']:.0%} | "
        f"{f['completed_rate']:.0%} |"
        for f in report["fresh_demos"]
    ]
    goals = report["goals"]
    lines += ["", "Goals: " + ", ".join(f"{k} = {v}" for k, v in goals.items()), ""]
    return "\n".join(lines)


def _plot(report: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rounds = report["rounds"]
    figure, (framed_axis, steps_axis) = plt.subplots(1, 2, figsize=(10, 3.8))
    framed_axis.plot([r["round"] for r in rounds], [100 * r["framed_rate"] for r in rounds], "o-", label="policy")
    corrected = rounds[1:]
    framed_axis.plot(
        [r["round"] for r in corrected],
        [100 * r["intervention_rate"] for r in corrected],
        "s--",
        label="you drove (% of rollout steps)",
    )
    framed_axis.axhline(90, color="grey", lw=0.8, ls=":")
    framed_axis.set(xlabel="round", ylabel="percent", title="Framed shots and takeovers per round", ylim=(0, 105))
    framed_axis.set_xticks([r["round"] for r in rounds])
    framed_axis.legend(loc="center right")
    steps_axis.plot(
        [r["human_steps_so_far"] for r in corrected],
        [100 * r["framed_rate"] for r in corrected],
        "o-",
        label="corrections",
    )
    fresh = report["fresh_demos"]
    steps_axis.plot(
        [f["human_steps"] for f in fresh], [100 * f["framed_rate"] for f in fresh], "s--", label="fresh demos"
    )
    steps_axis.set(xlabel="human-driven steps", ylabel="framed (%)", title="Framed per human step", ylim=(0, 105))
    steps_axis.legend(loc="lower right")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
