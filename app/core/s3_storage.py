"""The S3 storage: `S3Storage(bucket, prefix)`, any S3-compatible store (AWS, MinIO, ...),
through boto3 (the optional extra `s3`, imported on first use). A write is a single PUT
(an upload of a large file a multipart upload, which also appears whole or not at all), so
readers see the old object or the new one. Credentials come from the standard AWS
environment variables or config files.

The `Storage` contract, and the folder storage beside this one, are in `app.core.storage`.
"""

from __future__ import annotations

import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, cast

from app.core.storage import Storage, StorageError, StorageKeyError, temporary_beside, write_file_atomically
from app.core.storage_names import BUCKET_NAME, check_key, check_prefix

_MISSING_CODES = {"NoSuchKey", "404", "NotFound"}
"""What S3 (and MinIO, and moto) answer for a key with nothing stored."""


class S3Storage(Storage):
    """An S3-compatible bucket: key `a/b.npz` is the object `<prefix>/a/b.npz`.

    `endpoint_url` points at any S3-compatible store (MinIO: `http://host:9000`); left
    out, AWS's. Credentials and region are boto3's usual ones (`AWS_ACCESS_KEY_ID`,
    `AWS_SECRET_ACCESS_KEY`, `AWS_DEFAULT_REGION`, `~/.aws/`). `materialise` downloads to
    `cache_dir`, and downloads again only when the object's ETag changed.
    """

    def __init__(
        self,
        bucket: str,
        prefix: str = "",
        endpoint_url: str | None = None,
        cache_dir: Path | None = None,
        client: Any = None,
    ) -> None:
        if not BUCKET_NAME.match(bucket):
            raise ValueError(f"{bucket!r} is not an S3 bucket name (3-63 lowercase letters, digits, '.', '-')")
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        if self.prefix:
            check_key(self.prefix)
        self.endpoint_url = endpoint_url
        base = Path(cache_dir) if cache_dir is not None else Path(tempfile.gettempdir()) / "dolly-storage-cache"
        self.cache_dir = base.joinpath(bucket, *self.prefix.split("/")) if self.prefix else base / bucket
        self._client = client
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"S3Storage({self.describe()!r}, endpoint_url={self.endpoint_url!r})"

    def describe(self) -> str:
        return f"s3://{self.bucket}/{self.prefix}" if self.prefix else f"s3://{self.bucket}"

    @property
    def client(self) -> Any:
        """boto3's S3 client, made on first use (boto3 is imported only then)."""
        if self._client is None:
            with self._lock:
                if self._client is None:
                    try:
                        import boto3  # type: ignore[import-untyped]
                        from botocore.config import Config  # type: ignore[import-untyped]
                    except ImportError as error:
                        raise RuntimeError(
                            "S3 storage needs boto3: pip install 'dolly-studio[s3]' (or unset DOLLY_STORAGE_URL)"
                        ) from error
                    # Path-style addressing (http://host/bucket/key): what MinIO and other
                    # self-hosted stores serve; AWS itself keeps its default.
                    config = Config(s3={"addressing_style": "path"}) if self.endpoint_url else None
                    self._client = boto3.client("s3", endpoint_url=self.endpoint_url, config=config)
        return self._client

    def _object(self, key: str) -> str:
        check_key(key)
        return f"{self.prefix}/{key}" if self.prefix else key

    @contextmanager
    def _missing_is_key_error(self, key: str) -> Iterator[None]:
        from botocore.exceptions import ClientError  # type: ignore[import-untyped]

        try:
            yield
        except ClientError as error:
            if str(error.response.get("Error", {}).get("Code", "")) in _MISSING_CODES:
                raise StorageKeyError(key, self.describe()) from error
            raise

    @contextmanager
    def _failed_write_is_storage_error(self, key: str, action: str = "write") -> Iterator[None]:
        from boto3.exceptions import Boto3Error  # type: ignore[import-untyped]
        from botocore.exceptions import BotoCoreError, ClientError

        try:
            yield
        except (ClientError, BotoCoreError, Boto3Error) as error:  # Boto3Error: upload_file's S3UploadFailedError
            raise StorageError(key, self.describe(), error, action) from error

    def write_bytes(self, key: str, data: bytes) -> None:
        name = self._object(key)
        with self._failed_write_is_storage_error(key):
            self.client.put_object(Bucket=self.bucket, Key=name, Body=data)

    def read_bytes(self, key: str) -> bytes:
        with self._missing_is_key_error(key):
            body = self.client.get_object(Bucket=self.bucket, Key=self._object(key))["Body"]
        with body:
            return cast(bytes, body.read())

    def open_read(self, key: str) -> BinaryIO:
        with self._missing_is_key_error(key):
            return cast(BinaryIO, self.client.get_object(Bucket=self.bucket, Key=self._object(key))["Body"])

    def _head(self, key: str) -> dict[str, Any]:
        with self._missing_is_key_error(key):
            return cast(dict[str, Any], self.client.head_object(Bucket=self.bucket, Key=self._object(key)))

    def exists(self, key: str) -> bool:
        try:
            self._head(key)
        except StorageKeyError:
            return False
        return True

    def delete(self, key: str) -> None:
        name = self._object(key)
        with self._failed_write_is_storage_error(key, "delete"):
            self.client.delete_object(Bucket=self.bucket, Key=name)

    def list(self, prefix: str = "") -> list[str]:
        check_prefix(prefix)
        start = f"{self.prefix}/" if self.prefix else ""
        keys = []
        for page in self.client.get_paginator("list_objects_v2").paginate(Bucket=self.bucket, Prefix=start + prefix):
            keys += [entry["Key"][len(start) :] for entry in page.get("Contents", [])]
        return sorted(keys)

    def delete_prefix(self, prefix: str) -> None:
        keys = self.list(prefix)
        for first in range(0, len(keys), 1000):  # DeleteObjects takes at most 1000 keys a call
            batch = [{"Key": self._object(key)} for key in keys[first : first + 1000]]
            with self._failed_write_is_storage_error(prefix or "everything", "delete"):
                self.client.delete_objects(Bucket=self.bucket, Delete={"Objects": batch, "Quiet": True})

    def size(self, key: str) -> int:
        return int(self._head(key)["ContentLength"])

    def put_file(self, key: str, path: Path) -> None:
        name = self._object(key)
        with self._failed_write_is_storage_error(key):
            self.client.upload_file(str(path), self.bucket, name)

    def get_file(self, key: str, path: Path) -> None:
        self._download(key, Path(path))

    def _download(self, key: str, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_beside(path)
        try:
            with self._missing_is_key_error(key):
                self.client.download_file(self.bucket, self._object(key), str(tmp))
            tmp.replace(path)
        finally:
            tmp.unlink(missing_ok=True)

    @contextmanager
    def materialise(self, key: str) -> Iterator[Path]:
        etag = str(self._head(key).get("ETag", ""))
        path = self.cache_dir.joinpath(*key.split("/"))
        marker = path.with_name(f".{path.name}.etag")  # a hidden name: never a key's
        cached = path.is_file() and marker.is_file() and marker.read_text() == etag
        if not cached:
            self._download(key, path)
            write_file_atomically(marker, etag.encode())
        yield path

    def local_path(self, key: str) -> Path | None:
        check_key(key)
        return None
