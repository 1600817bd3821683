"""Service settings: one pydantic-settings `Settings`, overridable by environment.

Every variable is `DOLLY_<NAME>`: `DOLLY_DATA_DIR`, `DOLLY_DATABASE_URL`,
`DOLLY_HOST`, `DOLLY_PORT`, `DOLLY_SECRET_KEY`, `DOLLY_MAX_UPLOAD_MB`,
`DOLLY_STORAGE_URL`, `DOLLY_S3_ENDPOINT_URL`, ... A `.env` file in the working directory
is read too.

Storage (`app.core.storage`, docs/data.md "Storage"): with `DOLLY_STORAGE_URL` unset, demo
files, policy artifacts, job checkpoints, run series and export caches live in the data
folder. `DOLLY_STORAGE_URL=s3://bucket/prefix` puts them in an S3-compatible store
instead (`DOLLY_S3_ENDPOINT_URL` for one that is not AWS, such as MinIO; credentials
from the standard `AWS_*` variables); the data folder then keeps the SQLite database
(by default), the local cache of downloaded blobs and the workers' scratch folders.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.core.stick_mapping import StickMapping
from app.core.storage_names import parse_storage_url

DEFAULT_SECRET_KEY = "change-this-secret"
"""The secret shipped before the studio made its own; refused beyond loopback."""
KNOWN_SECRETS = frozenset(
    {DEFAULT_SECRET_KEY, "changeme", "change-me", "secret", "dolly", "password", "dev", "test", "example"}
)
"""Secrets seen in examples and defaults: nobody's own, so refused beyond loopback."""
SECRET_MIN_BYTES = 32
SECRET_FILE = "secret_key"
"""In the data folder: the secret the studio made itself (loopback, DOLLY_SECRET_KEY unset)."""
MAKE_A_SECRET = 'python -c "import secrets; print(secrets.token_urlsafe(32))"'
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")
WILDCARD_BINDS = ("0.0.0.0", "::", "")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="DOLLY_", env_file=".env", extra="ignore")

    data_dir: Path = Path("data")
    """Where the database (by default), demo files and artifacts live."""
    database_url: str | None = None
    """SQLAlchemy URL; defaults to SQLite at `<data_dir>/studio.db`."""
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    secret_key: str | None = None
    """Signs the session cookies. Unset on loopback, the studio makes one and keeps it in
    `<data_dir>/secret_key`; beyond loopback it must be set: 32 bytes or more, your own."""
    auth: Literal["auto", "local", "accounts"] = "auto"
    """`local`: the loopback single-user mode (a browser signs in with the one-time link
    `dolly up` prints; scripts on this machine need no token); `accounts`: sign in or an
    API token for every request; `auto`: local on loopback, accounts beyond."""
    allowed_hosts: str = ""
    """Comma-separated host names the studio serves under, besides the loopback names and
    DOLLY_HOST (the Host header of every request must be one: this defeats DNS rebinding)."""
    allowed_origins: str = ""
    """Comma-separated origins (`https://studio.example.com`) whose pages may send changes and
    open WebSockets, besides the studio's own."""
    secure_cookies: bool = False
    """Send the session cookie only over HTTPS (set it behind a TLS proxy)."""
    max_upload_mb: float = Field(default=200.0, gt=0)
    """Largest accepted upload (dataset imports), in megabytes."""
    recorder_flush_steps: int = Field(default=30, ge=1)
    """A recording in progress is written to disk every this many steps (1 s at 30 Hz)."""
    outliers_by_operator: bool = False
    """Judge a take's outliers against the same operator's takes only (besides the same task
    and source), for a studio where filmmakers with different styles record."""
    worker_heartbeat_s: float = Field(default=2.0, gt=0)
    """How often a worker refreshes the heartbeat of the job it runs (and checks for cancel)."""
    worker_stale_after_s: float = Field(default=30.0, gt=0)
    """A running job whose heartbeat is older than this lost its worker and is queued again."""
    database_reconnect_s: float = Field(default=120.0, ge=0, le=3600)
    """How long a worker's database call keeps trying while the database is unreachable
    (a PostgreSQL restart or failover) before the call fails."""
    agent_heartbeat_s: float = Field(default=1.0, gt=0, le=60)
    """How often a robot agent heartbeats (told in `welcome`); three missed and it shows offline."""
    viewer_port: int = Field(default=8080, ge=1, le=65535)
    """Port of the 3D viewer (viser) that `dolly up` starts beside the API."""
    viewer_dev_panel: bool = False
    """Show viser's developer controls (websocket URL, Dev Settings, scene tree) in the 3D
    view at once; by default they wait behind its settings button (app/viewer/server.py)."""
    frontend_dir: Path = Path(__file__).resolve().parents[2] / "frontend" / "dist"
    """The built browser UI, served at `/` (`make run` builds it)."""
    teleop_mapping: StickMapping = Field(default_factory=StickMapping)
    """Gamepad axes and buttons for teleop (JSON in `DOLLY_TELEOP_MAPPING`; see app/teleop/mapping.py)."""
    storage_url: str | None = None
    """Where demo files and artifacts live: unset, the data folder; `s3://bucket/prefix` for an
    S3-compatible store (needs the `s3` extra, boto3)."""
    s3_endpoint_url: str | None = None
    """The S3 API's URL for a store that is not AWS (MinIO: `http://127.0.0.1:9000`); unset, AWS's."""

    @model_validator(mode="after")
    def _default_database(self) -> Settings:
        if self.database_url is None:
            self.database_url = f"sqlite:///{(self.data_dir / 'studio.db').as_posix()}"
        return self

    @model_validator(mode="after")
    def _check_storage(self) -> Settings:
        parse_storage_url(self.storage_url)  # an unknown scheme or a bad bucket: a clear error now
        if self.s3_endpoint_url is not None and not self.s3_endpoint_url.startswith(("http://", "https://")):
            raise ValueError(f"DOLLY_S3_ENDPOINT_URL must be an http:// or https:// URL, got {self.s3_endpoint_url!r}")
        return self

    @property
    def storage_cache_dir(self) -> Path:
        """Local copies of blobs downloaded from a remote storage (safe to delete)."""
        return self.data_dir / "cache"

    @property
    def demos_dir(self) -> Path:
        """Demo files, with the default (local) storage."""
        return self.data_dir / "demos"

    @property
    def max_upload_bytes(self) -> int:
        return int(self.max_upload_mb * 1024 * 1024)

    @property
    def local_mode(self) -> bool:
        """The loopback single-user mode (see `auth`)."""
        if self.auth == "auto":
            return is_loopback(self.host)
        return self.auth == "local"

    @property
    def host_allow_list(self) -> frozenset[str]:
        """Host names (no port) a request's Host header may name; `*` allows any."""
        names = {*LOOPBACK_HOSTS, *_comma_list(self.allowed_hosts)}
        if self.host not in WILDCARD_BINDS:
            names.add(self.host)
        return frozenset(name.lower().strip("[]") for name in names)

    @property
    def origin_allow_list(self) -> frozenset[str]:
        return frozenset(origin.rstrip("/").lower() for origin in _comma_list(self.allowed_origins))

    def resolved_secret(self) -> str:
        """DOLLY_SECRET_KEY, or the studio's own from the data folder (made on first use)."""
        if self.secret_key:
            return self.secret_key
        path = self.data_dir / SECRET_FILE
        if not path.is_file():
            self.data_dir.mkdir(parents=True, exist_ok=True)
            # Written under a temporary name with 0600 and renamed: a second process never
            # reads half a secret, and no other user on the machine reads it at all.
            temporary = path.with_name(f".{SECRET_FILE}.{os.getpid()}")
            descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(descriptor, "w") as file:
                file.write(secrets.token_urlsafe(SECRET_MIN_BYTES))
            try:
                os.link(temporary, path)  # fails if another process made it first: keep theirs
            except FileExistsError:
                pass
            finally:
                temporary.unlink()
        return path.read_text().strip()

    def check_safe_to_serve(self) -> None:
        """Refuse to serve beyond loopback without a strong secret of one's own, or in the
        single-user mode (which trusts whoever can reach the port)."""
        if is_loopback(self.host):
            return
        secret = self.secret_key or ""
        how = f"make one with: {MAKE_A_SECRET}"
        if not secret:
            raise ValueError(f"refusing to serve on {self.host}: set DOLLY_SECRET_KEY beyond loopback ({how})")
        if secret.strip().lower() in KNOWN_SECRETS:
            raise ValueError(f"refusing to serve on {self.host}: DOLLY_SECRET_KEY is a published example ({how})")
        if len(secret.encode()) < SECRET_MIN_BYTES:
            raise ValueError(
                f"refusing to serve on {self.host}: DOLLY_SECRET_KEY has {len(secret.encode())} bytes, "
                f"at least {SECRET_MIN_BYTES} are needed ({how})"
            )
        if self.local_mode:
            raise ValueError(
                f"refusing to serve on {self.host} with DOLLY_AUTH=local: the single-user mode is for "
                "loopback only (unset DOLLY_AUTH, or set it to accounts)"
            )


def _comma_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


@lru_cache
def get_settings() -> Settings:
    return Settings()
