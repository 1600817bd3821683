"""Which storage the settings name: the data folder (`LocalStorage`, `DOLLY_STORAGE_URL`
unset) or an S3 store (`S3Storage`, `DOLLY_STORAGE_URL=s3://bucket/prefix`); docs/data.md,
"Storage".
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.core.s3_storage import S3Storage
from app.core.storage import LocalStorage, Storage
from app.core.storage_names import parse_storage_url

if TYPE_CHECKING:
    from app.core.config import Settings


def storage_from_settings(settings: Settings) -> Storage:
    """The data folder, or the S3 store of `DOLLY_STORAGE_URL` (its cache in `<data dir>/cache`)."""
    parsed = parse_storage_url(settings.storage_url)
    if parsed is None:
        return LocalStorage(settings.data_dir)
    bucket, prefix = parsed
    return S3Storage(bucket, prefix, endpoint_url=settings.s3_endpoint_url, cache_dir=settings.storage_cache_dir)
