"""The demo library under faults a user can hit: requests racing to create the same tag,
a data folder that cannot be written, an error the server did not expect.

The races run on a real server on loopback (uvicorn in a thread, the library's threads
behind it) as well as on the library itself, on SQLite and on PostgreSQL, many rounds,
so that requests really do meet; a round never waits on a clock, only on a barrier.
"""

from __future__ import annotations

import http.client
import json
import shutil
import socket
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from sqlmodel import col, select

from app.api.main import create_app
from app.library.demo_files import Demonstration
from app.library.exports import export_imitation, zip_directory
from app.library.filters import DemoFilter
from app.models import Demo, DemoSource, DemoStatus, DemoUpdate, Tag
from app.studio import Studio

THREADS = 12
ROUNDS = 8
"""Twelve requests released together, eight rounds. On the code before the fix (a
lookup-then-insert of the tag) the first round already failed, in every run; the other
rounds make a lucky pass unlikely."""


@contextmanager
def served(studio: Studio) -> Iterator[tuple[str, int]]:
    """The API on `studio`, served by a real uvicorn on loopback; yields (host, port)."""
    app = create_app(studio.settings)
    app.state.studio.close()
    app.state.studio = studio
    listening = socket.socket()
    listening.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [listening]}, daemon=True)
    thread.start()
    give_up_at = time.monotonic() + 60  # a guard against a hang, not a timing assertion
    while not server.started:
        assert thread.is_alive() and time.monotonic() < give_up_at, "uvicorn did not start"
        time.sleep(0.01)
    try:
        yield listening.getsockname()
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        listening.close()


def ask(connection: http.client.HTTPConnection, method: str, path: str, body: Any = None) -> tuple[int, Any]:
    """One request on `connection` (kept open): the status and the JSON body."""
    payload = None if body is None else json.dumps(body)
    connection.request(method, path, body=payload, headers={"Content-Type": "application/json"})
    response = connection.getresponse()
    content = response.read()
    try:
        return response.status, json.loads(content or b"null")
    except ValueError:  # not JSON: Starlette's own plain-text 500, say
        return response.status, content.decode(errors="replace")


def race(calls: list[Callable[[], Any]]) -> list[Any]:
    """Run the calls in threads released together; each one's result or the exception it raised."""
    barrier = threading.Barrier(len(calls))

    def run(call: Callable[[], Any]) -> Any:
        barrier.wait()
        try:
            return call()
        except Exception as error:
            return error

    with ThreadPoolExecutor(len(calls)) as pool:
        return list(pool.map(run, calls))


def tags_named(studio: Studio, name: str) -> list[Tag]:
    with studio.db.session() as session:
        return list(session.exec(select(Tag).where(col(Tag.name) == name)).all())


# -- tags created by requests that meet -------------------------------------------------


@pytest.mark.both_databases
def test_saves_and_edits_racing_to_add_a_new_tag_all_succeed(studio, add_demo, expert_takes, backend):
    """PATCH (three callers per demo), bulk tagging and new saves, all adding one new tag."""
    demos = [add_demo("base", i).id for i in range(4)]
    for round_number in range(ROUNDS):
        tag = f"brand-new-{round_number}"
        calls: list[Callable[[], Any]] = [
            *(lambda i=i, t=tag: studio.library.update(demos[i % 4], DemoUpdate(tags=[t, "shared"])) for i in range(8)),
            *(lambda t=tag: studio.library.bulk_tag(demos, [t], []) for _ in range(2)),
            *(lambda t=tag: studio.library.add(expert_takes["base"][0], "base", tags=[t]) for _ in range(2)),
        ]
        results = race(calls)
        failures = [r for r in results if isinstance(r, Exception)]
        assert failures == [], f"round {round_number}: {failures[0]!r}"
        assert len(tags_named(studio, tag)) == 1
        added = [r.id for r in results[-2:]]
        tagged = studio.library.ids_matching(DemoFilter(tag=[tag]))
        assert tagged == sorted([*demos, *added])


@pytest.mark.both_databases
def test_parallel_patches_of_a_new_tag_answer_200_and_keep_their_connections(studio, add_demo, backend):
    demos = [add_demo("base", i).id for i in range(4)]
    with served(studio) as (host, port):
        connections = [http.client.HTTPConnection(host, port, timeout=30) for _ in range(THREADS)]
        for round_number in range(ROUNDS):
            tag = f"brand-new-{round_number}"

            def patch_twice(i: int, tag: str = tag) -> tuple[int, int, bool]:
                connection = connections[i]
                first, _ = ask(connection, "PATCH", f"/api/demos/{demos[i % 4]}", {"tags": [tag]})
                socket_before = connection.sock
                second, body = ask(connection, "GET", f"/api/demos/{demos[i % 4]}")
                assert tag in body["tags"]
                # http.client reconnects silently after a "Connection: close"; the same
                # socket after both answers means the server kept the connection.
                return first, second, socket_before is not None and connection.sock is socket_before

            results = race([lambda i=i: patch_twice(i) for i in range(THREADS)])
            assert results == [(200, 200, True)] * THREADS, f"round {round_number}: {results}"
            assert len(tags_named(studio, tag)) == 1
            assert studio.library.ids_matching(DemoFilter(tag=[tag])) == demos
        for connection in connections:
            connection.close()


