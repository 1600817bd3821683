"""Exports of demos to the formats training code reads: imitation's and LeRobot's.

- `export_imitation` (`imitation`): the HuggingFace `datasets` directory that imitation
  1.0.1's `serialize.load` reads back as `TrajectoryWithRew`s, written without imitation.
- `export_lerobot` (`lerobot`, with `lerobot_stats`): a LeRobot v3.0 dataset as lerobot 0.4
  writes one (parquet data, episode and task tables, `info.json`, `stats.json`), without
  videos.
- `zip_directory` (`folders`): either export as one downloadable archive.

Exports are written to a hidden sibling folder and renamed into place when complete
(`folders.building`), so a failure part-way never leaves a half-written export where a
reader would find it. Nothing here imports torch: the studio server writes exports.
"""

from app.library.exports.folders import ExportItem, zip_directory
from app.library.exports.imitation import export_imitation
from app.library.exports.lerobot import TASK_DESCRIPTIONS, export_lerobot, lerobot_features, task_description
from app.library.exports.lerobot_stats import LEROBOT_QUANTILES, LEROBOT_STATS, QUANTILE_METHOD, feature_stats

__all__ = [
    "LEROBOT_QUANTILES",
    "LEROBOT_STATS",
    "QUANTILE_METHOD",
    "TASK_DESCRIPTIONS",
    "ExportItem",
    "export_imitation",
    "export_lerobot",
    "feature_stats",
    "lerobot_features",
    "task_description",
    "zip_directory",
]
