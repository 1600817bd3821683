"""Sweeps on Ray: every train or eval job of a studio's queue as one Ray task.

`dolly experiment paper ... --ray ADDRESS` queues its runs as usual, then works the queue
here instead of with local `dolly worker` processes. The cluster needs no shared
filesystem and no access to the studio's database:

- the driver (this process) claims each queued job, and ships what it needs with it:
  the job's stored config and, for GAIL and BC, the dataset version's demonstrations
  (put in Ray's object store once per version, however many trials read them);
- the task (`run_trial`, on any node) builds a scratch studio in a temporary folder,
  adds the demos and a dataset version of them, submits the same config and runs it
  with `worker.runner.Worker.run_job`: the code path of every `dolly worker` job
  (training, ONNX export and parity check, evaluation), failures included;
- it returns a `TrialOutcome`: the job's status and error, its learning curve and log,
  and for a train job the policy's metrics and artifact files (bytes);
- the driver records all of it on the studio's own job (metrics, log, outcome) and
  registers the policy, so the experiment's report reads exactly what a local run leaves.

Ray is imported only here, and only when asked for (`pip install 'dolly-studio[ray]'`).
"""

from __future__ import annotations

import hashlib
import os
import socket
import tempfile
import time
from dataclasses import dataclass
from datetime import timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.jobs.fields import DEMO_ALGOS
from app.jobs.queue import JobConflictError, JobQueue
from app.jobs.train import TrainConfig
from app.library.demo_files import Demonstration
from app.library.policies import PolicyRegistry
from app.models import Job, JobKind, JobStatus, utc_now
from app.studio import Studio

if TYPE_CHECKING:
    from types import ModuleType

    from worker.runner import Worker

RAY_MISSING = "--ray needs Ray, an optional extra: pip install 'dolly-studio[ray]'"

HEARTBEAT_S = 2.0
"""How often the driver refreshes the heartbeat of the jobs it has on Ray (and sees a cancel)."""


class RayUnavailableError(RuntimeError):
    """Ray is not installed, or the cluster at the address cannot be reached."""


@dataclass(frozen=True)
class RaySweepConfig:
    """Where and how the trials run; it changes nothing in their results."""

    address: str = "local"
    """What `ray.init` takes: "local" (start a Ray instance on this machine for the sweep),
    "auto" (the running cluster named by RAY_ADDRESS, or the one started on this machine),
    "ray://HOST:10001" (Ray Client, from outside the cluster) or "HOST:6379" (the head's
    GCS, from a machine of the cluster)."""
    cpus_per_trial: int = 1
    """CPUs each trial asks Ray for (`num_cpus`); the experiment sets its torch threads to
    match, unless `--set torch_threads=N` says otherwise."""
    ship_code: bool = False
    """Upload this checkout's `app`, `worker` and `robot` packages with the job (Ray's
    runtime_env `py_modules`), for nodes that have dolly's dependencies but not its code
    (or an older copy of it)."""
    connect_timeout_s: float = 5.0
    """How long to wait for a concrete address to answer before giving up (Ray itself
    waits about a minute, retrying, before it reports an unreachable GCS)."""


@dataclass(frozen=True)
class DemoPayload:
    """One demo of a dataset version, as the task adds it to its scratch library."""

    demonstration: Demonstration
    task: str
    start: str
    operator: str
    source: str


@dataclass(frozen=True)
class ArtifactPayload:
    """One of a trained policy's files (`model.zip`, `policy.onnx`, `contract.json`)."""

    file: str
    content: bytes
    sha256: str
    """Of `content`, as the trial's registry recorded it: checked again on arrival."""


@dataclass(frozen=True)
class TrialOutcome:
    """What a trial sends back: everything the studio's job and registry need."""

    status: str
    """The job's final status in the scratch studio: succeeded, failed or cancelled."""
    error: str | None
    """The readable error of a failed job (`ValueError: ...`), as a worker stores it."""
    metrics: list[tuple[int, dict[str, float]]]
    """The learning curve: (timesteps, values) per report, in order."""
    logs: list[tuple[str, str]]
    """The job's log: (level, message); a failure's traceback is among them."""
    duration_s: float
    """From the claim to the end of the job, on the node's clock."""
    node: str
    """The host name of the node that ran it."""
    job_artifacts: dict[str, Any]
    """The job's artifacts (an eval job's `metrics`)."""
    policy_metrics: dict[str, Any] | None = None
    """A train job's evaluation, as its registry row holds it."""
    policy_files: dict[str, ArtifactPayload] | None = None
    """A train job's artifacts by name (`model`, `onnx`, `contract`)."""


