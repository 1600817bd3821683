"""The demo library: demo rows and files kept together, and everything done to them.

Invariants a user relies on:
- a saved demo's file is written (atomically) before its row says `saved`, and the row
  holds the file's sha256;
- a save either happens whole or leaves nothing: a new demo's row is committed in the
  transaction that wrote its file, so a failed write (`StorageError`) leaves no row and
  no file;
- tags are created race-free: requests adding the same new tag at once all succeed, and
  the tag exists once (see `_tag_ids`);
- a demo in the trash can be restored; only an explicit purge deletes, and never a demo
  that a dataset version contains;
- a recording in progress has a row (`recording`) and a partial file flushed every
  second; if its process dies, `recover_interrupted` turns it into `incomplete`, which
  the user can keep or discard.

Files go through the studio's storage (`app.core.storage`): key `demos/demo-<id>.npz`, and
`demos/demo-<id>.partial.npz` while recording; the row's `file_path` is that key.
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path, PurePosixPath
from typing import BinaryIO

from sqlalchemy import delete, func
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.sql import Executable
from sqlmodel import Session, SQLModel, col, select

from app.library import demo_files, outliers
from app.core.db import Database
from app.core.storage import Storage, StorageError, storage_from_settings
from app.library.demo_files import Demonstration
from app.library.filters import DemoFilter, combine, order_by
from app.library.quality import compute_quality
from app.models import (
    TAGS_PER_DEMO_MAX,
    DatasetVersion,
    Demo,
    DemoPublic,
    DemoSource,
    DemoStatus,
    DemoTagLink,
    DemoUpdate,
    OutlierPeers,
    Tag,
    utc_now,
)

log = logging.getLogger("dolly.library")

INTERRUPTED_TAG = "interrupted"
"""Tag given to a kept incomplete recording."""


class NotFoundError(LookupError):
    """No such demo (or dataset): the API answers 404."""


class ConflictError(RuntimeError):
    """The request conflicts with the library's state: the API answers 409."""


