"""A demo's row and its file, kept together: what every way of saving a demo builds on.

- a saved demo's file is written (atomically) before its row says `saved`, and the row
  holds the file's sha256 (`DemoStore._save`);
- a row that is never committed leaves no file behind.

Files go through the studio's storage (`app.core.storage`): key `demos/demo-<id>.npz`, and
`demos/demo-<id>.partial.npz` while recording; the row's `file_path` is that key.
`DemoLibrary` (`app.library.demos`) is the store with everything done to demos on top.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path, PurePosixPath

from sqlmodel import Session

from app.core.db import Database
from app.core.storage import Storage
from app.core.storage_choice import storage_from_settings
from app.library import demo_files, outliers
from app.library.demo_files import Demonstration
from app.library.errors import NotFoundError
from app.library.tags import ensure_tags, link_tags
from app.models import Demo, DemoStatus, utc_now

log = logging.getLogger("dolly.library")


class DemoStore:
    """Demo rows and files in one database and one storage: the layer `DemoLibrary` builds on."""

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
            link_tags(session, [demo.id], ensure_tags(session, tags))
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

    # -- reading ------------------------------------------------------------------------
    def _get(self, session: Session, demo_id: int, lock: bool = False) -> Demo:
        """The demo, or NotFoundError; `lock` takes its row lock on PostgreSQL
        (`app.library.tags.ensure_tags` says why; SQLite has one writer at a time and
        ignores it)."""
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
