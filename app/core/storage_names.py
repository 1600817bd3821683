"""Names in the storage: blob keys, S3 bucket names, and the `DOLLY_STORAGE_URL` that names
a store (docs/data.md, "Storage").

A blob is named by a key, a POSIX relative path such as `demos/demo-000001.npz`. These
checks are pure (no files, no network, no settings), so the settings can check
`DOLLY_STORAGE_URL` when they load, and every storage can check its keys, without one
importing the other.
"""

from __future__ import annotations

import re
from pathlib import PureWindowsPath

BUCKET_NAME = re.compile(r"^[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]$")
"""S3's bucket naming rule (3 to 63 lowercase letters, digits, dots and hyphens)."""


def check_key(key: str) -> str:
    """`key` if it is a relative POSIX path that stays inside the storage, else ValueError.

    Names starting with a dot are refused too: they are the storage's own temporary files.
    """
    if not isinstance(key, str) or not key:
        raise ValueError("a storage key must be a non-empty string")
    if "\\" in key or "\x00" in key:
        raise ValueError(f"storage key {key!r} has a backslash or NUL character")
    if key.startswith("/") or PureWindowsPath(key).drive:
        raise ValueError(f"storage key {key!r} is absolute; keys are relative paths such as demos/demo-000001.npz")
    for part in key.split("/"):
        if part in ("", ".", ".."):
            raise ValueError(f"storage key {key!r} has an empty, '.' or '..' segment: it could leave the storage")
        if part.startswith("."):
            raise ValueError(f"storage key {key!r} has a hidden name ({part!r}); those are temporary files")
    return key


def check_prefix(prefix: str) -> str:
    """A listing prefix: '' (everything), a folder ('demos/') or the start of a key."""
    if prefix:
        check_key(prefix[:-1] if prefix.endswith("/") else prefix)
    return prefix


def parse_storage_url(url: str | None) -> tuple[str, str] | None:
    """`s3://bucket/prefix` as (bucket, prefix); None (unset or empty) for the data folder.

    Anything else raises ValueError naming what is accepted.
    """
    if url is None or not url.strip():
        return None
    scheme, separator, rest = url.strip().partition("://")
    if not separator or scheme.lower() != "s3":
        raise ValueError(
            f"DOLLY_STORAGE_URL must be unset (the data folder) or s3://bucket/prefix for an S3-compatible "
            f"store; got {url!r}"
        )
    bucket, _, prefix = rest.partition("/")
    if not BUCKET_NAME.match(bucket):
        raise ValueError(f"DOLLY_STORAGE_URL {url!r}: {bucket!r} is not an S3 bucket name")
    prefix = prefix.strip("/")
    if prefix:
        try:
            check_key(prefix)
        except ValueError as error:
            raise ValueError(f"DOLLY_STORAGE_URL {url!r}: bad prefix: {error}") from error
    return bucket, prefix
