"""Robot runs: a row per run, and a file per run with its per-step series, real and sim.

The file, `runs/run-<id:06d>.json` in the studio's storage (`app.core.storage`), holds

    {"format": 1, "run_id": 7, "sim_outcome": "success" | null,
     "real": {"t": [...], "x": [...], "y": [...], "area": [...], "visible": [...],
              "pose_x": [...], "pose_y": [...], "yaw": [...], "pan": [...], "tilt": [...],
              "reward": [...], "action": [[...], ...], "driver": [...], "inference_ms": [...],
              "loop_ms": [...]},
     "sim":  {the same keys but `action`, `driver`, `inference_ms` and `loop_ms`}}

one entry per control step: framing in the paper's units (frame 120 x 80, area in
percent), pose in metres and radians in the world frame (subject at the origin), `t`
in seconds since the start. The sim series is the twin's episode (`app.robots.shadow`):
it may be shorter or longer than the real one, and the two are compared over their
common prefix (`app.robots.sim2real`). The file is replaced atomically (in a folder: a
temporary file, fsync, rename; in S3: one PUT), at least once a second while the run
is in progress and once at its end, so that a killed server loses at most the last
second of a run. `driver` says who chose each real step's action: `policy`, or `operator`
while someone took over (`app.robots.takeover`); files from before takeovers lack it.
"""

from __future__ import annotations

import json
from typing import Any

from pydantic import BaseModel
from sqlalchemy import func
from sqlmodel import col, select

from app.core.db import Database
from app.core.storage import Storage, StorageKeyError
from app.library.demos import NotFoundError
from app.models import Run, RunStatus, utc_now
from robot.agent.protocol import Telemetry

SERIES_FORMAT = 1
SAMPLE_FIELDS = ("t", "x", "y", "area", "visible", "pose_x", "pose_y", "yaw", "pan", "tilt", "reward")
REAL_ONLY_FIELDS = ("action", "driver", "inference_ms", "loop_ms")
INTERRUPTED_REASON = "the studio stopped during the run; its series hold what was saved until then"


class RunNotFoundError(NotFoundError):
    """No such run: the API answers 404."""


class StepSample(BaseModel):
    """One control step of a run, real or sim, as the series and the live feed keep it."""

    t: float
    """Seconds since the run started."""
    x: float
    """Subject's bounding-box centre in frame units, 0 (left) to 120 (right); 0 when unseen."""
    y: float
    """0 (top) to 80 (bottom); 0 when unseen."""
    area: float
    """Bounding box as a percent of the frame."""
    visible: bool
    pose_x: float
    """Robot position, metres (world frame, subject at the origin)."""
    pose_y: float
    yaw: float
    """Heading, radians."""
    pan: float
    """Turret angles, radians."""
    tilt: float
    reward: float
    """This step's handcrafted reward."""

    @classmethod
    def from_telemetry(cls, telemetry: Telemetry) -> StepSample:
        framing, pose = telemetry.framing, telemetry.pose
        return cls(
            t=telemetry.t,
            x=framing.x,
            y=framing.y,
            area=framing.area,
            visible=framing.visible,
            pose_x=pose.x,
            pose_y=pose.y,
            yaw=pose.yaw,
            pan=pose.pan,
            tilt=pose.tilt,
            reward=telemetry.reward,
        )


def empty_series(real: bool) -> dict[str, list[Any]]:
    return {name: [] for name in (*SAMPLE_FIELDS, *(REAL_ONLY_FIELDS if real else ()))}


class RunSeries:
    """The series of one run in progress (kept in memory, written out by `RunStore`)."""

    def __init__(self, run_id: int) -> None:
        self.run_id = run_id
        self.real = empty_series(real=True)
        self.sim = empty_series(real=False)
        self.sim_outcome: str | None = None
        self.version = 0
        """Bumped by every change: a flush with nothing new is skipped."""

    @property
    def real_steps(self) -> int:
        return len(self.real["t"])

    def add_real(self, telemetry: Telemetry) -> StepSample:
        sample = StepSample.from_telemetry(telemetry)
        _append(self.real, sample)
        self.real["action"].append(list(telemetry.action))
        self.real["driver"].append(telemetry.driver)
        self.real["inference_ms"].append(telemetry.inference_ms)
        self.real["loop_ms"].append(telemetry.loop_ms)
        self.version += 1
        return sample

    def add_sim(self, sample: StepSample) -> None:
        _append(self.sim, sample)
        self.version += 1

    def document(self) -> dict[str, Any]:
        """A copy to write (shallow copies of the lists: the run goes on while it is written)."""
        return {
            "format": SERIES_FORMAT,
            "run_id": self.run_id,
            "sim_outcome": self.sim_outcome,
            "real": {name: list(values) for name, values in self.real.items()},
            "sim": {name: list(values) for name, values in self.sim.items()},
        }


def _append(series: dict[str, list[Any]], sample: StepSample) -> None:
    for name in SAMPLE_FIELDS:
        series[name].append(getattr(sample, name))


def empty_document(run_id: int) -> dict[str, Any]:
    return RunSeries(run_id).document()