# -- connecting ------------------------------------------------------------------------


def import_ray() -> ModuleType:
    try:
        import ray
    except ImportError:
        raise RayUnavailableError(RAY_MISSING) from None
    return ray


def _host_port(address: str) -> tuple[str, int] | None:
    """The host and port of a concrete address ("ray://h:10001", "h:6379", "[::1]:6379")."""
    bare = address.removeprefix("ray://").rstrip("/")
    host, separator, port = bare.rpartition(":")
    if not separator or not port.isdigit():
        return None
    return host.strip("[]") or "127.0.0.1", int(port)


def connect(config: RaySweepConfig) -> bool:
    """Connect to (or start) Ray; True when this call did, so the caller shuts it down.

    A process already connected (a test's `ray.init(num_cpus=2)`, a notebook) is used as
    it is. A concrete address that does not answer within `connect_timeout_s` raises
    RayUnavailableError at once, as does "auto" with no cluster to find.
    """
    ray = import_ray()
    if ray.is_initialized():
        return False
    target = _host_port(config.address)
    if target is not None:
        try:
            socket.create_connection(target, timeout=config.connect_timeout_s).close()
        except OSError as error:
            raise RayUnavailableError(
                f"no Ray cluster answers at {config.address} ({error}); start one with `ray start --head` "
                "or give --ray local to start one here"
            ) from None
    runtime_env: dict[str, Any] = {}
    if config.ship_code:
        import app
        import robot
        import worker

        runtime_env["py_modules"] = [app, worker, robot]
    try:
        ray.init(address=config.address, runtime_env=runtime_env or None)
    except (ConnectionError, ray.exceptions.AuthenticationError) as error:
        # Ray's message ends with the reason (its cause's text is a whole traceback).
        reason = str(error.__cause__ or error).strip().splitlines()[-1]
        if "InvalidAuthToken" in reason or isinstance(error, ray.exceptions.AuthenticationError):
            reason += (
                " -- the cluster uses token authentication: run with RAY_AUTH_MODE=token and its token "
                "(~/.ray/auth_token from the head, or RAY_AUTH_TOKEN)"
            )
        raise RayUnavailableError(f"cannot connect to Ray at {config.address}: {reason}") from None
    return True


def disconnect() -> None:
    import_ray().shutdown()


# -- the task: one trial in a scratch studio ---------------------------------------------


def run_trial(
    kind: str, job_config: dict[str, Any], demos: list[DemoPayload] | None, studio_job_id: int
) -> TrialOutcome:
    """Run one job as a `dolly worker` would, in a scratch studio of a temporary folder.

    `job_config` is the studio's stored config; for GAIL and BC its dataset version is
    replaced by the scratch one built from `demos` (the same demos, in the same order).
    """
    from app.core.config import Settings
    from app.library.datasets import DatasetCreate
    from app.models import DemoSource
    from worker.runner import Worker

    node = socket.gethostname()
    with tempfile.TemporaryDirectory(prefix="dolly-trial-") as scratch:
        data = Path(scratch) / "data"
        # Everything pinned to the folder: no .env, and neither the database nor the storage
        # of the node's environment (the driver stores what comes back in the studio's own).
        # `_env_file` is pydantic-settings' own init option, unknown to mypy's view of Settings.
        database_url = f"sqlite:///{(data / 'studio.db').as_posix()}"
        settings = Settings(  # type: ignore[call-arg]
            _env_file=None, data_dir=data, database_url=database_url, storage_url=None
        )
        runner = Worker(settings, worker_id=f"ray {node}:{os.getpid()}, studio job {studio_job_id}")
        try:
            config = dict(job_config)
            if demos is not None:
                ids = []
                for payload in demos:
                    demo = runner.studio.library.add(
                        payload.demonstration,
                        payload.task,
                        start=payload.start,
                        operator=payload.operator,
                        source=DemoSource(payload.source),
                    )
                    assert demo.id is not None
                    ids.append(demo.id)
                _, version = runner.studio.datasets.create(DatasetCreate(name="trial", demo_ids=ids))
                config["dataset_version"] = version.id
            queued = runner.queue.submit(JobKind(kind), config)
            job = runner.queue.claim(runner.worker_id)
            assert job is not None and job.id is not None and job.id == queued.id  # the scratch queue's only job
            started = time.monotonic()
            runner.run_job(job)
            return _outcome(runner, job.id, time.monotonic() - started, node)
        finally:
            runner.close()


