"""The studio's services, built once per process from the settings."""

from __future__ import annotations

from app.core.config import Settings
from app.core.db import Database
from app.datasets import DatasetStore
from app.library import DemoLibrary


class Studio:
    """Database, demo library and datasets, sharing one engine.

    Building it upgrades the database to the newest migration and marks recordings
    whose process died as incomplete.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        self.db = Database(settings)
        self.library = DemoLibrary(self.db)
        self.datasets = DatasetStore(self.db, self.library)
        self.recovered = self.library.recover_interrupted()

    def close(self) -> None:
        self.db.dispose()
