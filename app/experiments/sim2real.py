"""`dolly experiment sim2real`: the paper's Tables II to V for several policies side by
side, on the twin, through the same path a user takes.

It serves the studio on a free loopback port over `--data` (the library whose policy
registry holds the policies), starts a robot agent with the `twin` backend in this
process, registers it, and for each policy: deploys it, runs a sim-to-real campaign
(`runs_per_start` runs from each of left, centre and right, `random_runs` from random
starts; the twin faster than real time), and reads the report back from
`GET /api/policies/{id}/sim2real`. It writes one markdown file with the methods side by
side (as the paper's Table II compares TD3 and GAIL) and each policy's full report, and
the JSON of every report.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path
from typing import Any

import httpx

from app.core.config import Settings


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class _Server:
    def __init__(self, settings: Settings) -> None:
        import uvicorn

        from app.api.main import create_app

        self.url = f"http://127.0.0.1:{settings.port}"
        config = uvicorn.Config(create_app(settings), host="127.0.0.1", port=settings.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self) -> _Server:
        self.thread.start()
        deadline = time.monotonic() + 60
        while not self.server.started:
            if time.monotonic() > deadline or not self.thread.is_alive():
                raise RuntimeError("the studio server did not start")
            time.sleep(0.05)
        return self

    def __exit__(self, *_: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)


def _wait(check: Any, timeout_s: float, what: str, every_s: float = 0.5) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(every_s)
    raise RuntimeError(f"timed out waiting for {what}")


def _ok(response: httpx.Response) -> Any:
    if response.status_code >= 400:
        raise RuntimeError(
            f"{response.request.method} {response.request.url.path}: {response.status_code} {response.text}"
        )
    return response.json()


def run_campaigns(
    data_dir: Path,
    policy_ids: list[int],
    runs_per_start: int = 3,
    random_runs: int = 75,
    seed: int = 0,
    max_seconds: float = 60.0,
    log: Any = print,
) -> list[dict[str, Any]]:
    """Each policy's campaign on a fresh twin agent; returns the reports (JSON and markdown)."""
    from robot.agent.agent import Agent, AgentOptions
    from robot.agent.twin import TwinRobot

    settings = Settings(data_dir=data_dir, port=_free_port())
    reports: list[dict[str, Any]] = []
    with _Server(settings) as server, httpx.Client(base_url=server.url, timeout=30) as client:
        name = f"twin-sim2real-{int(time.time())}"
        robot = _ok(client.post("/api/robots", json={"name": name, "backend": "twin"}))
        agent = Agent(TwinRobot(seed=seed), AgentOptions(server.url, robot["token"], name, data_dir / "agent" / name))
        thread = threading.Thread(target=agent.run_forever, daemon=True)
        thread.start()
        try:
            path = f"/api/robots/{robot['id']}"
            _wait(lambda: _ok(client.get(path))["online"], 30, "the agent to connect")
            for policy_id in policy_ids:
                # Forced: the experiment measures each policy on a twin made for it, ready or not
                # (how a policy below the framed bar transfers is part of the comparison).
                _ok(client.post(f"{path}/deploy", json={"policy_id": policy_id, "force": True}))
                state = _wait(
                    lambda: (r := _ok(client.get(path)))["deploy_status"] != "pending" and r, 60, "the deploy"
                )
                if state["deploy_status"] != "ready":
                    raise RuntimeError(f"policy {policy_id}: deploy {state['deploy_status']}: {state['deploy_reason']}")
                started = time.monotonic()
                campaign = _ok(
                    client.post(
                        f"{path}/sim2real",
                        json={
                            "runs_per_start": runs_per_start,
                            "random_runs": random_runs,
                            "seed": seed,
                            "max_seconds": max_seconds,
                        },
                    )
                )
                last = -1

                def finished(campaign_id: int = campaign["id"], policy: int = policy_id) -> dict[str, Any] | None:
                    nonlocal last
                    progress = _ok(client.get(f"{path}/sim2real"))
                    if progress["id"] != campaign_id:
                        raise RuntimeError("another campaign took over the robot")
                    if progress["runs_done"] != last:
                        last = progress["runs_done"]
                        log(f"policy {policy}: {last}/{progress['runs_total']} runs")
                    return progress if progress["status"] != "running" else None

                progress = _wait(finished, 3600, f"policy {policy_id}'s campaign", every_s=2.0)
                if progress["status"] != "finished":
                    raise RuntimeError(f"policy {policy_id}: campaign {progress['status']}: {progress['error']}")
                query = {"campaign_id": campaign["id"]}
                report = _ok(client.get(f"/api/policies/{policy_id}/sim2real", params=query))
                markdown = client.get(f"/api/policies/{policy_id}/sim2real", params={**query, "format": "markdown"})
                policy = _ok(client.get(f"/api/policies/{policy_id}"))
                reports.append(
                    {
                        "policy": {k: policy.get(k) for k in ("id", "algo", "task", "seed", "total_timesteps")},
                        "report": report,
                        "markdown": markdown.text,
                        "wall_s": time.monotonic() - started,
                    }
                )
        finally:
            agent.shutdown()
            thread.join(timeout=15)
    return reports


