"""`dolly bench library`: list and tag-update latency with thousands of demos, and save time.

A fresh SQLite library in a temporary folder is filled with `demos` rows (metadata
and tags as the studio writes them, without files: queries never read files), then:

- a filtered list query through the REST API (in-process, FastAPI included): p50/p95;
- a tag update (`PATCH /api/demos/{id}`): p50/p95;
- saving a 1,500-step demonstration (file, fsync, quality, outlier refresh): p50/p95;

each next to `GET /api/health` measured in the same run as the baseline. It stands with the
API (not the library) because it measures the server over the library.
"""

from __future__ import annotations

import random
import tempfile
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import insert, text

from app.core.config import Settings
from app.library.demo_files import Demonstration
from app.library.filters import DemoFilter
from app.models import Demo, DemoSource, DemoStatus, DemoTagLink, Tag
from app.studio import Studio

GOALS_MS = {"list_p95": 50.0, "save_p95": 100.0}
TAGS = ("synthetic", "warm", "night", "keeper", "wobbly", "slow", "fast", "review")
OPERATORS = ("ana", "ben", "chloe", "steady", "eager")
STARTS = ("P1", "P2", "P3", "P4", "P5", "random")


def fill_library(studio: Studio, count: int, seed: int = 0) -> None:
    """Insert `count` demo rows with plausible metadata and one to three tags each."""
    rng = random.Random(seed)
    start_time = datetime.now(UTC) - timedelta(days=90)
    with studio.db.engine.begin() as connection:
        connection.execute(insert(Tag), [{"id": i + 1, "name": name} for i, name in enumerate(TAGS)])
        rows: list[dict[str, Any]] = []
        links: list[dict[str, int]] = []
        for demo_id in range(1, count + 1):
            created = start_time + timedelta(minutes=rng.uniform(0, 90 * 24 * 60))
            rows.append(
                {
                    "id": demo_id,
                    "task": rng.choice(("base", "full")),
                    "start": rng.choice(STARTS),
                    "source": DemoSource.teleop.value,
                    "status": DemoStatus.saved.value,
                    "created_at": created,
                    "updated_at": created,
                    "deleted_at": None,
                    "file_path": f"demos/demo-{demo_id:06d}.npz",
                    "sha256": "0" * 64,
                    "size_bytes": 100_000,
                    "rating": rng.choice((None, 1, 2, 3, 4, 5)),
                    "notes": rng.choice(("", "", "nice ease-out", "wobbly")),
                    "excluded": rng.random() < 0.05,
                    "operator": rng.choice(OPERATORS),
                    "length": rng.randint(250, 600),
                    "duration_s": rng.uniform(8, 20),
                    "success": rng.random() < 0.9,
                    "final_area_error": rng.uniform(0, 0.5),
                    "final_x_error": rng.uniform(0, 6),
                    "final_y_error": rng.uniform(0, 4),
                    "path_length_m": rng.uniform(3, 6),
                    "jerk": rng.uniform(1e4, 3e4),
                    "jerk_per_action": {},
                    "outlier": False,
                    "outlier_reasons": [],
                }
            )
            for tag_id in rng.sample(range(1, len(TAGS) + 1), rng.randint(1, 3)):
                links.append({"demo_id": demo_id, "tag_id": tag_id})
        connection.execute(insert(Demo), rows)
        connection.execute(insert(DemoTagLink), links)
    if studio.db.dialect == "postgresql":
        with studio.db.engine.begin() as connection:
            for table in ("demos", "tags"):  # ids were given: move the sequences past them
                sequence = f"pg_get_serial_sequence('{table}', 'id')"
                connection.execute(text(f"SELECT setval({sequence}, (SELECT max(id) FROM {table}))"))
        # A bulk load leaves the planner without statistics until autovacuum gets to it;
        # measure the library as it runs day to day, with them.
        with studio.db.engine.connect().execution_options(isolation_level="AUTOCOMMIT") as connection:
            connection.execute(text("ANALYZE"))


