"""Improve jobs: one round of HG-DAgger from a person's corrections of a policy
(worker.improve runs it).

A person ran a policy and took over where it went wrong; the saved rollouts hold, per
step, who drove (`Demonstration.intervention`). An improve job learns from the steps the
person drove, aggregated with the parent's own demonstrations (docs/training.md,
"Improving a policy with corrections").

The kind's whole contract, in the order a request meets it: its config (`ImproveConfig`),
its validation (`request_errors`: the request's fields and its `config`, strictly), and
its submission (`prepare`: `plan_improve`, the one set of checks against the library, run
before anything is queued, so bad input is a 4xx, and by the worker again before it
trains, so a job queued some other way fails in one clear sentence; `app.jobs.submit`
queues it). What the worker reads of the parent (`training_config_of`) and what the
Policies page offers to improve a policy with (`correction_datasets`) are here too.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from functools import cache
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import TypeAdapter, ValidationError
from pydantic_core import InitErrorDetails
from sqlmodel import SQLModel

from app.jobs.fields import (
    STRICT,
    TASKS,
    RowId,
    Seed,
    Steps,
    TorchThreads,
    one_of,
    validate_strictly,
    values_from_json,
)
from app.jobs.learners import BCConfig
from app.jobs.queue import JobNotFoundError, JobQueue
from app.jobs.request import JobRequestBody, request_error, with_loc
from app.jobs.scoring import EvalConfig
from app.jobs.train import TrainConfig
from app.library.errors import ConflictError, NotFoundError
from app.library.policies import PolicyNotFoundError
from app.models import DatasetVersion, Demo, JobKind, Policy

if TYPE_CHECKING:
    from app.studio import Studio

IMPROVE_METHODS = ("bc", "gail")
IMPROVABLE_ALGOS = frozenset({"gail", "bc"})
"""Policies whose network GAIL's generator can continue from (an SB3 `ActorCriticPolicy`
trained on demonstrations); "bc" retrains from scratch, whatever the parent."""


@dataclass(frozen=True)
class ImproveConfig:
    """An improve job: one round of HG-DAgger. A person ran the parent policy and took over
    where it went wrong; the steps they drove are the new expert labels. They are
    aggregated with the parent's own demonstrations, and a policy is trained on the whole
    (docs/training.md, "Improving a policy with corrections")."""

    __pydantic_config__ = STRICT

    parent_policy_id: RowId
    """The policy the person corrected (its task is the job's)."""
    dataset_version_id: RowId
    """The frozen dataset version of the corrected rollouts: of each demo with intervention
    flags only the steps the person drove count; a demo without flags (a take the person
    drove alone) counts whole."""
    base_dataset_version_id: RowId | None = None
    """The demonstrations aggregated with the corrections. None: the parent's own, that is
    the dataset version it was trained on, or for a policy improved before every version
    its lineage names (HG-DAgger keeps all the data of the rounds before); none at all for
    a policy trained without demos (PPO, TD3): then the corrections alone."""
    method: Annotated[str, one_of(*IMPROVE_METHODS)] = "bc"
    """"bc": behavioural cloning from scratch on the aggregate (HG-DAgger's own learner);
    "gail": the parent's network (a GAIL or BC policy) as GAIL's generator, trained on
    for `gail_timesteps` with the aggregate as the expert's data. "bc" is the default by
    measurement: as many framed shots, far fewer takeovers after (docs/training.md)."""
    seed: Seed = 0
    bc: BCConfig = field(default_factory=BCConfig)
    """The BC learner of method "bc" (its epochs, batch, network)."""
    gail_timesteps: Steps = 100_000
    """Method "gail": generator steps of the fine-tune. Every other setting of GAIL (envs,
    PPO, discriminator, selection) is the parent's own training job's (the defaults when
    that job is gone), without the BC warm start: the parent's network is the start. At
    least one PPO rollout (`TrainConfig.min_timesteps`, 2,048 with the defaults)."""
    eval: EvalConfig = field(default_factory=EvalConfig)
    """The new policy's evaluation, as a train job's."""
    torch_threads: TorchThreads = 1
    """As `TrainConfig.torch_threads`."""

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> ImproveConfig:
        """The config of a stored job; unknown keys are refused, missing ones default."""
        return cls(**values_from_json(cls, data, {"bc": BCConfig, "eval": EvalConfig}))

    def train_config(self, task: str, parent: TrainConfig | None = None, shot: str = "dolly_in") -> TrainConfig:
        """What the job trains with, as a train job's config: the learner's, the
        evaluation's and the new policy row's settings. "bc": BC with `bc`; "gail": the
        parent's training settings (`parent`: the config that trained it, None: the
        defaults) for `gail_timesteps` steps, with the generator's network shaped as the
        parent's and no warm start; `shot` is the parent's. Raises ValueError when the
        budget is too small."""
        common: dict[str, Any] = {
            "task": task,
            "shot": shot,
            "seed": self.seed,
            "dataset_version": self.dataset_version_id,
            "eval": self.eval,
            "torch_threads": self.torch_threads,
        }
        if self.method == "bc":
            return TrainConfig(algo="bc", total_timesteps=1, bc=self.bc, **common)  # BC counts epochs
        settings = parent if parent is not None else TrainConfig(algo="ppo", task=task)
        # The generator continues the parent's network, so it has the parent's shape: a BC
        # policy's is `bc.net_arch`, GAIL's generator's `ppo.net_arch`.
        net_arch = settings.bc.net_arch if settings.algo == "bc" else settings.ppo.net_arch
        return replace(
            settings,
            algo="gail",
            total_timesteps=self.gail_timesteps,
            ppo=replace(settings.ppo, net_arch=net_arch),
            gail=replace(settings.gail, bc_warm_start_epochs=0),
            **common,
        )


@cache
def _improve_config_adapter() -> TypeAdapter[ImproveConfig]:
    return TypeAdapter(ImproveConfig)


def validate_improve_config(data: dict[str, Any]) -> ImproveConfig:
    """The ImproveConfig of JSON-like `data`, checked strictly as a TrainConfig is
    (`app.jobs.fields.validate_strictly`: pydantic.ValidationError naming each bad field)."""
    return validate_strictly(_improve_config_adapter(), data)


# -- an improve job's request: its fields beside `config`, and its config -----------------

IMPROVE_BESIDE = {"parent_policy_id": "policy_id", "dataset_version_id": "dataset_version", "seed": "seed"}
"""An improve job's config fields that the request gives beside `config`, by their names there."""
IMPROVE_NEEDS = {"policy_id": "the policy to improve", "dataset_version": "the corrected rollouts' dataset version"}


def _improve_values(request: JobRequestBody) -> dict[str, Any]:
    return {
        **request.config,
        "parent_policy_id": request.policy_id,
        "dataset_version_id": request.dataset_version,
        "seed": request.seed,
    }


def request_errors(request: JobRequestBody) -> list[InitErrorDetails]:
    """The validation errors of an improve request, located from the request's root: the
    request's fields it takes no part of (its task is the parent's, `config.method` its
    learner), the ones it needs, and each bad field of its config."""
    errors = [
        request_error(
            (name,), f"an improve job takes no {name}: its task is the parent policy's, config.method its learner"
        )
        for name in ("algo", "task", "preset", "total_timesteps")
        if getattr(request, name) is not None
    ]
    errors += [
        request_error(("config", name), f"give {beside} beside config, not config.{name}")
        for name, beside in IMPROVE_BESIDE.items()
        if name in request.config
    ]
    errors += [
        request_error((name,), f"an improve job needs {name} ({what})")
        for name, what in IMPROVE_NEEDS.items()
        if getattr(request, name) is None
    ]
    if errors:
        return errors
    try:
        validate_improve_config(_improve_values(request))
    except ValidationError as invalid:
        beside = {name: (given,) for name, given in IMPROVE_BESIDE.items()}
        return [
            with_loc(item, beside.get(str(item["loc"][0]), ("config", *item["loc"])) if item["loc"] else ())
            for item in invalid.errors()
        ]
    return []


def improve_config(request: JobRequestBody) -> ImproveConfig:
    """The improve job's config, validated (pydantic.ValidationError, a ValueError, if not)."""
    return validate_improve_config(_improve_values(request))


def prepare(studio: Studio, request: JobRequestBody) -> dict[str, Any]:
    """The config the job stores, once `plan_improve` found it can train (NotFoundError:
    404, ConflictError: 409, ValueError: 422)."""
    improve = improve_config(request)
    plan_improve(studio, improve)
    return improve.to_json()


# -- checking an improve job against the library (the studio, then the worker) ----------

MAX_LINEAGE_DEPTH = 100
"""Improve jobs followed back to the train job whose settings a GAIL fine-tune continues
(a chain of rounds is short; this only bounds a corrupt one)."""


@dataclass(frozen=True)
class ImprovePlan:
    """What an improve job will train on and with, checked against the library."""

    parent: Policy
    train: TrainConfig
    """The learner's settings (`ImproveConfig.train_config`)."""
    base_version_ids: list[int]
    """The base dataset versions, aggregated with the corrections' version."""
    corrected_steps: int
    """Steps the corrections' version gives (from the demo rows: the person's steps)."""
    base_steps: int
    """Steps the base versions' demos give (those not in the corrections' version too)."""


def learned_steps(demo: Demo) -> int:
    """The steps of a demo that are expert labels: every step of a take the person drove
    alone, only the person's steps of a policy rollout (`intervention_share` of its
    length). HG-DAgger never learns from the steps the policy drove itself."""
    return demo.length if demo.intervention_share is None else takeover_steps(demo)


def takeover_steps(demo: Demo) -> int:
    """The steps of a policy's rollout that a person took over (`intervention_share` of its
    length); none for a take (a demo without intervention flags)."""
    if demo.intervention_share is None:
        return 0
    return round(demo.intervention_share * demo.length)


def parent_version_ids(parent: Policy) -> list[int]:
    """The parent's own demonstrations: every dataset version its lineage names (an
    improved policy: the rounds before), else the version it was trained on, else none."""
    if parent.lineage:
        return [int(v) for v in parent.lineage.get("dataset_version_ids", [])]
    return [parent.dataset_version_id] if parent.dataset_version_id is not None else []


def training_config_of(studio: Studio, policy: Policy, depth: int = 0) -> TrainConfig | None:
    """The settings `policy` was trained with: its train job's config, or for an improved
    policy what its improve job derived (following the parents back); None when the job is
    gone or its stored config no longer reads."""
    if policy.job_id is None or depth > MAX_LINEAGE_DEPTH:
        return None
    try:
        job = JobQueue(studio.db).get(policy.job_id)
        if job.kind == JobKind.train.value:
            return TrainConfig.from_json(job.config)
        if job.kind == JobKind.improve.value:
            improve = ImproveConfig.from_json(job.config)
            grandparent = studio.policies.get(improve.parent_policy_id)
            return improve.train_config(policy.task, training_config_of(studio, grandparent, depth + 1), policy.shot)
    except (JobNotFoundError, PolicyNotFoundError, ValueError, TypeError):
        return None
    return None


def _demos_of_task(studio: Studio, version_id: int, task: str, role: str, shot: str) -> list[Demo]:
    version = studio.datasets.version(version_id)  # NotFoundError: 404
    demos = studio.datasets.demos_of(version)
    tasks = sorted({d.task for d in demos})
    if tasks and tasks != [task]:
        raise ConflictError(f"{role} dataset version {version_id} holds {'/'.join(tasks)} demos, not {task}")
    shots = sorted({d.shot for d in demos})
    if shots and shots != [shot]:
        raise ConflictError(f"{role} dataset version {version_id} holds {'/'.join(shots)} shots, not {shot}")
    return demos


def plan_improve(studio: Studio, config: ImproveConfig) -> ImprovePlan:
    """Check `config` against the library. An unknown policy or dataset version raises
    NotFoundError (404); a dataset of another task ConflictError (409, as for train jobs);
    anything else that cannot train (a GAIL fine-tune of a PPO policy, a budget too small,
    corrections without a takeover) ValueError (422)."""
    try:
        parent = studio.policies.get(config.parent_policy_id)
    except PolicyNotFoundError as error:
        raise NotFoundError(str(error)) from None
    if parent.task not in TASKS:
        raise ValueError(f"policy {parent.id} is of task {parent.task!r}; only base and full policies can be improved")
    if config.method == "gail" and parent.algo not in IMPROVABLE_ALGOS:
        raise ValueError(
            f"policy {parent.id} is a {parent.algo} policy: GAIL continues only a GAIL or BC policy's network; "
            'use method "bc" (trains from scratch on the aggregate)'
        )
    corrections = _demos_of_task(studio, config.dataset_version_id, parent.task, "the corrections'", parent.shot)
    # HG-DAgger learns from takeovers: a version of takes alone (no intervention data) or
    # of rollouts nobody took over would retrain on the base and call it improved.
    if not any(takeover_steps(d) for d in corrections):
        raise ValueError(
            f"dataset version {config.dataset_version_id} holds no correction: no rollout of a policy that a "
            "person took over (takes a person drove alone can be the base: config.base_dataset_version_id)"
        )
    corrected_steps = sum(learned_steps(d) for d in corrections)
    if config.base_dataset_version_id is not None:
        base_ids = [config.base_dataset_version_id]
    else:
        base_ids = [v for v in parent_version_ids(parent) if v != config.dataset_version_id]
    seen = {d.id for d in corrections}
    base_steps = 0
    for version_id in base_ids:
        for demo in _demos_of_task(studio, version_id, parent.task, "the base", parent.shot):
            if demo.id not in seen:  # a demo in two versions counts once
                seen.add(demo.id)
                base_steps += learned_steps(demo)
    try:
        train = config.train_config(parent.task, training_config_of(studio, parent), parent.shot)
    except ValueError as error:  # the fine-tune's budget, against the parent's settings
        raise ValueError(f"config.gail_timesteps: {error}") from None
    if train.algo == "gail" and corrected_steps + base_steps < train.gail.demo_batch_size:
        raise ValueError(
            f"GAIL needs at least {train.gail.demo_batch_size} expert transitions (gail.demo_batch_size of the "
            f"parent's training); the corrections and the base give {corrected_steps + base_steps}"
        )
    return ImprovePlan(parent, train, base_ids, corrected_steps, base_steps)


# -- what the Policies page offers to improve a policy with -----------------------------


class CorrectionDataset(SQLModel):
    """A dataset's newest version, as a candidate for improving a policy with."""

    dataset_id: int
    name: str
    version_id: int
    version: int
    created_at: datetime
    """When the version was made."""
    demo_count: int
    corrected_demos: int
    """Policy rollouts a person took over at least once."""
    corrected_demos_of_policy: int
    """Of those, the rollouts of the policy asked about."""
    corrected_steps: int
    """Steps an improve job would learn from this version (`learned_steps`)."""


def correction_datasets(studio: Studio, policy: Policy) -> list[CorrectionDataset]:
    """Every dataset whose newest version holds demos of the policy's task only, newest
    version first, with what it holds of corrections."""
    found = []
    public, _ = studio.datasets.page(limit=10_000)
    for dataset in public:
        if dataset.tasks != [policy.task]:
            continue
        version: DatasetVersion = studio.datasets.version(dataset.version_id)
        try:
            demos = studio.datasets.demos_of(version)
        except ConflictError:  # its demos changed since it was made: it cannot train
            continue
        corrected = [d for d in demos if (d.intervention_share or 0) > 0]
        found.append(
            CorrectionDataset(
                dataset_id=dataset.id,
                name=dataset.name,
                version_id=dataset.version_id,
                version=dataset.version,
                created_at=version.created_at,
                demo_count=dataset.demo_count,
                corrected_demos=len(corrected),
                corrected_demos_of_policy=sum(d.policy_id == policy.id for d in corrected),
                corrected_steps=sum(learned_steps(d) for d in demos),
            )
        )
    return sorted(found, key=lambda d: (d.created_at, d.version_id), reverse=True)
