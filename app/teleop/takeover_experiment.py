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
GOAL_FRAMED = 0.9
"""The framed rate a policy is ready at (`app.library.policies.readiness`)."""
ROLLOUT_SEED = 1_000_000
FRESH_SEED = 10_000
ROLLOUT_START = "random"
"""Rollouts start anywhere in the arena, as a filmmaker's shots would (seeds of their own,
never the evaluation's)."""


@dataclass(frozen=True)
class TakeoverPlan:
    task: str = "full"
    base_demos: int = 2
    """Expert demos of the weak starting policy (2: about a third of its shots framed)."""
    rounds: int = 3
    rollouts: int = 10
    """Corrected rollouts per round."""
    method: str = "bc"
    """The improve jobs' learner ("bc" or "gail", `ImproveConfig.method`)."""
    epochs: int = 30
    """BC epochs of every training here: the weak start, the improve jobs, the controls and
    the fresh-demo comparisons, so that no route gains from training settings another
    lacks (BC's default, `BCConfig.n_epochs`). The start is weak from too little training
    on its demos: BC at 100 epochs on the same two demos frames 100%, which is why every
    round also retrains the base demos alone for as many gradient steps as its improve
    job took (the control)."""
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
    seeds: int = 1
    """Independent chains (seeds `seed`, `seed + 1`, ...), each with demos of its own."""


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
        policy_id, overall = self.train_bc_on(version, epochs, seed)
        return policy_id, overall, version

    def train_bc_on(self, version: int, epochs: int, seed: int) -> tuple[int, dict[str, Any]]:
        request = JobRequest.model_validate(
            {"kind": "train", "algo": "bc", "task": self.plan.task, "dataset_version": version, "seed": seed,
             "config": self._bc_config(epochs)}
        )  # fmt: skip
        return self._train(request)

    def _control(self, policy_id: int, base_version: int, seed: int) -> dict[str, Any]:
        """The base demos alone, retrained for as many gradient steps as the improve job that
        made `policy_id` took on its aggregate: what training longer gives without corrections."""
        lineage = self.studio.policies.get(policy_id).lineage or {}
        base_steps, corrected_steps = int(lineage.get("base_steps", 0)), int(lineage.get("corrected_steps", 0))
        epochs = math.ceil(self.plan.epochs * (base_steps + corrected_steps) / max(1, base_steps))
        control_id, overall = self.train_bc_on(base_version, epochs, seed)
        return {"policy_id": control_id, "epochs": epochs, **_headline(overall)}

    # -- the experiment --------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Every seed's chain (start, rounds, fresh demos), and what they show together."""
        chains = [self.run_chain(self.plan.seed + k) for k in range(self.plan.seeds)]
        return {
            "plan": {**asdict(self.plan), "rule": asdict(self.plan.rule)},
            "chains": chains,
            "summary": _summary(chains),
            "goals": _goals(chains),
        }

    def run_chain(self, seed: int) -> dict[str, Any]:
        """One seed: its own expert demos and weak start, its rounds, its fresh demos."""
        plan = self.plan
        base = seed_demos(self.studio.library, plan.task, plan.base_demos, seed=100 * seed)
        base_ids = [d.id for d in base if d.id is not None]
        policy_id, overall, base_version = self.train_bc(f"takeover {seed}: expert demos", base_ids, plan.epochs, seed)
        self.log(
            f"seed {seed}: start policy {policy_id} (BC on {len(base_ids)} demos) framed {overall['framed_rate']:.0%}"
        )
        rounds: list[dict[str, Any]] = [{"round": 0, "policy_id": policy_id, **_headline(overall)}]
        human_steps = 0
        for index in range(1, plan.rounds + 1):
            results = self._round(seed, policy_id)
            steps = sum(r.steps for r in results)
            operator_steps = sum(r.operator_steps for r in results)
            human_steps += operator_steps
            version = self._freeze(f"takeover {seed}: round {index} corrections", [r.demo_id for r in results])
            improved = operator_steps > 0
            control: dict[str, Any] | None = None
            if improved:
                request = JobRequest(
                    kind="improve",
                    policy_id=policy_id,
                    dataset_version=version,
                    seed=seed,
                    config={
                        "method": plan.method,
                        "gail_timesteps": plan.gail_timesteps,
                        **self._bc_config(plan.epochs),
                    },
                )
                policy_id, overall = self._train(request)
                if plan.method == "bc":
                    control = self._control(policy_id, base_version, seed)
            # else: the filmmaker never took over, so there is nothing to learn (an improve
            # job would refuse, rightly): the policy goes on to the next round as it is.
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
                    "improved": improved,
                    "control": control,
                    "policy_id": policy_id,
                    **_headline(overall),
                    "rollout_results": [asdict(r) for r in results],
                }
            )
            outcome = f"policy {policy_id} framed {overall['framed_rate']:.0%}" if improved else "nothing to correct"
            if control is not None:
                outcome += f"; the base alone at {control['epochs']} epochs framed {control['framed_rate']:.0%}"
            self.log(
                f"seed {seed}, round {index}: you drove {operator_steps / steps:.1%} of {steps} steps "
                f"({sum(r.framed for r in results)}/{len(results)} rollouts framed); {outcome}"
            )
        reached = next((r for r in rounds[1:] if r["framed_rate"] >= GOAL_FRAMED), rounds[-1])
        return {
            "seed": seed,
            "base_demo_steps": sum(d.length for d in base),
            "rounds": rounds,
            "human_steps": human_steps,
            "fresh_demos": self._fresh_demos(seed, base_ids, reached["human_steps_so_far"], base),
        }

    def _round(self, seed: int, policy_id: int) -> list[RolloutResult]:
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
                # The same shots every round (starts and operators drawn from the same seeds),
                # so that rounds differ only in the policy being corrected.
                rollout_seed = ROLLOUT_SEED + 1000 * seed + rollout
                session.seed = rollout_seed
                operator = ScriptedOperator(plan.task, session.mapping, plan.rule, plan.operator, seed=rollout_seed)
                results.append(drive_rollout(session, operator, policy_id, ROLLOUT_START, clock))
        finally:
            session.close()
        return results

    def _fresh_demos(self, seed: int, base_ids: list[int], human_steps: int, base: list[Any]) -> list[dict[str, Any]]:
        """BC on the original demos plus as many fresh expert demos as `human_steps` (the
        corrections' up to the round that framed 90%) buy, then twice, four times... that."""
        plan = self.plan
        mean_length = sum(d.length for d in base) / len(base)
        bought = max(1, math.floor(human_steps / mean_length))
        counts = [bought * 2**k for k in range(plan.fresh_doublings)]
        fresh = seed_demos(self.studio.library, plan.task, counts[-1], seed=FRESH_SEED + 100 * seed)
        rows = []
        for count in counts:
            chosen = fresh[:count]
            ids = base_ids + [d.id for d in chosen if d.id is not None]
            policy_id, overall, _ = self.train_bc(f"takeover {seed}: {count} fresh demos", ids, plan.epochs, seed)
            rows.append(
                {
                    "fresh_demos": count,
                    "human_steps": sum(d.length for d in chosen),
                    "policy_id": policy_id,
                    **_headline(overall),
                }
            )
            self.log(
                f"seed {seed}: {count} fresh demos ({rows[-1]['human_steps']} steps) -> policy {policy_id} "
                f"framed {overall['framed_rate']:.0%}"
            )
        return rows


def _headline(overall: dict[str, Any]) -> dict[str, float]:
    return {
        "framed_rate": float(overall["framed_rate"]),
        "completed_rate": float(overall.get("success_rate", 0.0)),
        "mean_return": float(overall.get("mean_return", 0.0)),
    }


def _mean_std(values: list[float]) -> dict[str, float]:
    mean = sum(values) / len(values)
    return {"mean": mean, "std": math.sqrt(sum((v - mean) ** 2 for v in values) / len(values))}


def _summary(chains: list[dict[str, Any]]) -> list[dict[str, Any]]:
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


def _goals(chains: list[dict[str, Any]]) -> dict[str, Any]:
    per_seed = [_chain_goals(chain) for chain in chains]
    summary = _summary(chains)
    mean_rates = [row["intervention_rate"]["mean"] for row in summary[1:]]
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
    plan, summary = report["plan"], report["summary"]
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
    for row in summary:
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
