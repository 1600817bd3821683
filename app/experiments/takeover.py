"""`dolly experiment takeover`: learning from corrections, round by round, with the
scripted expert as the filmmaker.

The whole path a person takes, in one data folder:

1. **A weak start.** A few expert demos (`seed_demos`), frozen into a dataset version,
   and a BC train job on them: a Full-control policy that frames well under half its
   shots.
2. **Rounds.** Each round runs the current policy N times in a `TeleopSession` (the code
   behind `/ws/teleop`), and the scripted operator (`app.experiments.scripted_operator`)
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
studio never loads torch. The report is JSON plus a Markdown table and a figure
(`app.experiments.takeover_report`, which also sums the seeds up and checks the goals).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from app.experiments.scripted_operator import ScriptedOperator, TakeoverRule
from app.experiments.takeover_report import GOAL_FRAMED, goals, summary
from app.jobs.queue import JobQueue
from app.jobs.submit import JobRequest, submit_job
from app.library.datasets import DatasetCreate
from app.library.seeding import seed_demos
from app.models import JobStatus
from app.studio import Studio
from app.teleop import protocol as p
from app.teleop.rollout import registry_loader
from app.teleop.session import TeleopSession

CORRECTED_TAG = "corrected"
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
            "summary": summary(chains),
            "goals": goals(chains),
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
