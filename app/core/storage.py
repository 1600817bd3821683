"""Storage: where the studio's blobs live (demo files, policy artifacts, job checkpoints,
robot run series, export caches).

A blob is named by a key, a POSIX relative path such as `demos/demo-000001.npz`; the
database rows hold these keys (a demo's `file_path`). Two storages:

- `LocalStorage(root)`: a folder, by default the data folder, so the keys are the paths
  the data folder always had. Writes go to a temporary name beside the target, are
  fsynced and renamed over it, and the folder is fsynced: a crash leaves the old file
  or the new one.
- `S3Storage(bucket, prefix)`: any S3-compatible store (AWS, MinIO, ...), through boto3
  (the optional extra `s3`, imported on first use). A write is a single PUT (an upload
  of a large file a multipart upload, which also appears whole or not at all), so
  readers see the old object or the new one. Credentials come from the standard AWS
  environment variables or config files.

`storage_from_settings` picks one from `DOLLY_STORAGE_URL` (docs/data.md, "Storage").
Where a library needs a real file (SB3's zip loader, onnxruntime), `materialise(key)`
gives one: the file itself for a folder, a copy in a local cache folder for S3.
"""

from __future__ import annotations

import abc
import hashlib
import os
import re
import shutil
import tempfile
import threading
import uuid
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, suppress
from pathlib import Path, PureWindowsPath
from typing import IO, TYPE_CHECKING, Any, BinaryIO, cast

if TYPE_CHECKING:
    from app.core.config import Settings

CHUNK_BYTES = 1 << 20
"""Read and copy in pieces of 1 MiB: large exports are never held in memory whole."""
BUCKET_NAME = re.compile(r"^[a-z0-9][a-z0-9.-]{1,61}[a-z0-9]$")
"""S3's bucket naming rule (3 to 63 lowercase letters, digits, dots and hyphens)."""


class StorageKeyError(KeyError):
    """Nothing is stored at this key."""

    def __init__(self, key: str, where: str = "") -> None:
        super().__init__(key)
        self.key = key
        self.where = where

    def __str__(self) -> str:  # KeyError's own would print the repr of the key alone
        return f"nothing is stored at {self.key!r}" + (f" in {self.where}" if self.where else "")


class StorageError(RuntimeError):
    """Writing to the storage failed: a folder that cannot be written (or is not a folder),
    a full disk, a store that refused. The server's fault, not the request's: the API
    answers 507 Insufficient Storage with this message, which names the key, the place and
    the reason (the OSError or S3 error, also kept as `__cause__`)."""

    def __init__(self, key: str, where: str, reason: BaseException | str, action: str = "write") -> None:
        super().__init__(f"could not {action} {key} in {where}: {reason}")
        self.key = key
        self.where = where
        self.reason = reason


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


def _check_prefix(prefix: str) -> str:
    """A listing prefix: '' (everything), a folder ('demos/') or the start of a key."""
    if prefix:
        check_key(prefix[:-1] if prefix.endswith("/") else prefix)
    return prefix


def _temporary_beside(path: Path) -> Path:
    # pid and a random part: two processes, or two threads of one, never share a name.
    return path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")


def sha256_of_file(path: Path) -> str:
    """The file's sha256 (hex), read in chunks."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        while chunk := handle.read(CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def _fsync_folder(folder: Path) -> None:
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def replace_atomically(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Replace `path` with what `write` writes to an open file: a temporary file in the same
    folder, fsynced, renamed over `path`, the folder fsynced. A crash leaves the old file or
    the new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary_beside(path)
    try:
        with tmp.open("wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)  # only left when the write failed part way
    _fsync_folder(path.parent)


def write_file_atomically(path: Path, content: bytes) -> None:
    """Replace `path` with `content` (see `replace_atomically`)."""
    replace_atomically(path, lambda handle: handle.write(content))


def _copy_atomically(source: Path, target: Path) -> None:
    with source.open("rb") as handle:
        replace_atomically(target, lambda out: shutil.copyfileobj(handle, out, CHUNK_BYTES))


class Storage(abc.ABC):
    """Blobs by key. Every method refuses a key that could leave the storage (ValueError);
    reading a key with nothing stored raises `StorageKeyError`; a write or delete that the
    storage cannot carry out raises `StorageError`."""

    @abc.abstractmethod
    def describe(self) -> str:
        """Where the blobs are, for messages: a folder or an `s3://` URL."""

    @abc.abstractmethod
    def write_bytes(self, key: str, data: bytes) -> None:
        """Store `data` at `key`, replacing what was there; readers see the old or the new."""

    @abc.abstractmethod
    def read_bytes(self, key: str) -> bytes: ...

    @abc.abstractmethod
    def open_read(self, key: str) -> BinaryIO:
        """A binary stream of the blob (close it): for large downloads, read in chunks."""

    def iter_chunks(self, key: str, chunk_bytes: int = CHUNK_BYTES) -> Iterator[bytes]:
        """The blob in pieces. The key is looked up at once (StorageKeyError now, not when
        the first piece is asked for), so a web route can answer 404 before it streams."""
        stream = self.open_read(key)

        def pieces() -> Iterator[bytes]:
            try:
                while piece := stream.read(chunk_bytes):
                    yield piece
            finally:
                stream.close()

        return pieces()

    @abc.abstractmethod
    def exists(self, key: str) -> bool: ...

    @abc.abstractmethod
    def delete(self, key: str) -> None:
        """Remove the blob; nothing stored there is no error."""

    @abc.abstractmethod
    def list(self, prefix: str = "") -> list[str]:
        """The keys starting with `prefix` (a folder such as 'demos/', or the start of a key), sorted."""

    @abc.abstractmethod
    def size(self, key: str) -> int:
        """The blob's size in bytes."""

    @abc.abstractmethod
    def put_file(self, key: str, path: Path) -> None:
        """Store the file at `path` under `key` (copied; streamed, never read whole)."""

    @abc.abstractmethod
    def get_file(self, key: str, path: Path) -> None:
        """Copy the blob to the file `path` (replaced atomically)."""

    @abc.abstractmethod
    def materialise(self, key: str) -> AbstractContextManager[Path]:
        """A context giving a real file with the blob's content, for libraries that need a
        path. Treat the file as read-only: for a folder it is the stored file itself."""

    @abc.abstractmethod
    def local_path(self, key: str) -> Path | None:
        """The blob's file when the storage is a folder on this machine; None for a remote
        store (use `materialise` to get a copy)."""

    def delete_prefix(self, prefix: str) -> None:
        """Remove every blob whose key starts with `prefix`."""
        for key in self.list(prefix):
            self.delete(key)


