"""Storage: where the studio's blobs live (demo files, policy artifacts, job checkpoints,
robot run series, export caches).

A blob is named by a key, a POSIX relative path such as `demos/demo-000001.npz`
(`app.core.storage_names` checks them); the database rows hold these keys (a demo's
`file_path`). Two storages, both a `Storage`:

- `LocalStorage(root)`, here: a folder, by default the data folder, so the keys are the
  paths the data folder always had. Writes go to a temporary name beside the target, are
  fsynced and renamed over it, and the folder is fsynced: a crash leaves the old file
  or the new one.
- `S3Storage` (`app.core.s3_storage`): any S3-compatible store.

`storage_from_settings` (`app.core.storage_choice`) picks one from `DOLLY_STORAGE_URL`
(docs/data.md, "Storage"). Where a library needs a real file (SB3's zip loader,
onnxruntime), `materialise(key)` gives one: the file itself for a folder, a copy in a
local cache folder for S3.
"""

from __future__ import annotations

import abc
import hashlib
import os
import shutil
import uuid
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager, suppress
from pathlib import Path
from typing import IO, BinaryIO

from app.core.storage_names import check_key, check_prefix

CHUNK_BYTES = 1 << 20
"""Read and copy in pieces of 1 MiB: large exports are never held in memory whole."""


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


def temporary_beside(path: Path) -> Path:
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
    tmp = temporary_beside(path)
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
        check_prefix(prefix)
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
