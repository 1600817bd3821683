"""Train jobs: a learner (GAIL, PPO, BC, TD3) on a task and shot, then the policy exported,
checked, evaluated and registered (worker.jobs runs it).

This module holds the kind's whole contract, in the order a request meets it: the config
(`TrainConfig`, a frozen dataclass with a docstring per field, stored as JSON with the
job so that it can be run again from its row alone), its validation (`request_errors`:
every field against its type and range, strictly, then the config's own rules, each
error named by its path from the request's root) and its submission (`prepare`: the
dataset version checked against the library; `app.jobs.submit` queues every kind). The
learners' parts (`app.jobs.learners`), the evaluation and the selection
(`app.jobs.scoring`) are shared with the other kinds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from functools import cache
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import Field, TypeAdapter, ValidationError
from pydantic_core import InitErrorDetails

from app.jobs.fields import (
    ALGOS,
    DEMO_ALGOS,
    DYNAMICS,
    STRICT,
    TASKS,
    RowId,
    Seed,
    Shot,
    StartSpec,
    Steps,
    TaskName,
    TorchThreads,
    one_of,
    validate_strictly,
    values_from_json,
)
from app.jobs.learners import BCConfig, GAILConfig, PPOConfig, TD3Config, rollout_steps
from app.jobs.request import JobRequestBody, request_error, with_loc
from app.jobs.scoring import EvalConfig, SelectionConfig
from app.library.errors import ConflictError

if TYPE_CHECKING:  # the worker's learners read the config: they need not load the library
    from app.studio import Studio

VEC_ENVS = ("auto", "batched", "dummy", "subproc")
MAX_BATCHED_ENVS = 1024
MAX_SINGLE_ENVS = 64
TRAIN_PRESETS: dict[str, dict[str, Any]] = {
    "quick": {"total_timesteps": 200_000},
    "paper": {"total_timesteps": 1_000_000},
}
"""The UI's one-click presets (the paper's runs three seeds of these)."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training job needs."""

    __pydantic_config__ = STRICT

    algo: Annotated[str, one_of(*ALGOS)]
    """gail | ppo | bc | td3"""
    task: TaskName
    """base | full"""
    shot: Shot = "dolly_in"
    """The move it learns (robot.shots: dolly_in, dolly_out, truck_left, truck_right, arc,
    follow); the demonstrations must be of it. Trucks and the arc need Full control."""
    total_timesteps: Steps = 1_000_000
    """Env steps (for BC, which steps no env, the epoch budget is `bc.n_epochs`)."""
    seed: Seed = 0
    dataset_version: RowId | None = None
    """The dataset version of the demonstrations (GAIL and BC)."""
    n_envs: Annotated[int, Field(ge=1, le=MAX_BATCHED_ENVS)] = 8
    """Envs stepped side by side: up to 1,024 in the batched env (arrays), 64 in the
    others (each a simulator in memory, or a process). 8, the paper's setting, keeps the
    rollouts of 256 steps per env that PPO learns Full control with; 64 runs GAIL on Base
    1.4x faster at the same results (docs/benchmarks.md)."""
    vec_env: Annotated[str, one_of(*VEC_ENVS)] = "auto"
    """auto | batched | dummy | subproc. "auto" is "batched" for the kinematic dynamics
    (robot.envs.vec_env: N robots in one compiled step, ~20x a loop of single envs) and
    "dummy" for bullet; "subproc" (a process per env) pays off only with bullet."""
    torch_threads: TorchThreads = 1
    """Threads of the network updates. One: these 64 x 64 networks on minibatches of 64
    train faster on one thread than on two (docs/benchmarks.md), and two workers then
    share two cores without contention."""
    dynamics: Annotated[str, one_of(*DYNAMICS)] = "kinematic"
    start: StartSpec = "random"
    """Start spec of the training envs (robot.starts)."""
    checkpoint_every: Steps = 50_000
    """Steps between checkpoints; a resumed job continues from the last one."""
    report_every: Steps = 2_048
    """Steps between progress and metric reports."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    gail: GAILConfig = field(default_factory=GAILConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    eval: EvalConfig = field(default_factory=EvalConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"unknown algo {self.algo!r}; choose one of {', '.join(ALGOS)}")
        if self.task not in TASKS:
            raise ValueError(f"unknown task {self.task!r}; choose base or full")
        from robot.shots import get_shot

        get_shot(self.shot).validate_task(self.task)
        if self.total_timesteps < 1:
            raise ValueError("total_timesteps must be at least 1")
        if self.algo in DEMO_ALGOS and self.dataset_version is None:
            raise ValueError(f"{self.algo} learns from demonstrations: give a dataset_version")
        if self.n_envs < 1 or self.vec_env not in VEC_ENVS:
            raise ValueError(f"n_envs must be at least 1 and vec_env one of {', '.join(VEC_ENVS)}")
        if self.vec_env == "batched" and self.dynamics != "kinematic":
            raise ValueError("the batched env has the kinematic dynamics only: use vec_env dummy or subproc")
        if self.env_kind != "batched" and self.n_envs > MAX_SINGLE_ENVS:
            raise ValueError(f"n_envs is at most {MAX_SINGLE_ENVS} with {self.env_kind} envs")
        if self.total_timesteps < self.min_timesteps:
            raise ValueError(self.budget_rule)

    @property
    def min_timesteps(self) -> int:
        """The smallest `total_timesteps` that trains at all. PPO (and GAIL, whose generator
        it is) learns from whole rollouts, and GAIL's loop runs whole rounds of one: a
        budget short of one rollout would train nothing. TD3 only fills its replay buffer
        for `td3.learning_starts` steps, then learns after each collection of
        `td3.train_freq` steps of every env. BC counts epochs (`bc.n_epochs`), not steps.
        The Train form computes the same (frontend/src/training/jobRequests.ts)."""
        if self.algo in ("gail", "ppo"):
            return rollout_steps(self.ppo, self.n_envs) * self.n_envs
        if self.algo == "td3":
            return self.td3.learning_starts + self.td3.train_freq * self.n_envs
        return 1

    @property
    def budget_rule(self) -> str:
        """Why `min_timesteps` is what it is, in one sentence a person can act on."""
        minimum, envs = self.min_timesteps, self.n_envs
        rollout = f"{envs} envs x {rollout_steps(self.ppo, envs):,} steps"
        if self.algo == "gail":
            return f"GAIL needs at least {minimum:,} steps: it trains in rounds of one PPO rollout ({rollout})"
        if self.algo == "ppo":
            return f"PPO needs at least {minimum:,} steps: it learns from whole rollouts ({rollout})"
        if self.algo == "td3":
            return (
                f"TD3 needs at least {minimum:,} steps: it starts learning after {self.td3.learning_starts:,} "
                f"(td3.learning_starts), then every {self.td3.train_freq * envs:,} ({envs} envs x "
                f"{self.td3.train_freq} steps)"
            )
        return "BC trains for bc.n_epochs epochs, whatever the steps"

    @property
    def task_config(self) -> Any:
        """The `robot.config.TaskConfig` of the shot (its targets, for the envs and scores)."""
        from robot.shots import shot_config

        return shot_config(self.shot)

    @property
    def env_kind(self) -> str:
        """The vectorised env the learners build: `vec_env` with "auto" decided."""
        if self.vec_env != "auto":
            return self.vec_env
        return "batched" if self.dynamics == "kinematic" else "dummy"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrainConfig:
        """The config of a stored job; unknown keys are refused, missing ones default."""
        nested = {
            "ppo": PPOConfig,
            "gail": GAILConfig,
            "bc": BCConfig,
            "td3": TD3Config,
            "eval": EvalConfig,
            "selection": SelectionConfig,
        }
        return cls(**values_from_json(cls, data, nested))

    def policy_fields(self) -> dict[str, Any]:
        """The registry row's description of a policy this config trains (`PolicyRegistry.create`)."""
        return {
            "algo": self.algo,
            "task": self.task,
            "shot": self.shot,
            "dataset_version_id": self.dataset_version,
            "seed": self.seed,
            "total_timesteps": self.total_timesteps,
        }

    def with_overrides(self, **changes: Any) -> TrainConfig:
        return replace(self, **changes)