def _outcome(runner: Worker, job_id: int, duration_s: float, node: str) -> TrialOutcome:
    queue, registry = runner.queue, runner.registry
    job = queue.get(job_id)
    outcome: dict[str, Any] = {}
    if job.status == JobStatus.succeeded.value and job.policy_id is not None:
        policy = registry.get(job.policy_id)
        files = {}
        for name, entry in policy.artifacts.items():
            content = registry.read_artifact(job.policy_id, name)
            files[name] = ArtifactPayload(file=entry["file"], content=content, sha256=entry["sha256"])
        outcome = {"policy_metrics": policy.metrics, "policy_files": files}
    return TrialOutcome(
        status=job.status,
        error=job.error,
        metrics=[(m.timesteps, dict(m.values)) for m in queue.metrics(job_id)],
        logs=[(line.level, line.message) for line in queue.logs(job_id)],
        duration_s=duration_s,
        node=node,
        job_artifacts=dict(job.artifacts),
        **outcome,
    )


# -- the driver: claim, ship, record ------------------------------------------------------


def run_with_ray(studio: Studio, config: RaySweepConfig, heartbeat_s: float = HEARTBEAT_S) -> None:
    """Work the studio's queue of train and eval jobs as Ray tasks until it is empty.

    The counterpart of `worker.experiments.run_with_workers`; `connect` first. Each job
    is claimed (so it shows as running, worker `ray:ADDRESS`) and heartbeated while on
    Ray; a cancel from the API cancels its task. Ctrl-C cancels every task still on Ray
    and marks its job cancelled.
    """
    ray = import_ray()
    queue, registry = JobQueue(studio.db), studio.policies
    worker_id = f"ray:{config.address}"
    trial = ray.remote(num_cpus=config.cpus_per_trial)(run_trial)
    demo_refs: dict[int, Any] = {}
    pending: dict[Any, Job] = {}
    cancelled: set[Any] = set()
    try:
        while (job := queue.claim(worker_id, kinds=[JobKind.train.value, JobKind.eval.value])) is not None:
            assert job.id is not None
            if job.kind == JobKind.eval.value and job.config.get("policy_id") is not None:
                queue.fail(job.id, "evaluating a registered policy is not supported on Ray: run a `dolly worker`")
                continue
            demos = None
            version = job.config.get("dataset_version")
            if job.kind == JobKind.train.value and job.config.get("algo") in DEMO_ALGOS and version is not None:
                if version not in demo_refs:
                    demo_refs[version] = ray.put(demo_payloads(studio, int(version)))
                demos = demo_refs[version]
            pending[trial.remote(job.kind, job.config, demos, job.id)] = job
            queue.log(job.id, f"sent to Ray at {config.address} ({config.cpus_per_trial} CPUs)")
        print(f"{len(pending)} trials on Ray at {config.address}, CPUs per trial: {config.cpus_per_trial}", flush=True)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=heartbeat_s)
            for ref in ready:
                _record(ray, studio, queue, registry, pending.pop(ref), ref, ref in cancelled)
            for ref, job in list(pending.items()):
                assert job.id is not None
                try:
                    if queue.heartbeat(job.id, worker_id) and ref not in cancelled:
                        # The user cancelled. force: the task's worker process is ended, so
                        # nothing of the trial (its heartbeat thread, its scratch folder) lingers.
                        ray.cancel(ref, force=True)
                        cancelled.add(ref)
                except JobConflictError:
                    ray.cancel(ref, force=True)  # someone else holds the job now
                    pending.pop(ref)
    except BaseException:
        for ref, job in pending.items():
            assert job.id is not None
            ray.cancel(ref, force=True)
            queue.mark_cancelled(job.id)
        raise


def demo_payloads(studio: Studio, version_id: int) -> list[DemoPayload]:
    """A dataset version's demos, as a trial rebuilds them (in the version's order)."""
    version = studio.datasets.version(version_id)
    return [
        DemoPayload(studio.library.load(demo), demo.task, demo.start, demo.operator, demo.source)
        for demo in studio.datasets.demos_of(version)
    ]


