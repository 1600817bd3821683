"""The studio's services, built once per process from the settings."""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.config import Settings
from app.core.db import Database
from app.core.storage_choice import storage_from_settings
from app.library.datasets import DatasetStore
from app.library.demos import DemoLibrary
from app.library.policies import PolicyRegistry
from app.security.accounts import AccountStore

if TYPE_CHECKING:
    from app.viewer.server import StudioViewer


class Studio:
    """Database, storage, demo library, datasets, the policy registry and the accounts, sharing one
    engine and one storage (`app.core.storage`: the data folder, or an S3 store).

    Building it upgrades the database to the newest migration, marks recordings whose
    process died as incomplete and judges the outliers afresh.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        self.db = Database(settings)
        self.storage = storage_from_settings(settings)
        """Where demo files, artifacts, checkpoints, run series and export caches live."""
        self.library = DemoLibrary(self.db, self.storage)
        self.datasets = DatasetStore(self.db, self.library)
        self.policies = PolicyRegistry(self.db, self.storage)
        self.accounts = AccountStore(self.db, settings.resolved_secret())
        """Users, sessions, API tokens and sign-in links (app.security)."""
        self.recovered = self.library.recover_interrupted()
        self.library.refresh_all_outliers()  # verdicts stored by an older rule follow this one
        self.viewer: StudioViewer | None = None
        """The 3D view, when the studio runs with one (`dolly up`)."""

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
        self.db.dispose()
