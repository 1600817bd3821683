"""Datasets: named, versioned, frozen selections of demos.

A version is inserted once and never changed: its demo ids, and a content hash over
those ids and their files' sha256s, pin exactly what a training job will read. Every
change to a dataset (new ids, a new filter, demos added or removed) makes a new
version; purging a demo that any version holds is refused.

Only saved demos that are not in the trash can enter a version. A filter selects, by
default, saved demos that are not excluded. Named ids are taken as given: one that cannot
go in is refused (409), and an excluded one goes in (it was named) and is reported. With
`leave_out`, what a person selected in the Library, the demos that should not go in
(excluded, not saved, in the trash) are left out instead, and the answer names them.
"""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path
from typing import NamedTuple

from pydantic import BaseModel, Field, model_validator
from sqlmodel import Session, col, func, select

from app.core.db import Database
from app.library.demos import ConflictError, DemoLibrary, NotFoundError
from app.library.filters import DemoFilter
from app.models import Dataset, DatasetPublic, DatasetVersion, Demo, DemoStatus, RequestModel, ShotName

MAX_DEMOS_PER_VERSION = 100_000

LEAVE_OUT_DOC = (
    "true: leave out the demos that should not go into a dataset (excluded, not saved, in the "
    "trash) and name them in the answer's `left_out`, as the Library does with a selection; "
    "false: a demo not saved or in the trash is refused (409), and an excluded id named goes in."
)


class DatasetSelection(RequestModel):
    """Which demos a version holds: explicit ids or a filter (exactly one of them)."""

    demo_ids: list[int] | None = Field(default=None, max_length=MAX_DEMOS_PER_VERSION)
    filter: DemoFilter | None = None
    leave_out: bool = Field(default=False, description=LEAVE_OUT_DOC)

    @model_validator(mode="after")
    def _one_of(self) -> DatasetSelection:
        if (self.demo_ids is None) == (self.filter is None):
            raise ValueError("give either demo_ids or filter")
        return self


class DatasetCreate(DatasetSelection):
    name: str = Field(min_length=1, max_length=128)
    description: str = Field(default="", max_length=10_000)
    note: str = Field(default="", max_length=10_000)


class DatasetChange(RequestModel):
    """A new version: a whole new selection, or demos added to / removed from the newest."""

    demo_ids: list[int] | None = Field(default=None, max_length=MAX_DEMOS_PER_VERSION)
    filter: DemoFilter | None = None
    add: list[int] = Field(default_factory=list, max_length=MAX_DEMOS_PER_VERSION)
    remove: list[int] = Field(default_factory=list, max_length=MAX_DEMOS_PER_VERSION)
    note: str = Field(default="", max_length=10_000)
    leave_out: bool = Field(default=False, description=LEAVE_OUT_DOC)

    @model_validator(mode="after")
    def _something(self) -> DatasetChange:
        if self.demo_ids is not None and self.filter is not None:
            raise ValueError("give demo_ids or filter, not both")
        if self.demo_ids is None and self.filter is None and not self.add and not self.remove:
            raise ValueError("nothing to change: give demo_ids, filter, add or remove")
        return self


class LeftOutReason(StrEnum):
    """Why a selected demo stayed out of a version, worst first."""

    trashed = "trashed"
    """In the trash."""
    recording = "recording"
    """Being recorded right now."""
    incomplete = "incomplete"
    """An interrupted recording not kept (keep it to save what it recorded)."""
    excluded = "excluded"
    """Marked excluded from datasets."""


class LeftOutDemo(BaseModel):
    id: int
    reason: LeftOutReason


class DatasetWithSelection(DatasetPublic):
    """A dataset after a new version, with how the version's selection went."""

    selected: int
    """Distinct demos the request named or its filter matched (with `add`, and less `remove`)."""
    left_out: list[LeftOutDemo]
    """The selected demos that stayed out (with `leave_out`), in id order."""
    excluded_included: list[int]
    """Excluded demos that went in all the same: named by id (or kept from the newest
    version) without `leave_out`, or matched by a filter asking for `excluded: true`."""


class SelectionResult(NamedTuple):
    """The demos of a new version and how they were chosen."""

    demos: list[Demo]
    selected: int
    left_out: list[LeftOutDemo]
    excluded_included: list[int]