def long_take(steps: int = 1500) -> Demonstration:
    """A real 1,500-step take: the robot holding still until the episode limit."""
    from robot.envs.dolly_in import DollyInEnv

    env = DollyInEnv(task="full", max_steps=steps, start="P3")
    obs, _ = env.reset(seed=0)
    observations, actions, rewards, infos = [obs], [], [], []
    action = np.zeros(4, dtype=np.float32)
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        actions.append(action)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    env.close()
    count = len(actions)
    return Demonstration(
        obs=np.array(observations),
        acts=np.array(actions),
        rews=np.array(rewards),
        infos=infos,
        terminal=False,
        timestamps=np.arange(count + 1) / 30.0,
        operator_input=np.zeros((count, 6)),
        meta={"task": "full"},
    )


def _latencies_ms(call: Callable[[int], Any], repeats: int) -> dict[str, float]:
    for i in range(min(5, repeats)):
        call(i)
    samples = []
    for i in range(repeats):
        start = time.perf_counter()
        call(i)
        samples.append((time.perf_counter() - start) * 1000)
    values = np.array(samples)
    return {
        "p50_ms": round(float(np.percentile(values, 50)), 2),
        "p95_ms": round(float(np.percentile(values, 95)), 2),
        "samples": repeats,
    }


def bench_library(
    demos: int = 10_000, queries: int = 200, saves: int = 40, seed: int = 0, database_url: str | None = None
) -> dict[str, Any]:
    """The library's latencies on a fresh SQLite file, or on `database_url` (an empty database)."""
    from fastapi.testclient import TestClient

    from app.api.main import create_app

    rng = random.Random(seed)
    with tempfile.TemporaryDirectory(prefix="dolly-bench-") as folder:
        settings = Settings(data_dir=Path(folder) / "data", database_url=database_url)
        app = create_app(settings)
        studio: Studio = app.state.studio
        if studio.library.search(DemoFilter(), limit=1)[1]:
            raise ValueError("the benchmark fills its own library: give it an empty database")
        fill_library(studio, demos, seed)
        take = long_take()
        database = "sqlite (WAL)" if studio.db.dialect == "sqlite" else studio.db.dialect
        report: dict[str, Any] = {"demos": demos, "database": database, "save_steps": len(take)}
        with TestClient(app, base_url="http://127.0.0.1") as client:
            report["baseline_health"] = _latencies_ms(lambda i: client.get("/api/health"), queries)

            def list_query(i: int) -> None:
                params: dict[str, Any] = {
                    "task": rng.choice(("base", "full")),
                    "tag": rng.sample(TAGS, 2),
                    "rating_min": rng.choice((1, 2, 3)),
                    "excluded": "false",
                    "sort": rng.choice(("-created_at", "rating", "-length")),
                    "limit": 50,
                    "offset": rng.choice((0, 50, 500)),
                }
                response = client.get("/api/demos", params=params)
                assert response.status_code == 200, response.text

            report["list"] = _latencies_ms(list_query, queries)

            def tag_update(i: int) -> None:
                demo_id = rng.randint(1, demos)
                response = client.patch(f"/api/demos/{demo_id}", json={"tags": rng.sample(TAGS, 2)})
                assert response.status_code == 200, response.text

            report["tag_update"] = _latencies_ms(tag_update, queries)
        report["save"] = _latencies_ms(lambda i: studio.library.add(take, "full", start="P3"), saves)
        studio.close()
    for name, goal in (("list", GOALS_MS["list_p95"]), ("save", GOALS_MS["save_p95"])):
        report[name]["goal_p95_ms"] = goal
        report[name]["goal_met"] = report[name]["p95_ms"] <= goal
    return report


def format_library_report(report: dict[str, Any]) -> str:
    lines = [f"library benchmark: {report['demos']} demos in {report['database']}"]
    for name, label in (
        ("baseline_health", "GET /api/health (baseline)"),
        ("list", "filtered list query"),
        ("tag_update", "tag update (PATCH)"),
        ("save", f"save a {report['save_steps']}-step demo"),
    ):
        row = report[name]
        goal = (
            f"  goal p95 <= {row['goal_p95_ms']:.0f} ms: {'met' if row['goal_met'] else 'NOT met'}"
            if ("goal_p95_ms" in row)
            else ""
        )
        lines.append(f"{label:<28} p50 {row['p50_ms']:8.2f} ms   p95 {row['p95_ms']:8.2f} ms{goal}")
    return "\n".join(lines)
