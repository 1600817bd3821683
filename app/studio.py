"""The studio's services, built once per process from the settings."""

from __future__ import annotations

from app.accounts import AccountStore
from app.core.config import Settings
from app.core.db import Database
from app.core.storage_choice import storage_from_settings
from app.library.datasets import DatasetStore
from app.library.demos import DemoLibrary
from app.library.policies import PolicyRegistry


class Studio:
    """Database, storage, demo library, datasets, the policy registry and the accounts, sharing one
    engine and one storage (`app.core.storage`: the data folder, or an S3 store).

    Building it upgrades the database to the newest migration, marks recordings whose
    process died as incomplete and judges the outliers afresh.

    The worker builds one too, so it holds stored data only: what only a server has (the
    robot hub, the teleop hub, the 3D viewer) is the server's, on its `app.state`.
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
        """Users, sessions, API tokens and sign-in links (app.accounts)."""
        self.recovered = self.library.recover_interrupted()
        self.library.refresh_all_outliers()  # verdicts stored by an older rule follow this one

    def close(self) -> None:
        self.db.dispose()