class RunStore:
    """The `runs` table and the series files beside it, in the studio's storage."""

    def __init__(self, db: Database, storage: Storage) -> None:
        self.db = db
        self.storage = storage

    @staticmethod
    def series_key(run_id: int) -> str:
        return f"runs/run-{run_id:06d}.json"

    def _write(self, run_id: int, document: dict[str, Any]) -> None:
        """Replace the run's file with `document` as JSON: readers see the old or the new, never half."""
        self.storage.write_bytes(self.series_key(run_id), json.dumps(document, separators=(",", ":")).encode())

    # -- rows ----------------------------------------------------------------------------
    def create(
        self, robot_id: int, policy_id: int, start: str, seed: int | None, campaign_id: int | None = None
    ) -> Run:
        with self.db.session() as session:
            run = Run(robot_id=robot_id, policy_id=policy_id, start=start, seed=seed, campaign_id=campaign_id)
            session.add(run)
            session.commit()
            session.refresh(run)
        assert run.id is not None
        self._write(run.id, empty_document(run.id))
        return run

    def get(self, run_id: int) -> Run:
        with self.db.session() as session:
            run = session.get(Run, run_id)
            if run is None:
                raise RunNotFoundError(f"no run {run_id}")
            return run

    def update(self, run_id: int, **fields: Any) -> Run:
        run = self.db.update(Run, run_id, fields)  # None also when its robot was deleted meanwhile
        if run is None:
            raise RunNotFoundError(f"no run {run_id}")
        return run

    def page(
        self,
        robot_id: int | None = None,
        policy_id: int | None = None,
        campaign_id: int | None = None,
        status: str | None = None,
        limit: int = 100,
        offset: int = 0,
    ) -> tuple[list[Run], int]:
        """Runs matching every filter given, oldest first (the newest last)."""
        with self.db.session() as session:
            query, count = select(Run), select(func.count()).select_from(Run)
            for name, value in (
                ("robot_id", robot_id),
                ("policy_id", policy_id),
                ("campaign_id", campaign_id),
                ("status", status),
            ):
                if value is not None:
                    query = query.where(getattr(Run, name) == value)
                    count = count.where(getattr(Run, name) == value)
            total = session.exec(count).one()
            rows = session.exec(query.order_by(col(Run.id)).offset(offset).limit(limit)).all()
            return list(rows), int(total)

    def ended(self, policy_id: int, robot_id: int | None = None, campaign_id: int | None = None) -> list[Run]:
        """The runs of a policy that ran to an outcome (finished, or stopped by the safety
        layer), the data of the sim-to-real tables; runs that failed to run are left out."""
        with self.db.session() as session:
            query = select(Run).where(
                Run.policy_id == policy_id, col(Run.status).in_([RunStatus.finished.value, RunStatus.stopped.value])
            )
            if robot_id is not None:
                query = query.where(Run.robot_id == robot_id)
            if campaign_id is not None:
                query = query.where(Run.campaign_id == campaign_id)
            return list(session.exec(query.order_by(col(Run.id))).all())

    def next_campaign_id(self) -> int:
        with self.db.session() as session:
            highest = session.exec(select(func.max(Run.campaign_id))).one()
            return int(highest or 0) + 1

    def unfinished(self, robot_id: int) -> Run | None:
        with self.db.session() as session:
            query = select(Run).where(
                Run.robot_id == robot_id, col(Run.status).in_([RunStatus.queued.value, RunStatus.running.value])
            )
            return session.exec(query).first()

    def recover_interrupted(self) -> list[int]:
        """Runs left queued or running by a server that stopped: failed, with what was saved."""
        with self.db.session() as session:
            stale = session.exec(
                select(Run).where(col(Run.status).in_([RunStatus.queued.value, RunStatus.running.value]))
            ).all()
            ids = []
            for run in stale:
                assert run.id is not None
                steps = len((self.read_series(run.id) or {}).get("real", {}).get("t", []))
                run.status, run.reason, run.finished_at, run.steps = (
                    RunStatus.failed.value,
                    INTERRUPTED_REASON,
                    utc_now(),
                    max(run.steps, steps),
                )
                session.add(run)
                ids.append(run.id)
            session.commit()
            return ids

    def delete_files_of_robot(self, robot_id: int) -> None:
        """Remove the series files of a robot's runs (their rows go with the robot's)."""
        runs, _ = self.page(robot_id=robot_id, limit=10**9)
        for run in runs:
            assert run.id is not None
            self.storage.delete(self.series_key(run.id))

    # -- series --------------------------------------------------------------------------
    def write_series(self, run_id: int, document: dict[str, Any]) -> None:
        """Replace the run's file with `document` (a `RunSeries.document()`)."""
        self._write(run_id, document)

    def read_series(self, run_id: int) -> dict[str, Any] | None:
        """The run's series file as saved, or None when it is missing or unreadable."""
        try:
            document: dict[str, Any] = json.loads(self.storage.read_bytes(self.series_key(run_id)))
        except (StorageKeyError, OSError, ValueError):
            return None
        return document
