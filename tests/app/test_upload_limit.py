"""An upload over the limit is refused as soon as it passes it, on a real `dolly serve`.

The studio runs as a process of its own (uvicorn on loopback, DOLLY_MAX_UPLOAD_MB=8), so
that its memory is its own to measure (/proc/<pid>/status) and its spool folder (TMPDIR)
its own to look into. A client streams a 600 MB multipart upload in chunks, counting what
it has handed to the connection: the server answers 413 and closes the connection near
the limit, its peak memory hardly grows, and nothing is spooled, kept or imported.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Iterator
from dataclasses import replace
from http.client import HTTPConnection
from pathlib import Path

import httpx
import pytest

from app.library.demo_files import Demonstration
from app.library.exports import export_imitation, zip_directory
from app.models import Demo
from tests.app.test_serve import free_port, http
from tests.test_graceful_stop import Output, start_dolly, wait_until

MIB = 1024 * 1024
LIMIT_MB = 8
UPLOAD_MB = 600
SLACK_BYTES = 16 * MIB
"""What may pass the limit before the server stops reading: its multipart framing (1 MiB)
and what the loopback socket's buffers hold (a few MiB)."""
RSS_GROWTH_MAX_BYTES = 64 * MIB
BOUNDARY = "dolly-upload-limit-test"


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen[str], Path, Output]]:
    """`dolly serve` with an 8 MB upload limit; its base URL, process, spool folder, output."""
    port, spool = free_port(), tmp_path / "spool"
    spool.mkdir()
    server, output = start_dolly(
        "serve",
        "--port",
        str(port),
        DOLLY_DATA_DIR=str(tmp_path / "data"),
        DOLLY_MAX_UPLOAD_MB=str(LIMIT_MB),
        TMPDIR=str(spool),
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until(lambda: http("GET", f"{url}/api/health")[0] == 200, "dolly serve to answer")
        yield url, server, spool, output
    finally:
        server.kill()
        server.wait(timeout=30)


def status_kib(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no {field} in /proc/{pid}/status")


def big_files_held(pid: int, spool: Path, at_least: int) -> list[str]:
    """Files of `at_least` bytes that the server holds open, or that lie in its spool folder."""
    found = [str(path) for path in spool.rglob("*") if path.is_file() and path.stat().st_size >= at_least]
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = fd.readlink()
            # The database and its write-ahead log are the studio's, not an upload's.
            if fd.stat().st_size >= at_least and not target.name.startswith("studio.db"):
                found.append(str(target))
        except OSError:
            pass  # closed while we looked
    return found


def multipart_head(filename: str = "demos.zip") -> bytes:
    return (
        f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="file"; filename="{filename}"\r\n'
        "Content-Type: application/zip\r\n\r\n"
    ).encode()


def test_a_600_mb_chunked_upload_stops_near_the_limit_and_the_server_stays_small(served):
    url, server, spool, _ = served
    # The peak of the server's resident memory from now on (writing 5 resets VmHWM).
    Path(f"/proc/{server.pid}/clear_refs").write_text("5")
    rss_before = status_kib(server.pid, "VmRSS")
    yielded = 0

    def body() -> Iterator[bytes]:
        nonlocal yielded
        chunk = os.urandom(MIB)  # incompressible, as a real zip
        for part in (multipart_head(), *([chunk] * UPLOAD_MB), f"\r\n--{BOUNDARY}--\r\n".encode()):
            yielded += len(part)
            yield part

    headers = {"content-type": f"multipart/form-data; boundary={BOUNDARY}"}
    response = httpx.post(f"{url}/api/demos/import", content=body(), headers=headers, timeout=120)

    assert response.status_code == 413, response.text
    assert "limit" in response.json()["detail"]
    assert response.headers["connection"] == "close"
    assert yielded <= LIMIT_MB * MIB + SLACK_BYTES, f"the client sent {yielded / MIB:.0f} MiB"
    peak_growth = status_kib(server.pid, "VmHWM") - rss_before
    print(f"sent {yielded / MIB:.1f} MiB of {UPLOAD_MB}; the server's peak grew by {peak_growth / MIB:.1f} MiB")
    assert peak_growth < RSS_GROWTH_MAX_BYTES, f"the server's memory grew by {peak_growth / MIB:.0f} MiB"
    assert big_files_held(server.pid, spool, at_least=MIB) == []
    assert http("GET", f"{url}/api/demos")[1]["total"] == 0


def test_a_declared_length_over_the_limit_is_refused_before_the_body_is_sent(served):
    url, _, _, _ = served
    connection = HTTPConnection(url.removeprefix("http://"), timeout=60)
    connection.putrequest("POST", "/api/demos/import")
    connection.putheader("Content-Type", f"multipart/form-data; boundary={BOUNDARY}")
    connection.putheader("Content-Length", str(UPLOAD_MB * MIB))
    connection.endheaders()  # and not one byte of the body: the answer comes all the same
    response = connection.getresponse()
    assert response.status == 413
    assert "limit" in json.loads(response.read())["detail"]
    connection.close()


def test_an_upload_under_the_limit_is_imported_from_its_spooled_file(served, tmp_path, expert_takes):
    url, server, spool, _ = served
    items = []
    for i, take in enumerate(expert_takes["base"] * 3):  # 18 takes: about 1.3 MB zipped
        plain: Demonstration = replace(take, infos=json.loads(json.dumps(take.infos, default=float)))
        items.append((Demo(id=i + 1, task="base", start=take.meta["start"]), plain))
    upload = zip_directory(export_imitation(items, tmp_path / "upload"), tmp_path / "upload.zip").read_bytes()
    assert MIB < len(upload) < LIMIT_MB * MIB  # spooled to a file (over 1 MiB), yet allowed

    files = {"file": ("demos.zip", upload, "application/zip")}
    response = httpx.post(f"{url}/api/demos/import", params={"tag": "limit-test"}, files=files, timeout=120)

    assert response.status_code == 201, response.text
    assert len(response.json()["created"]) == len(items)
    listed = httpx.get(f"{url}/api/demos", params={"tag": "limit-test"}, timeout=30).json()
    assert listed["total"] == len(items)
    assert big_files_held(server.pid, spool, at_least=MIB) == []
