"""The queue's calls while the database is away: tried again until it is back, up to the
settings' deadline, and never for a bad query. A real PostgreSQL server on loopback,
stopped and started under the calls (tests/postgres.py)."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import text
from sqlalchemy.exc import OperationalError, ProgrammingError

from app.core.config import Settings
from app.core.db import is_disconnect, retry_on_disconnect
from app.jobs.queue import JobQueue
from app.models import JobKind
from app.studio import Studio
from tests.postgres import PostgresServer


@pytest.fixture
def postgres_studio(tmp_path: Path, postgres_server: PostgresServer, postgres_template: str) -> Iterator[Studio]:
    url = postgres_server.create_database(template=postgres_template)
    studio = Studio(Settings(data_dir=tmp_path / "data", database_url=url, database_reconnect_s=30))
    yield studio
    studio.close()


@pytest.fixture
def running_job(postgres_studio: Studio) -> tuple[JobQueue, int]:
    queue = JobQueue(postgres_studio.db)
    job_id = queue.submit(JobKind.train, {"algo": "ppo"}).id
    assert queue.claim("w1") is not None
    return queue, job_id


def test_a_call_made_while_postgresql_is_down_completes_once_it_is_back(
    running_job: tuple[JobQueue, int], postgres_server: PostgresServer, caplog: pytest.LogCaptureFixture
) -> None:
    queue, job_id = running_job
    postgres_server.stop()
    call = threading.Thread(target=queue.report, args=(job_id, 2048, 0.5, {"mean_return": 1.5}))
    try:
        with caplog.at_level(logging.WARNING, logger="dolly.db"):
            call.start()
            while "report: database unreachable, retrying" not in caplog.text:  # it waits out the outage
                assert call.is_alive(), caplog.text
                time.sleep(0.05)
    finally:
        postgres_server.start()
    call.join(timeout=60)
    assert not call.is_alive()
    job = queue.get(job_id)
    assert job.timesteps_done == 2048 and job.progress == 0.5
    assert [(m.timesteps, m.values) for m in queue.metrics(job_id)] == [(2048, {"mean_return": 1.5})]


def test_past_the_deadline_the_call_fails_with_a_disconnect_and_nothing_is_written(
    running_job: tuple[JobQueue, int], postgres_server: PostgresServer, postgres_studio: Studio
) -> None:
    queue, job_id = running_job
    postgres_studio.settings.database_reconnect_s = 1.0
    raised: list[BaseException] = []

    def report() -> None:
        try:
            queue.report(job_id, 4096, 0.9, {"mean_return": 2.0})
        except Exception as error:
            raised.append(error)

    postgres_server.stop()
    call = threading.Thread(target=report)
    try:
        call.start()
        # A call that ignored its 1 s deadline would still be retrying on the fixture's 30 s.
        call.join(timeout=20)
        assert not call.is_alive(), "the call is still retrying past its deadline"
    finally:
        postgres_server.start()
    assert len(raised) == 1 and isinstance(raised[0], OperationalError), raised
    assert is_disconnect(raised[0])  # what the worker's loop recognises and waits out
    assert queue.get(job_id).timesteps_done == 0 and queue.metrics(job_id) == []
    queue.report(job_id, 4096, 0.9, {"mean_return": 2.0})  # the same queue works again at once
    assert queue.get(job_id).timesteps_done == 4096


def test_a_bad_query_is_not_tried_again(postgres_studio: Studio) -> None:
    attempts = 0

    @retry_on_disconnect(deadline_s=30)
    def bad_query() -> None:
        nonlocal attempts
        attempts += 1
        with postgres_studio.db.engine.connect() as connection:
            connection.execute(text("SELECT no_such_column FROM jobs"))

    with pytest.raises(ProgrammingError):
        bad_query()
    assert attempts == 1