@cache
def _train_config_adapter() -> TypeAdapter[TrainConfig]:
    return TypeAdapter(TrainConfig)


def validate_train_config(data: dict[str, Any]) -> TrainConfig:
    """The TrainConfig of JSON-like `data` (nested parts as objects), checked strictly
    (`app.jobs.fields.validate_strictly`: pydantic.ValidationError naming each bad field by
    its path, the checks of `__post_init__` at the config's root)."""
    return validate_strictly(_train_config_adapter(), data)


def train_errors(values: dict[str, Any]) -> ValidationError | None:
    """What is wrong with a train config's `values`, or None (an experiment checks its
    runs' overrides with this too)."""
    try:
        validate_train_config(values)
    except ValidationError as error:
        return error
    return None


# -- a train job's request: its checks and its submission -------------------------------

REQUEST_FIELDS = ("algo", "task", "seed", "dataset_version")
"""The config fields a train request gives beside `config` (and `total_timesteps`, when given)."""


def beside_config(request: JobRequestBody) -> tuple[str, ...]:
    """The config fields `request` gives beside `config`: REQUEST_FIELDS, and `total_timesteps`
    when it is given (else `config` may hold it, over a preset's)."""
    return (*REQUEST_FIELDS, "total_timesteps") if request.total_timesteps is not None else REQUEST_FIELDS