def _record(
    ray: Any, studio: Studio, queue: JobQueue, registry: PolicyRegistry, job: Job, ref: Any, cancelled: bool
) -> None:
    """Put a finished trial on the studio's job: curve, log, policy, outcome."""
    assert job.id is not None
    what = f"{job.config['algo']} seed {job.config['seed']}" if job.kind == JobKind.train.value else "evaluation"
    label = f"job {job.id} ({what})"
    try:
        outcome: TrialOutcome = ray.get(ref)
    except ray.exceptions.RayError as error:
        if cancelled or isinstance(error, ray.exceptions.TaskCancelledError):
            queue.mark_cancelled(job.id)
            print(f"{label}: cancelled", flush=True)
            return
        # The task itself broke (its node died, the scratch studio failed, the code is missing there).
        cause = getattr(error, "cause", None)
        detail = f"{type(cause).__name__}: {cause}" if isinstance(cause, BaseException) else str(error)
        queue.log(job.id, f"the Ray task failed: {error}", level="error")
        queue.fail(job.id, f"on Ray: {detail}")
        print(f"{label}: failed on Ray: {detail}", flush=True)
        return
    total = max(1, int(job.config.get("total_timesteps") or 1))
    for timesteps, values in outcome.metrics:
        queue.report(job.id, timesteps, min(1.0, timesteps / total), values)
    for level, message in outcome.logs:
        queue.log(job.id, f"[ray {outcome.node}] {message}", level)
    if outcome.job_artifacts:
        queue.set_artifacts(job.id, **outcome.job_artifacts)
    if outcome.status == JobStatus.succeeded.value:
        try:
            policy_id = register_policy(registry, job, outcome) if outcome.policy_files is not None else None
        except Exception as error:
            queue.fail(job.id, error)
            print(f"{label}: failed to register its policy: {error}", flush=True)
            return
        queue.succeed(job.id, policy_id=policy_id)
        what = f", policy {policy_id}" if policy_id is not None else ""
        print(f"{label}: succeeded{what} ({outcome.duration_s:.0f} s on {outcome.node})", flush=True)
    elif outcome.status == JobStatus.cancelled.value:
        queue.mark_cancelled(job.id)
        print(f"{label}: cancelled", flush=True)
    else:
        queue.fail(job.id, outcome.error or f"the trial ended {outcome.status}")
        print(f"{label}: failed: {outcome.error}", flush=True)
    # The job ran for the trial's duration, not since the driver claimed it (trials wait
    # their turn for CPUs); measured on the node's clock, laid on the driver's.
    finished = queue.get(job.id).finished_at or utc_now()
    studio.db.update(Job, job.id, {"started_at": finished - timedelta(seconds=outcome.duration_s)})


def register_policy(registry: PolicyRegistry, job: Job, outcome: TrialOutcome) -> int:
    """Register a trial's policy as `worker.jobs.run_train` does, from the shipped files:
    a row, the files put in the studio's storage, their names and sha256s on the row."""
    from worker.export import make_contract, write_contract

    assert outcome.policy_files is not None and job.id is not None
    config = TrainConfig.from_json(job.config)
    policy = registry.create(job_id=job.id, **config.policy_fields())
    assert policy.id is not None
    try:
        with tempfile.TemporaryDirectory(prefix=f"dolly-policy-{policy.id}-") as scratch:
            paths: dict[str, Path] = {}
            for name, shipped in outcome.policy_files.items():
                if hashlib.sha256(shipped.content).hexdigest() != shipped.sha256:
                    raise RuntimeError(f"the {name} file changed on its way from the Ray task (sha256 mismatch)")
                paths[name] = Path(scratch) / shipped.file
                paths[name].write_bytes(shipped.content)
            # The contract names the policy's id, which was the scratch registry's: write it for this one.
            paths["contract"] = write_contract(
                make_contract(config.task, config.algo, policy.id, paths["onnx"]), paths["contract"]
            )
            artifacts = registry.store_artifacts(policy.id, paths)
        registry.update(policy.id, metrics=outcome.policy_metrics or {}, artifacts=artifacts)
    except BaseException:
        registry.delete(policy.id)  # no half-made policy in the registry
        try:
            registry.delete_artifacts(policy.id)
        except Exception as cleanup:  # an unreachable store must not hide why the registration failed
            print(f"could not remove the artifacts of policy {policy.id}: {cleanup}", flush=True)
        raise
    return policy.id