def public(demo: Demo, outlier_peers: OutlierPeers | None = None) -> DemoPublic:
    data = demo.model_dump(exclude={"file_path", "recorder_pid", "recorder_host"})
    return DemoPublic(**data, tags=sorted(tag.name for tag in demo.tags), outlier_peers=outlier_peers)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class DemoLibrary:
    def __init__(self, db: Database, storage: Storage | None = None) -> None:
        self.db = db
        self.storage = storage if storage is not None else storage_from_settings(db.settings)
        self.data_dir = db.settings.data_dir
        """Local scratch (import extraction), whatever the storage."""

    # -- keys ---------------------------------------------------------------------------
    @staticmethod
    def final_key(demo_id: int) -> str:
        return f"demos/demo-{demo_id:06d}.npz"

    @staticmethod
    def partial_key(demo_id: int) -> str:
        return f"demos/demo-{demo_id:06d}.partial.npz"

    def file_of(self, demo: Demo) -> Path:
        """The demo's file on this machine, with a local storage (a remote one has none:
        read it with `load`, or `storage.materialise(demo.file_path)`)."""
        path = self.storage.local_path(demo.file_path)
        if path is None:
            raise RuntimeError(f"demo files are in {self.storage.describe()}, not in a folder on this machine")
        return path

    def _store(self, key: str, demonstration: Demonstration) -> tuple[str, int]:
        """Write the demo at `key` (atomically); its sha256 and size in bytes."""
        content = demo_files.encode(demonstration)
        self.storage.write_bytes(key, content)
        return demo_files.sha256_of(content), len(content)

    # -- saving -------------------------------------------------------------------------
    def add(
        self,
        demonstration: Demonstration,
        task: str,
        start: str = "random",
        operator: str = "",
        source: DemoSource = DemoSource.teleop,
        tags: Sequence[str] = (),
        rating: int | None = None,
        notes: str = "",
    ) -> Demo:
        """Save a finished demonstration as a new demo, whole or not at all.

        One transaction inserts the row (its id names the file), writes the file and marks
        the row saved: no other session sees the row before its file is written, and when
        the write fails (`StorageError`) the transaction is rolled back: no row, no file.
        """
        quality = compute_quality(demonstration, task)
        content = demo_files.encode(demonstration)  # both before the transaction: SQLite's write lock is held briefly
        with self.db.session() as session:
            demo = Demo(
                task=task,
                start=start,
                operator=operator,
                source=source.value,
                status=DemoStatus.recording.value,
                rating=rating,
                notes=notes,
            )
            session.add(demo)
            session.flush()  # assigns the id; nothing is committed yet
            assert demo.id is not None
            demo_id = demo.id
            self._save(session, demo, quality.model_dump(), content, tags, rating, notes)
        self.refresh_outliers(task)
        return self.get(demo_id)

    def begin_recording(self, task: str, start: str, operator: str, source: DemoSource) -> Demo:
        with self.db.session() as session:
            demo = Demo(
                task=task,
                start=start,
                operator=operator,
                source=source.value,
                status=DemoStatus.recording.value,
                recorder_pid=os.getpid(),
                recorder_host=socket.gethostname(),
            )
            session.add(demo)
            session.commit()
            assert demo.id is not None
            demo.file_path = self.partial_key(demo.id)
            session.add(demo)
            session.commit()
            session.refresh(demo)
            return demo

    def flush_recording(self, demo_id: int, demonstration: Demonstration) -> None:
        """Persist a recording in progress (the partial file, then the row's length)."""
        sha, size = self._store(self.partial_key(demo_id), demonstration)
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            demo.length, demo.sha256, demo.size_bytes = len(demonstration), sha, size
            demo.updated_at = utc_now()
            session.add(demo)
            session.commit()

    def finish_recording(
        self,
        demo_id: int,
        demonstration: Demonstration,
        tags: Sequence[str] = (),
        rating: int | None = None,
        notes: str = "",
    ) -> Demo:
        return self._finalise(demo_id, demonstration, tags, rating, notes)

    def _finalise(
        self, demo_id: int, demonstration: Demonstration, tags: Sequence[str], rating: int | None, notes: str
    ) -> Demo:
        """Save a recording whose row exists (recording or incomplete); on failure the row
        stays as it was, with its partial file, to be saved again or kept later."""
        with self.db.session() as session:
            demo = self._get(session, demo_id, lock=True)
            quality = compute_quality(demonstration, demo.task)
            self._save(session, demo, quality.model_dump(), demo_files.encode(demonstration), tags, rating, notes)
            task = demo.task
        self.storage.delete(self.partial_key(demo_id))
        self.refresh_outliers(task)
        return self.get(demo_id)

    def _save(
        self,
        session: Session,
        demo: Demo,
        quality: dict[str, object],
        content: bytes,
        tags: Sequence[str],
        rating: int | None,
        notes: str,
    ) -> None:
        """Write the demo's final file, then mark its row saved and commit `session`.

        Should anything fail once the file is written (the tags, the commit), the
        transaction is rolled back and the file removed again, so a row never says saved
        without its file and a row that was never committed leaves no file behind.
        """
        assert demo.id is not None
        key = self.final_key(demo.id)
        self.storage.write_bytes(key, content)
        try:
            for name, value in quality.items():
                setattr(demo, name, value)
            demo.file_path = key
            demo.sha256, demo.size_bytes = demo_files.sha256_of(content), len(content)
            demo.status = DemoStatus.saved.value
            demo.rating = rating if rating is not None else demo.rating
            demo.notes = notes or demo.notes
            demo.recorder_pid = demo.recorder_host = None
            demo.updated_at = utc_now()
            session.add(demo)
            self._link_tags(session, [demo.id], self._tag_ids(session, tags))
            session.commit()
        except BaseException:
            self._delete_quietly(key)  # the session's end rolls the transaction back
            raise

    def _delete_quietly(self, key: str) -> None:
        """Remove a blob while cleaning up after an error: that first error is the one to
        report, so a failure here is only logged."""
        try:
            self.storage.delete(key)
        except Exception:
            log.exception("could not remove %s while cleaning up after a failed save", key)

    def discard_recording(self, demo_id: int) -> None:
        """Throw away a recording in progress or an incomplete one: row and partial file."""
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            if demo.status == DemoStatus.saved.value:
                raise ConflictError(f"demo {demo_id} is saved; delete it to move it to the trash")
            session.delete(demo)
            session.commit()
        self.storage.delete(self.partial_key(demo_id))

    def recover_interrupted(self) -> list[int]:
        """Mark recordings whose process is gone as incomplete; returns their ids."""
        host = socket.gethostname()
        recovered = []
        with self.db.session() as session:
            rows = session.exec(select(Demo).where(Demo.status == DemoStatus.recording.value)).all()
            for demo in rows:
                same_host = demo.recorder_host in (None, host)
                if same_host and (demo.recorder_pid is None or not _process_alive(demo.recorder_pid)):
                    demo.status = DemoStatus.incomplete.value
                    demo.updated_at = utc_now()
                    session.add(demo)
                    assert demo.id is not None
                    recovered.append(demo.id)
            session.commit()
        return recovered

    def mark_incomplete(self, demo_id: int) -> None:
        """A recording its session abandoned (the tab closed): keep or discard it later."""
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            if demo.status == DemoStatus.recording.value:
                demo.status = DemoStatus.incomplete.value
                demo.updated_at = utc_now()
                session.add(demo)
                session.commit()

    def keep_incomplete(self, demo_id: int) -> Demo:
        """Save what an interrupted recording flushed, tagged `interrupted`."""
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            if demo.status != DemoStatus.incomplete.value:
                raise ConflictError(f"demo {demo_id} is {demo.status}, not incomplete")
        partial = self.partial_key(demo_id)
        if not self.storage.exists(partial):
            raise ConflictError(f"demo {demo_id} was interrupted before its first flush: nothing to keep")
        demonstration = demo_files.decode(self.storage.read_bytes(partial))
        return self._finalise(demo_id, demonstration, [INTERRUPTED_TAG], None, "")

    def import_upload(
        self, content: bytes | BinaryIO, task: str | None, operator: str, tags: Sequence[str]
    ) -> tuple[str, list[int]]:
        """Validate a whole imitation-format upload, then save each trajectory as a demo.

        Nothing is written before the upload passed validation; if saving fails part
        way (a `StorageError`, say), the demos saved so far are removed again, so a failed
        import leaves no row and no file.
        """
        from app.library.imports import UploadLimits, read_upload

        limits = UploadLimits(max_bytes=self.db.settings.max_upload_bytes)
        try:
            # Unpacked in the data folder (hidden, never a storage key): an upload may be
            # large, and /tmp may be a small RAM disk.
            self.data_dir.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=self.data_dir, prefix=".import-") as work:
                task_name, demonstrations = read_upload(content, task, limits, Path(work))
        except OSError as error:  # read_upload turns the upload's own faults into UploadError
            where = f"the folder {self.data_dir}"
            raise StorageError("a scratch folder for the upload", where, error, action="unpack") from error
        created: list[int] = []
        try:
            for demonstration in demonstrations:
                start = str(demonstration.infos[0].get("start", "random")) if len(demonstration) else "random"
                demo = self.add(
                    demonstration,
                    task_name,
                    start=start,
                    operator=operator,
                    source=DemoSource.imported,
                    tags=["imported", *tags],
                )
                assert demo.id is not None
                created.append(demo.id)
        except BaseException:
            for demo_id in created:
                self._delete_for_good(demo_id)
            raise
        return task_name, created

    def _delete_for_good(self, demo_id: int) -> None:
        """Undo a save during an import's clean-up (which must not hide the import's error)."""
        with self.db.session() as session:
            demo = session.get(Demo, demo_id)
            if demo is not None:
                session.delete(demo)
                session.commit()
        self._delete_quietly(self.final_key(demo_id))
        self._delete_quietly(self.partial_key(demo_id))

    # -- reading ------------------------------------------------------------------------
    def _get(self, session: Session, demo_id: int, lock: bool = False) -> Demo:
        """The demo, or NotFoundError; `lock` takes its row lock on PostgreSQL (`_tag_ids`
        says why; SQLite has one writer at a time and ignores it)."""
        demo = session.get(Demo, demo_id, with_for_update=lock)
        if demo is None:
            raise NotFoundError(f"no demo {demo_id}")
        return demo

    def get(self, demo_id: int) -> Demo:
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            _ = demo.tags  # load while the session is open
            return demo

    def load(self, demo: Demo) -> Demonstration:
        """The demo's recording, checked against its sha256."""
        content = self.storage.read_bytes(demo.file_path)
        return demo_files.decode_checked(content, demo.sha256 or None, PurePosixPath(demo.file_path).name)

    def search(
        self, demo_filter: DemoFilter, sort: str = "-created_at", limit: int = 50, offset: int = 0
    ) -> tuple[list[Demo], int]:
        where = combine(demo_filter.conditions())
        with self.db.session() as session:
            total = session.exec(select(func.count()).select_from(Demo).where(where)).one()
            query = select(Demo).where(where).order_by(*order_by(sort)).offset(offset).limit(limit)
            demos = list(session.exec(query).all())
            self._load_tags(session, demos)
            return demos, int(total)

    def ids_matching(self, demo_filter: DemoFilter) -> list[int]:
        with self.db.session() as session:
            query = select(Demo.id).where(combine(demo_filter.conditions())).order_by(col(Demo.id))
            return [int(i) for i in session.exec(query).all() if i is not None]

    def _load_tags(self, session: Session, demos: list[Demo]) -> None:
        """Fetch the tags of a page of demos in one query instead of one per demo."""
        ids = [d.id for d in demos]
        if not ids:
            return
        rows = session.exec(
            select(DemoTagLink.demo_id, Tag)
            .join(Tag, col(Tag.id) == col(DemoTagLink.tag_id))
            .where(col(DemoTagLink.demo_id).in_(ids))
        ).all()
        by_demo: dict[int, list[Tag]] = {}
        for demo_id, tag in rows:
            by_demo.setdefault(demo_id, []).append(tag)
        for demo in demos:
            assert demo.id is not None
            from sqlalchemy.orm.attributes import set_committed_value

            set_committed_value(demo, "tags", by_demo.get(demo.id, []))

    # -- curation -----------------------------------------------------------------------
    def _insert_new(
        self, session: Session, model: type[SQLModel], rows: list[dict[str, object]], unique: list[str]
    ) -> None:
        """INSERT the rows, skipping those whose `unique` columns another row already holds.

        `ON CONFLICT DO NOTHING` leaves the check to the database, which sees every
        transaction: a row another one inserts at the same moment makes PostgreSQL wait for
        it and then skip ours, and SQLite runs one writer at a time. A lookup first and an
        insert after cannot see a row inserted in between (and failed with a UNIQUE error).
        """
        if not rows:
            return
        statement: Executable
        if self.db.dialect == "postgresql":
            statement = postgresql.insert(model).values(rows).on_conflict_do_nothing(index_elements=unique)
        else:
            statement = sqlite.insert(model).values(rows).on_conflict_do_nothing(index_elements=unique)
        session.execute(statement)

    def _tag_ids(self, session: Session, names: Iterable[str]) -> list[int]:
        """The ids of the tags `names` (in that order, once each), creating the new ones.

        Safe when requests add the same new tag at once. On PostgreSQL, a transaction that
        is creating a tag holds that name until it commits, so every transaction that
        changes tags takes its demos' row locks first (`_get(lock=True)`, `_existing`) and
        then creates its tags in one statement in name order: all take locks in one order,
        and none waits for another that waits for it.
        """
        wanted = list(dict.fromkeys(names))
        if not wanted:
            return []
        self._insert_new(session, Tag, [{"name": name} for name in sorted(wanted)], ["name"])
        found = session.exec(select(Tag.name, Tag.id).where(col(Tag.name).in_(wanted))).all()
        ids = {name: tag_id for name, tag_id in found if tag_id is not None}
        return [ids[name] for name in wanted]

    def _link_tags(self, session: Session, demo_ids: Sequence[int], tag_ids: Sequence[int]) -> None:
        """Give every demo of `demo_ids` the tags of `tag_ids` (those it has already are kept).

        ConflictError (nothing is committed) when a demo would carry more than
        TAGS_PER_DEMO_MAX tags: the one place every way of tagging passes."""
        rows: list[dict[str, object]] = [
            {"demo_id": demo_id, "tag_id": tag_id} for demo_id in sorted(demo_ids) for tag_id in sorted(tag_ids)
        ]
        self._insert_new(session, DemoTagLink, rows, ["demo_id", "tag_id"])
        if not rows:
            return
        count = func.count(col(DemoTagLink.tag_id))
        crowded = session.exec(
            select(col(DemoTagLink.demo_id), count)
            .where(col(DemoTagLink.demo_id).in_(demo_ids))
            .group_by(col(DemoTagLink.demo_id))
            .having(count > TAGS_PER_DEMO_MAX)
            .limit(1)
        ).first()
        if crowded is not None:
            session.rollback()
            demo_id, tags = crowded
            raise ConflictError(f"demo {demo_id} would have {tags} tags; a demo has at most {TAGS_PER_DEMO_MAX}")

    def _set_tags(self, session: Session, demo: Demo, names: Iterable[str]) -> None:
        """Make `names` the demo's tags: links are removed and added by statements that do
        not depend on what this session read before (two requests setting the same list at
        once both succeed); `demo.tags` is loaded afresh on next use."""
        assert demo.id is not None
        tag_ids = self._tag_ids(session, names)
        session.execute(
            delete(DemoTagLink)
            .where(col(DemoTagLink.demo_id) == demo.id, col(DemoTagLink.tag_id).not_in(tag_ids))
            .execution_options(synchronize_session=False)
        )
        self._link_tags(session, [demo.id], tag_ids)
        session.expire(demo, ["tags"])

    def update(self, demo_id: int, changes: DemoUpdate) -> Demo:
        with self.db.session() as session:
            demo = self._get(session, demo_id, lock=True)
            if demo.deleted_at is not None:
                raise ConflictError(f"demo {demo_id} is in the trash; restore it first")
            fields = changes.model_dump(exclude_unset=True)
            tags = fields.pop("tags", None)
            for name, value in fields.items():
                if name == "notes" and value is None:
                    value = ""
                setattr(demo, name, value)
            if tags is not None:
                self._set_tags(session, demo, tags)
            demo.updated_at = utc_now()
            session.add(demo)
            session.commit()
            task = demo.task
        if "operator" in fields and self.outliers_by_operator:
            self.refresh_outliers(task)  # the demo changed peer group
        return self.get(demo_id)

    def bulk_tag(self, ids: Sequence[int], add: Sequence[str], remove: Sequence[str]) -> int:
        """Remove the tags `remove`, then add `add` (a tag in both ends up on the demos)."""
        with self.db.session() as session:
            demos = self._existing(session, ids, lock=True)
            demo_ids = [demo.id for demo in demos if demo.id is not None]
            for demo in demos:
                demo.updated_at = utc_now()
                session.add(demo)
            if remove:
                removed = select(Tag.id).where(col(Tag.name).in_(remove))
                session.execute(
                    delete(DemoTagLink)
                    .where(col(DemoTagLink.demo_id).in_(demo_ids), col(DemoTagLink.tag_id).in_(removed))
                    .execution_options(synchronize_session=False)
                )
            self._link_tags(session, demo_ids, self._tag_ids(session, add))
            session.commit()
            return len(demos)

    def bulk_exclude(self, ids: Sequence[int], excluded: bool) -> int:
        with self.db.session() as session:
            demos = self._existing(session, ids)
            for demo in demos:
                demo.excluded = excluded
                demo.updated_at = utc_now()
                session.add(demo)
            session.commit()
            return len(demos)

    def _existing(self, session: Session, ids: Sequence[int], lock: bool = False) -> list[Demo]:
        """All the demos of `ids`, or NotFoundError naming the missing ones (nothing changes).

        `lock` takes their row locks on PostgreSQL, in id order (see `_tag_ids`)."""
        wanted = sorted(set(ids))
        query = select(Demo).where(col(Demo.id).in_(wanted)).order_by(col(Demo.id))
        demos = list(session.exec(query.with_for_update() if lock else query).all())
        missing = sorted(set(wanted) - {d.id for d in demos})
        if missing:
            raise NotFoundError(f"no demos {missing}")
        return demos

    def trash(self, demo_id: int) -> Demo:
        return self._set_trashed(demo_id, True)

    def restore(self, demo_id: int) -> Demo:
        return self._set_trashed(demo_id, False)

    def _set_trashed(self, demo_id: int, trashed: bool) -> Demo:
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            if trashed and demo.status == DemoStatus.recording.value:
                raise ConflictError(f"demo {demo_id} is being recorded")
            if (demo.deleted_at is not None) != trashed:
                demo.deleted_at = utc_now() if trashed else None
                session.add(demo)
                session.commit()
            task = demo.task
        self.refresh_outliers(task)  # the trash is not part of the crowd outliers stand out from
        return self.get(demo_id)

    def purge(self, demo_id: int) -> None:
        """Delete a trashed demo for good: its row, its tags' links and its file."""
        with self.db.session() as session:
            demo = self._get(session, demo_id)
            if demo.deleted_at is None:
                raise ConflictError(f"demo {demo_id} is not in the trash; delete it first")
            for version in session.exec(select(DatasetVersion)).all():
                if demo_id in version.demo_ids:
                    raise ConflictError(
                        f"demo {demo_id} is in dataset version {version.id}: purging it would change a frozen dataset"
                    )
            key = demo.file_path or None
            session.delete(demo)
            session.commit()
        if key is not None:
            self.storage.delete(key)
        self.storage.delete(self.partial_key(demo_id))

    # -- quality ------------------------------------------------------------------------
    @property
    def outliers_by_operator(self) -> bool:
        return self.db.settings.outliers_by_operator

    def refresh_outliers(self, task: str) -> None:
        """Judge every saved, untrashed demo of `task` against its peers (`app.library.outliers`)."""
        with self.db.engine.begin() as connection:
            outliers.refresh_outliers(connection, task, self.outliers_by_operator)

    def refresh_all_outliers(self) -> None:
        """Judge every task's demos afresh: verdicts stored under another rule (an older
        studio, or `DOLLY_OUTLIERS_BY_OPERATOR` changed) follow the current one."""
        with self.db.engine.begin() as connection:
            for task in outliers.judged_tasks(connection):
                outliers.refresh_outliers(connection, task, self.outliers_by_operator)

    def public_demos(self, demos: Sequence[Demo]) -> list[DemoPublic]:
        """The demos as the API answers them, each with the peers its outlier verdict
        compared it with (one query for the whole page)."""
        by_operator = self.outliers_by_operator
        judged = {d.id: d for d in demos if d.status == DemoStatus.saved.value and d.deleted_at is None}
        with self.db.engine.connect() as connection:
            counts = outliers.peer_counts(connection, {d.task for d in judged.values()}, by_operator)
        answers = []
        for demo in demos:
            peers = None
            if demo.id in judged:
                group = outliers.peer_group(demo.task, demo.source, demo.operator, by_operator)
                peers = OutlierPeers(
                    **group._asdict(), count=counts.get(group, 0), needed=outliers.MIN_DEMOS_FOR_OUTLIERS
                )
            answers.append(public(demo, peers))
        return answers

    def public_demo(self, demo: Demo) -> DemoPublic:
        return self.public_demos([demo])[0]
