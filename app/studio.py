"""The studio's services, built once per process from the settings."""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.config import Settings
from app.core.db import Database
from app.datasets import DatasetStore
from app.library import DemoLibrary

if TYPE_CHECKING:
    from app.viewer import StudioViewer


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
        self.viewer: StudioViewer | None = None
        """The 3D view, when the studio runs with one (`dolly up`)."""

    def close(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
        self.db.dispose()