def _train_values(request: JobRequestBody) -> dict[str, Any]:
    values: dict[str, Any] = {**request.config}
    if request.preset is not None:
        values = {**TRAIN_PRESETS[request.preset], **values}
    values.update({name: getattr(request, name) for name in REQUEST_FIELDS})
    if request.total_timesteps is not None:
        values["total_timesteps"] = request.total_timesteps
    return values


def request_errors(request: JobRequestBody) -> list[InitErrorDetails]:
    """The validation errors of a train request, located from the request's root: a field
    given beside `config`, or the whole config (`__post_init__`'s checks), at the root;
    any other inside `config`."""
    if request.algo is None or request.task is None:
        return [
            request_error((name,), "a train job needs algo and task", "missing")
            for name in ("algo", "task")
            if getattr(request, name) is None
        ]
    # The request's own fields win over `config`'s: one there too would be dropped unread.
    twice = [name for name in beside_config(request) if name in request.config]
    if twice:
        return [request_error(("config", name), f"give {name} beside config, not config.{name}") for name in twice]
    error = train_errors(_train_values(request))
    if error is None:
        return []
    beside = beside_config(request)
    return [
        with_loc(item, item["loc"] if not item["loc"] or item["loc"][0] in beside else ("config", *item["loc"]))
        for item in error.errors()
    ]


def train_config(request: JobRequestBody) -> TrainConfig:
    """The train job's config, validated (pydantic.ValidationError, a ValueError, if not)."""
    if request.algo is None or request.task is None:
        raise ValueError("a train job needs algo and task")
    return validate_train_config(_train_values(request))


def prepare(studio: Studio, request: JobRequestBody) -> dict[str, Any]:
    """The config the job stores, once its dataset version is checked against the library
    (a GAIL or BC job's must hold demos of its task and shot alone; `app.jobs.submit`
    queues it). NotFoundError: 404; ConflictError: 409."""
    config = train_config(request)
    if config.algo in DEMO_ALGOS:
        assert config.dataset_version is not None
        version = studio.datasets.version(config.dataset_version)  # NotFoundError: 404
        demos = studio.datasets.demos_of(version)
        tasks = sorted({d.task for d in demos})
        if tasks != [config.task]:
            raise ConflictError(f"dataset version {version.id} holds {'/'.join(tasks)} demos, not {config.task}")
        shots = sorted({d.shot for d in demos})
        if shots != [config.shot]:
            raise ConflictError(
                f"dataset version {version.id} holds {'/'.join(shots)} shots, not {config.shot}: "
                f'train on demos of one shot, and give it as config "shot"'
            )
    elif config.dataset_version is not None:
        studio.datasets.version(config.dataset_version)
    return config.to_json()