class NewVersion(NamedTuple):
    dataset: Dataset
    version: DatasetVersion
    selection: SelectionResult


def left_out_reason(demo: Demo) -> LeftOutReason | None:
    """Why `demo` should not go into a dataset a person selected it for, if it should not."""
    if demo.deleted_at is not None:
        return LeftOutReason.trashed
    if demo.status == DemoStatus.recording.value:
        return LeftOutReason.recording
    if demo.status != DemoStatus.saved.value:
        return LeftOutReason.incomplete
    if demo.excluded:
        return LeftOutReason.excluded
    return None


LEFT_OUT_WORDS = {
    LeftOutReason.trashed: "in the trash",
    LeftOutReason.recording: "still recording",
    LeftOutReason.incomplete: "interrupted",
    LeftOutReason.excluded: "excluded",
}
"""Each reason as the Library says it ("2 in the trash, 1 excluded")."""
WHAT_TO_DO = {
    LeftOutReason.trashed: "restore it first",
    LeftOutReason.recording: "save it first",
    LeftOutReason.incomplete: "keep it first",
}


def _refusal(unusable: Sequence[tuple[int, LeftOutReason]]) -> str:
    """The 409 for ids that cannot go in: each with why, and what to do."""
    shown = "; ".join(
        f"demo {demo_id} is {LEFT_OUT_WORDS[reason]}: {WHAT_TO_DO[reason]}" for demo_id, reason in unusable[:10]
    )
    more = f"; {len(unusable) - 10} more" if len(unusable) > 10 else ""
    return (
        f"demos {[demo_id for demo_id, _ in unusable]} are not saved or are in the trash ({shown}{more}); "
        "name only saved demos, or send leave_out: true to leave such demos out"
    )


def _count_words(left_out: Sequence[LeftOutDemo]) -> str:
    """'2 in the trash, 1 excluded': how many stayed out, by reason, worst first."""
    counts = {reason: sum(1 for item in left_out if item.reason is reason) for reason in LeftOutReason}
    return ", ".join(f"{n} {LEFT_OUT_WORDS[reason]}" for reason, n in counts.items() if n)


def content_hash(demos: Sequence[Demo]) -> str:
    """sha256 over 'id:file-sha256' lines in id order."""
    digest = hashlib.sha256()
    for demo in sorted(demos, key=lambda d: d.id or 0):
        digest.update(f"{demo.id}:{demo.sha256}\n".encode())
    return digest.hexdigest()