class LocalStorage(Storage):
    """A folder: key `a/b.npz` is the file `<root>/a/b.npz`."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def __repr__(self) -> str:
        return f"LocalStorage({str(self.root)!r})"

    def describe(self) -> str:
        return f"the folder {self.root}"

    def _path(self, key: str) -> Path:
        return self.root.joinpath(*check_key(key).split("/"))

    @contextmanager
    def _failed_write_is_storage_error(self, key: str, action: str = "write") -> Iterator[None]:
        try:
            yield
        except OSError as error:
            raise StorageError(key, self.describe(), error, action) from error

    def write_bytes(self, key: str, data: bytes) -> None:
        path = self._path(key)
        with self._failed_write_is_storage_error(key):
            write_file_atomically(path, data)

    def read_bytes(self, key: str) -> bytes:
        path = self._path(key)
        try:
            return path.read_bytes()
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError) as error:
            raise StorageKeyError(key, self.describe()) from error

    def open_read(self, key: str) -> BinaryIO:
        path = self._path(key)
        try:
            return path.open("rb")
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError) as error:
            raise StorageKeyError(key, self.describe()) from error

    def exists(self, key: str) -> bool:
        return self._path(key).is_file()

    def delete(self, key: str) -> None:
        path = self._path(key)
        if path.is_dir():
            return
        # Nothing stored there is no error, even when a folder on the way is a file.
        with self._failed_write_is_storage_error(key, "delete"), suppress(FileNotFoundError, NotADirectoryError):
            path.unlink()

    def list(self, prefix: str = "") -> list[str]:
        _check_prefix(prefix)
        folder = self.root.joinpath(*[p for p in prefix.rpartition("/")[0].split("/") if p])
        if not folder.is_dir():
            return []
        keys = []
        for path in folder.rglob("*"):
            relative = path.relative_to(self.root)
            if path.is_file() and not any(part.startswith(".") for part in relative.parts):
                key = relative.as_posix()
                if key.startswith(prefix):
                    keys.append(key)
        return sorted(keys)

    def size(self, key: str) -> int:
        path = self._path(key)
        if not path.is_file():
            raise StorageKeyError(key, self.describe())
        return path.stat().st_size

    def put_file(self, key: str, path: Path) -> None:
        target = self._path(key)
        # Opened first: a missing source is the caller's error (FileNotFoundError), not the storage's.
        with Path(path).open("rb") as source, self._failed_write_is_storage_error(key):
            replace_atomically(target, lambda out: shutil.copyfileobj(source, out, CHUNK_BYTES))

    def get_file(self, key: str, path: Path) -> None:
        source = self._path(key)
        if not source.is_file():
            raise StorageKeyError(key, self.describe())
        _copy_atomically(source, Path(path))

    @contextmanager
    def materialise(self, key: str) -> Iterator[Path]:
        path = self._path(key)
        if not path.is_file():
            raise StorageKeyError(key, self.describe())
        yield path

    def local_path(self, key: str) -> Path | None:
        return self._path(key)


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
        _check_prefix(prefix)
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
        tmp = _temporary_beside(path)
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


def storage_from_settings(settings: Settings) -> Storage:
    """The data folder, or the S3 store of `DOLLY_STORAGE_URL` (its cache in `<data dir>/cache`)."""
    parsed = parse_storage_url(settings.storage_url)
    if parsed is None:
        return LocalStorage(settings.data_dir)
    bucket, prefix = parsed
    return S3Storage(bucket, prefix, endpoint_url=settings.s3_endpoint_url, cache_dir=settings.storage_cache_dir)