def test_an_unexpected_error_answers_json_and_keeps_the_connection(studio, add_demo):
    """A demo whose file vanished from the data folder: its page fails, the server does not."""
    demo = add_demo("base", 0)
    studio.library.file_of(demo).unlink()
    with served(studio) as (host, port):
        connection = http.client.HTTPConnection(host, port, timeout=30)
        status, body = ask(connection, "GET", f"/api/demos/{demo.id}")
        assert status == 500
        assert f"demo-{demo.id:06d}.npz" in body["detail"]
        socket_before = connection.sock
        assert ask(connection, "GET", "/api/health")[0] == 200
        assert connection.sock is socket_before is not None
        connection.close()


# -- imports into a data folder that cannot be written ----------------------------------


@pytest.fixture
def upload(tmp_path: Path, expert_takes: dict[str, list[Demonstration]]) -> bytes:
    """Two base takes as a zipped imitation dataset, as a user would upload them."""
    items = []
    for i, take in enumerate(expert_takes["base"][:2]):
        plain = replace(take, infos=json.loads(json.dumps(take.infos, default=float)))
        items.append((Demo(id=i + 1, task="base", start=take.meta["start"]), plain))
    folder = export_imitation(items, tmp_path / "upload")
    return zip_directory(folder, tmp_path / "upload.zip").read_bytes()


def post_import(client, upload: bytes):
    return client.post(
        "/api/demos/import", params={"task": "base"}, files={"file": ("demos.zip", upload, "application/zip")}
    )


def data_folder_contents(studio: Studio) -> list[str]:
    """What the data folder holds, the database's own files aside."""
    root = studio.settings.data_dir
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if not p.name.startswith("studio.db"))


def assert_nothing_was_written(studio: Studio, client, before: list[str]) -> None:
    assert client.get("/api/demos", params={"status": "recording"}).json()["total"] == 0
    for status in DemoStatus:
        assert studio.library.search(DemoFilter(status=status.value))[1] == 0
    assert studio.library.recover_interrupted() == []  # a restart finds nothing to mark incomplete
    assert data_folder_contents(studio) == before  # no file, no scratch folder


@pytest.mark.both_databases
def test_an_import_into_an_unwritable_demos_folder_answers_507_and_leaves_nothing(studio, client, upload, backend):
    demos_folder = studio.settings.data_dir / "demos"
    shutil.rmtree(demos_folder, ignore_errors=True)
    demos_folder.write_text("not a folder")  # as root, chmod would not stop a write: this does
    before = data_folder_contents(studio)

    response = post_import(client, upload)
    assert response.status_code == 507
    detail = response.json()["detail"]
    assert "could not write demos/demo-" in detail and str(studio.settings.data_dir) in detail
    assert "File exists" in detail or "Not a directory" in detail
    assert_nothing_was_written(studio, client, before)

    demos_folder.unlink()  # writable again: the same upload imports
    response = post_import(client, upload)
    assert response.status_code == 201
    created = response.json()["created"]
    assert len(created) == 2
    listed = client.get("/api/demos", params={"source": DemoSource.imported.value}).json()["items"]
    assert sorted(d["id"] for d in listed) == sorted(created)
    assert all(d["status"] == "saved" and d["length"] > 0 for d in listed)
    assert all(studio.library.file_of(studio.library.get(i)).is_file() for i in created)


@pytest.mark.parametrize("backend", ["postgresql"], indirect=True)  # SQLite's file lives in the data folder
def test_an_import_with_no_data_folder_to_unpack_in_answers_507(studio, client, upload, backend, tmp_path):
    data = studio.settings.data_dir
    data.rename(tmp_path / "data-away")
    data.write_text("not a folder")

    response = post_import(client, upload)
    assert response.status_code == 507
    detail = response.json()["detail"]
    assert str(data) in detail and ("File exists" in detail or "Not a directory" in detail)
    assert client.get("/api/demos", params={"status": "recording"}).json()["total"] == 0
    assert data.read_text() == "not a folder"

    data.unlink()
    (tmp_path / "data-away").rename(data)
    assert post_import(client, upload).status_code == 201
    assert [p.name for p in data.iterdir() if p.name.startswith(".import-")] == []