class DatasetStore:
    def __init__(self, db: Database, library: DemoLibrary) -> None:
        self.db = db
        self.library = library

    # -- selection ------------------------------------------------------------------------
    def _wanted(self, demo_ids: Sequence[int] | None, demo_filter: DemoFilter | None) -> list[int]:
        """The ids a request names, or those its filter matches (saved, not excluded, unless
        the filter says otherwise)."""
        if demo_filter is not None:
            selection = demo_filter.model_copy()
            if selection.status is None:
                selection.status = DemoStatus.saved.value
            if selection.excluded is None:
                selection.excluded = False
            return self.library.ids_matching(selection)
        assert demo_ids is not None
        return list(demo_ids)

    def _resolve(
        self, session: Session, ids: Sequence[int], leave_out: bool, excluded_asked: bool = False
    ) -> SelectionResult:
        """The demos of `ids` that go into a version, or the reason none can.

        Without `leave_out` every id goes in or the request is refused (ConflictError) naming
        those not saved or in the trash; with it those are left out, and so are excluded demos
        unless `excluded_asked` (a filter with `excluded: true`)."""
        wanted = sorted(set(ids))
        if not wanted:
            raise ConflictError("a dataset version needs at least one demo")
        demos = list(session.exec(select(Demo).where(col(Demo.id).in_(wanted))).all())
        missing = sorted(set(wanted) - {d.id for d in demos})
        if missing:
            raise NotFoundError(f"no demos {missing}")
        demos.sort(key=lambda d: d.id or 0)
        reasons = {d.id: left_out_reason(d) for d in demos if d.id is not None}
        if not leave_out:
            unusable = [(i, r) for i, r in reasons.items() if r not in (None, LeftOutReason.excluded)]
            if unusable:
                raise ConflictError(_refusal(unusable))
        excluded_go_in = excluded_asked or not leave_out
        left_out = [
            LeftOutDemo(id=i, reason=r)
            for i, r in reasons.items()
            if r is not None and not (r is LeftOutReason.excluded and excluded_go_in)
        ]
        gone = {item.id for item in left_out}
        chosen = [d for d in demos if d.id not in gone]
        if not chosen:
            raise ConflictError(
                f"nothing left for a dataset: of the {len(wanted)} selected, {_count_words(left_out)} "
                "(a dataset version needs at least one demo)"
            )
        included_excluded = [d.id for d in chosen if d.id is not None and d.excluded]
        return SelectionResult(chosen, len(wanted), left_out, included_excluded)

    def _add_version(
        self, session: Session, dataset: Dataset, demos: list[Demo], demo_filter: DemoFilter | None, note: str
    ) -> DatasetVersion:
        assert dataset.id is not None
        newest = session.exec(
            select(func.max(DatasetVersion.number)).where(DatasetVersion.dataset_id == dataset.id)
        ).one()
        version = DatasetVersion(
            dataset_id=dataset.id,
            number=(newest or 0) + 1,
            demo_ids=[d.id for d in demos if d.id is not None],
            content_hash=content_hash(demos),
            filter=None if demo_filter is None else demo_filter.model_dump(mode="json", exclude_defaults=True),
            note=note,
        )
        session.add(version)
        return version

    # -- commands ---------------------------------------------------------------------------
    def create(self, request: DatasetCreate) -> tuple[Dataset, DatasetVersion]:
        made = self.create_reporting(request)
        return made.dataset, made.version

    def create_reporting(self, request: DatasetCreate) -> NewVersion:
        """A new dataset and its first version, with how its selection went."""
        with self.db.session() as session:
            if session.exec(select(Dataset).where(Dataset.name == request.name)).first():
                raise ConflictError(f"a dataset named {request.name!r} exists already")
            selection = self._resolve(
                session,
                self._wanted(request.demo_ids, request.filter),
                request.leave_out,
                excluded_asked=request.filter is not None and request.filter.excluded is True,
            )
            dataset = Dataset(name=request.name, description=request.description)
            session.add(dataset)
            session.flush()
            version = self._add_version(session, dataset, selection.demos, request.filter, request.note)
            session.commit()
            return NewVersion(dataset, version, selection)

    def change(self, dataset_id: int, request: DatasetChange) -> tuple[Dataset, DatasetVersion]:
        made = self.change_reporting(dataset_id, request)
        return made.dataset, made.version

    def change_reporting(self, dataset_id: int, request: DatasetChange) -> NewVersion:
        """The dataset's next version, with how its selection went."""
        with self.db.session() as session:
            dataset = self._get(session, dataset_id)
            if request.demo_ids is not None or request.filter is not None:
                base_ids = set(self._wanted(request.demo_ids, request.filter))
            else:
                base_ids = set(self._newest(session, dataset_id).demo_ids)
            ids = sorted((base_ids | set(request.add)) - set(request.remove))
            excluded_asked = request.filter is not None and request.filter.excluded is True
            selection = self._resolve(session, ids, request.leave_out, excluded_asked)
            version = self._add_version(session, dataset, selection.demos, request.filter, request.note)
            session.commit()
            return NewVersion(dataset, version, selection)

    def answer(self, made: NewVersion) -> DatasetWithSelection:
        """What the API answers for a new version: the dataset and how its selection went."""
        assert made.dataset.id is not None
        return DatasetWithSelection(
            **self.public(made.dataset.id).model_dump(),
            selected=made.selection.selected,
            left_out=made.selection.left_out,
            excluded_included=made.selection.excluded_included,
        )

    # -- queries ----------------------------------------------------------------------------
    def _get(self, session: Session, dataset_id: int) -> Dataset:
        dataset = session.get(Dataset, dataset_id)
        if dataset is None:
            raise NotFoundError(f"no dataset {dataset_id}")
        return dataset

    def _newest(self, session: Session, dataset_id: int) -> DatasetVersion:
        version = session.exec(
            select(DatasetVersion)
            .where(DatasetVersion.dataset_id == dataset_id)
            .order_by(col(DatasetVersion.number).desc())
        ).first()
        if version is None:  # pragma: no cover - a dataset is created with its first version
            raise NotFoundError(f"dataset {dataset_id} has no versions")
        return version

    def public(self, dataset_id: int) -> DatasetPublic:
        with self.db.session() as session:
            dataset = self._get(session, dataset_id)
            return self._public(session, dataset)

    def _public(self, session: Session, dataset: Dataset) -> DatasetPublic:
        assert dataset.id is not None
        newest = self._newest(session, dataset.id)
        count = session.exec(
            select(func.count()).select_from(DatasetVersion).where(DatasetVersion.dataset_id == dataset.id)
        ).one()
        assert newest.id is not None
        in_newest = col(Demo.id).in_(newest.demo_ids)
        tasks = session.exec(select(Demo.task).where(in_newest).distinct()).all()
        shots = session.exec(select(Demo.shot).where(in_newest).distinct()).all()
        return DatasetPublic(
            id=dataset.id,
            name=dataset.name,
            description=dataset.description,
            created_at=dataset.created_at,
            version_id=newest.id,
            version=newest.number,
            demo_count=len(newest.demo_ids),
            versions=int(count),
            tasks=sorted(tasks),
            shots=[shot for shot in ShotName if shot.value in shots],  # in the vocabulary's order
        )

    def page(self, limit: int = 100, offset: int = 0) -> tuple[list[DatasetPublic], int]:
        with self.db.session() as session:
            total = session.exec(select(func.count()).select_from(Dataset)).one()
            rows = session.exec(select(Dataset).order_by(col(Dataset.id)).offset(offset).limit(limit)).all()
            return [self._public(session, d) for d in rows], int(total)

    def versions(self, dataset_id: int) -> list[DatasetVersion]:
        with self.db.session() as session:
            self._get(session, dataset_id)
            return list(
                session.exec(
                    select(DatasetVersion)
                    .where(DatasetVersion.dataset_id == dataset_id)
                    .order_by(col(DatasetVersion.number))
                ).all()
            )

    def version(self, version_id: int, dataset_id: int | None = None) -> DatasetVersion:
        """A version by its id (and, when given, check that it belongs to `dataset_id`)."""
        with self.db.session() as session:
            version = session.get(DatasetVersion, version_id)
            if version is None or (dataset_id is not None and version.dataset_id != dataset_id):
                raise NotFoundError(
                    f"no dataset version {version_id}" + (f" in dataset {dataset_id}" if dataset_id else "")
                )
            return version

    def demos_of(self, version: DatasetVersion) -> list[Demo]:
        """The version's demos with their tags, checked against the version's hash."""
        with self.db.session() as session:
            demos = list(session.exec(select(Demo).where(col(Demo.id).in_(version.demo_ids))).all())
            for demo in demos:
                _ = demo.tags
            if content_hash(demos) != version.content_hash:
                raise ConflictError(f"dataset version {version.id} no longer matches its content hash")
            return sorted(demos, key=lambda d: d.id or 0)

    def dataset_name(self, dataset_id: int) -> str:
        with self.db.session() as session:
            return self._get(session, dataset_id).name

    # -- exports ----------------------------------------------------------------------------
    def export_dir(self, version: DatasetVersion, export_format: str, out_dir: Path) -> Path:
        """Write the version to `out_dir` as an imitation or LeRobot dataset folder."""
        from app.library import exports

        items = [(demo, self.library.load(demo)) for demo in self.demos_of(version)]
        if export_format == "imitation":
            return exports.export_imitation(items, out_dir)
        if export_format == "lerobot":
            return exports.export_lerobot(items, out_dir)
        raise ValueError(f"unknown export format {export_format!r}; use imitation or lerobot")

    def export_zip(self, version: DatasetVersion, export_format: str) -> str:
        """The storage key of a zip of the export (`exports/version-...zip`), made on first ask
        and cached: versions never change, so neither do their exports."""
        from app.library import exports

        key = f"exports/version-{version.id}-{export_format}-{version.content_hash[:16]}.zip"
        storage = self.library.storage
        if not storage.exists(key):
            scratch = self.db.settings.data_dir  # local whatever the storage: built here, then stored
            scratch.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=scratch, prefix=".export-") as work:
                folder = self.export_dir(version, export_format, Path(work) / "dataset")
                storage.put_file(key, exports.zip_directory(folder, Path(work) / "export.zip"))
        return key