def _fmt(value: float | None, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _rate(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0%}"


def side_by_side(reports: list[dict[str, Any]]) -> str:
    """Table II (and the error tables' real columns) with the methods as row groups."""
    lines = [
        "| method | start | reward sim | reward real | area sim | area real | area SRCC | x sim | x real | x SRCC "
        "| y sim | y real | y SRCC |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for entry in reports:
        label = f"{entry['policy']['algo'].upper()} (policy {entry['policy']['id']})"
        for row in entry["report"]["starts"]:
            cells = [label, f"{row['start']} ({row['position']}, {row['runs']} runs)"]
            cells += [_fmt(row["reward"]["sim"]), _fmt(row["reward"]["real"])]
            for metric in ("area", "x", "y"):
                part = row[metric]
                cells += [_fmt(part["sim"]), _fmt(part["real"]), _fmt(part["srcc"])]
            lines.append("| " + " | ".join(cells) + " |")
            label = ""
    lines += [
        "",
        "| method | start | area error (real) | x error (real) | y error (real) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for entry in reports:
        label = f"{entry['policy']['algo'].upper()} (policy {entry['policy']['id']})"
        tables = {table["metric"]: table for table in entry["report"]["errors"]}
        for index, row in enumerate(tables["area"]["rows"]):
            cells = [label, row["start"]]
            for metric in ("area", "x", "y"):
                cell = tables[metric]["rows"][index]["real"]
                cells.append(f"{_fmt(cell['error'])} ({_fmt(cell['relative_pct'], 1)}%)")
            lines.append("| " + " | ".join(cells) + " |")
            label = ""
    lines += [
        "",
        "| method | random-start runs | framed | framed rate | completed | completed rate |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for entry in reports:
        random = entry["report"]["random"]
        framed = random.get("framed", {}).get("real")  # a report from before framed shots has none
        cells = [f"{entry['policy']['algo'].upper()} (policy {entry['policy']['id']})", str(random["runs"])]
        cells += [str(framed["framed"]), _rate(framed["rate"])] if framed else ["n/a", "n/a"]
        cells += [str(random["successes"]), _rate(random["rate"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_sim2real_report(reports: list[dict[str, Any]], out: Path, command: str, wall_s: float) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    parts = [
        "### Sim-to-real on the twin",
        "",
        f"Command: `{command}`  ",
        f"Wall time: {wall_s / 60:.1f} min.",
        "",
        side_by_side(reports),
    ]
    for entry in reports:
        parts += ["", f"#### {entry['policy']['algo'].upper()}, policy {entry['policy']['id']}", "", entry["markdown"]]
    path = out / "sim2real.md"
    path.write_text("\n".join(parts) + "\n")
    (out / "sim2real.json").write_text(json.dumps({"command": command, "wall_s": wall_s, "reports": reports}, indent=2))
    return path
