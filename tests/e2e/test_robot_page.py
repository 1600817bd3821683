"""The Robot page in the browser, as an operator uses it: register a robot, start its
agent with the token the page shows, deploy a policy, run it with the sim twin side by
side, and stop it with the e-stop.

Runs the real `dolly up` on loopback, a real `dolly agent` (twin backend) in a
subprocess, and drives Debian's Chromium with Playwright.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.e2e.conftest import screenshot
from tests.e2e.test_studio import api
from tests.test_cli import DOLLY

pytestmark = pytest.mark.slow

ROBOT = "e2e-rosie"
# Every wait below is on what the page shows, with the page's patience (`PATIENCE_MS`, set by
# the conftest's fixtures): none carries a shorter deadline of its own, none is a fixed sleep.


READY_METRICS = {"overall": {"framed_rate": 0.95, "success_rate": 1.0, "mean_return": 40.0}}
"""An evaluation that makes a policy ready to deploy (framed at least 90%: app.library.policies)."""


def register_policy(data_dir: Path, task: str = "base", metrics: dict[str, Any] = READY_METRICS) -> int:
    """An untrained PPO policy in the studio's registry, with its ONNX file and contract,
    as a training job leaves one (the studio has the SQLite file open: that is fine); its
    metrics (an evaluation it never had) make it ready to deploy unless told otherwise."""
    from app.core.config import Settings
    from app.core.db import Database
    from app.core.storage import sha256_of_file
    from app.library.policies import PolicyRegistry
    from tests.robot.agent.conftest import export_policy_folder

    db = Database(Settings(data_dir=data_dir), upgrade=False)
    try:
        registry = PolicyRegistry(db)
        policy = registry.create(algo="ppo", task=task, metrics=metrics)
        assert policy.id is not None
        folder = export_policy_folder(registry.folder(policy.id), task=task, policy_id=policy.id)
        files = {"onnx": folder / "policy.onnx", "contract": folder / "contract.json"}
        registry.update(
            policy.id, artifacts={k: {"file": f.name, "sha256": sha256_of_file(f)} for k, f in files.items()}
        )
        return policy.id
    finally:
        db.dispose()


@pytest.fixture
def agent_of(tmp_path) -> Iterator:
    """Start `dolly agent` for a robot; stopped with SIGTERM at the end of the test, the stop
    tests/test_graceful_stop.py bounds (a SIGINT sat out the whole 20 s wait here)."""
    processes: list[subprocess.Popen[str]] = []

    def start(studio, token: str, name: str, deadline_ms: int = 5000) -> subprocess.Popen[str]:
        # By default the most patient watchdog the command allows: the browser, the studio and
        # the agent share two (perhaps busy) cores here, and the tests are about the e-stop and
        # the page (the watchdog has tests of its own, tests/robot/agent).
        command = [DOLLY, "agent", "--studio", studio.url, "--name", name, "--backend", "twin"]
        command += ["--deadline-ms", str(deadline_ms)]
        process = subprocess.Popen(
            [*command, "--state-dir", str(tmp_path / "agent")],
            env={**os.environ, "DOLLY_AGENT_TOKEN": token},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        processes.append(process)
        return process

    yield start
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()


IMAGE_LOADED = """id => {
  const img = document.querySelector(`[data-testid="${id}"]`);
  return !!img && img.complete && img.naturalWidth > 0;
}"""


def image_loaded(page, testid: str) -> None:
    """Wait for the <img> to show a decoded frame (a blob URL that loaded, not just a src)."""
    page.wait_for_function(IMAGE_LOADED, arg=testid, polling=100)


STEP_REACHED = """least => {
  const text = id => (document.querySelector(`[data-testid="${id}"]`)?.textContent ?? "").trim();
  if (text("run-status") !== "running") return { ended: true };
  const step = text("live-step");  // a dash until the run's first step
  return /^[0-9]+$/.test(step) && Number(step) >= least ? { step: Number(step) } : null;
}"""


def step_reached(page, least: int) -> int | None:
    """The run's step counter once it shows `least` or more; None if the run ended first.
    Waits on the page itself, as long as the page's patience: a slow machine runs fewer steps
    a second, never fewer in all."""
    shown = page.wait_for_function(STEP_REACHED, arg=least, polling=100).json_value()
    return None if shown.get("ended") else int(shown["step"])


def steps_advance(page) -> bool:
    """True once the run's step counter passed 5 and then moved on by 10 more; False if the
    run ended first."""
    first = step_reached(page, 5)
    return first is not None and step_reached(page, first + 10) is not None


def test_register_deploy_run_and_estop_a_robot(page, studio_up, agent_of):
    from playwright.sync_api import expect

    policy_id = register_policy(studio_up.data_dir)
    weak = register_policy(studio_up.data_dir, metrics={"overall": {"framed_rate": 0.4, "success_rate": 0.9}})
    reason = "frames 40% of evaluation shots, below 90%"

    # The Policies page marks the policy below the framed bar, its framed rate first.
    page.goto(f"{studio_up.url}/#/policies")
    weak_row = page.locator(f'[data-testid="policy-row"][data-policy-id="{weak}"]')
    expect(weak_row.get_by_test_id("policy-ready")).to_have_attribute("data-ready", "false")
    expect(weak_row.get_by_test_id("policy-ready")).to_contain_text("not ready")
    expect(weak_row.get_by_test_id("policy-ready")).to_contain_text(reason)
    expect(weak_row.get_by_test_id("policy-framed")).to_have_text("40%")
    ready_row = page.locator(f'[data-testid="policy-row"][data-policy-id="{policy_id}"]')
    expect(ready_row.get_by_test_id("policy-ready")).to_have_text("ready")
    screenshot(page, "policies-readiness")

    page.goto(f"{studio_up.url}/#/robot")
    expect(page.get_by_test_id("nav-robot")).to_have_attribute("aria-current", "page")
    estop = page.get_by_test_id("estop")
    expect(estop).to_be_visible()

    # Register: the token is shown once, with the command to run on the robot.
    page.get_by_test_id("robot-name").fill(ROBOT)
    page.get_by_test_id("robot-backend").select_option("twin")
    page.get_by_test_id("robot-register").click()
    token = page.get_by_test_id("robot-token").inner_text().strip()
    assert len(token) >= 20
    command = page.get_by_test_id("agent-command").inner_text().strip()
    assert command == f"DOLLY_AGENT_TOKEN={token} dolly agent --studio {studio_up.url} --name {ROBOT} --backend twin"
    robot_id = next(r["id"] for r in api(studio_up, "/api/robots")["items"] if r["name"] == ROBOT)
    row = page.locator(f'[data-testid="robot-row"][data-robot-id="{robot_id}"]')
    expect(row.get_by_test_id("robot-online")).to_have_attribute("data-online", "false")

    agent = agent_of(studio_up, token, ROBOT)
    expect(row.get_by_test_id("robot-online")).to_have_attribute("data-online", "true")
    assert agent.poll() is None
    selected = page.get_by_test_id("robot-selected")
    expect(selected).to_have_attribute("data-robot-id", str(robot_id))
    expect(page.get_by_test_id("live-connection")).to_have_attribute("data-state", "connected")

    # A policy that is not ready: marked in the picker, and Deploy asks first, saying why;
    # nothing reaches the robot until it is confirmed.
    picker = page.get_by_test_id("deploy-policy")
    expect(picker.locator(f'option[value="{weak}"]')).to_contain_text(f"not ready: {reason}")
    picker.select_option(str(weak))
    expect(page.get_by_test_id("deploy-not-ready")).to_contain_text(reason)
    page.get_by_test_id("deploy-button").click()
    confirm = page.get_by_test_id("deploy-confirm")
    expect(confirm).to_contain_text(f"Policy {weak} is not ready: {reason}. Deploy it anyway?")
    expect(page.get_by_test_id("deploy-button")).to_be_disabled()
    assert api(studio_up, f"/api/robots/{robot_id}")["deploy_status"] == "none"  # asked, not sent
    screenshot(page, "robot-deploy-confirm")
    page.get_by_test_id("deploy-confirm-cancel").click()
    expect(confirm).to_be_hidden()
    assert api(studio_up, f"/api/robots/{robot_id}")["deploy_status"] == "none"
    page.get_by_test_id("deploy-button").click()
    page.get_by_test_id("deploy-confirm-button").click()  # deployed anyway, with force
    expect(selected.get_by_test_id("deploy-status")).to_have_attribute("data-status", "ready")
    expect(selected.get_by_test_id("deployed-policy")).to_have_text(f"policy {weak}")
    expect(selected.get_by_test_id("deployed-not-ready")).to_contain_text("not ready")

    # Deploy the ready policy: no question, pending, then the agent's answer.
    page.get_by_test_id("deploy-policy").select_option(str(policy_id))
    page.get_by_test_id("deploy-button").click()
    expect(selected.get_by_test_id("deployed-policy")).to_have_text(f"policy {policy_id}")
    expect(selected.get_by_test_id("deploy-status")).to_have_attribute("data-status", "ready")
    expect(page.get_by_test_id("deploy-confirm")).to_be_hidden()
    expect(page.get_by_test_id("report-policy")).to_have_value(str(policy_id))
    expect(page.get_by_test_id("report-empty")).to_be_visible()  # no run yet

    # Run from P3 in real time: both cameras and the step counter come alive; then the
    # e-stop ends the run, stopped for the reason estop.
    page.get_by_test_id("run-start").select_option("P3")
    expect(page.get_by_test_id("run-realtime")).to_be_checked()
    expect(page.get_by_test_id("run-button")).to_be_enabled()
    page.get_by_test_id("run-button").click()
    expect(page.get_by_test_id("run-status")).to_have_text("running")
    assert steps_advance(page)
    image_loaded(page, "live-camera-real")
    image_loaded(page, "live-camera-sim")
    screenshot(page, "robot-running")
    estop.click()
    expect(page.get_by_test_id("estop-result")).to_contain_text(f"Stop sent to {ROBOT}")
    expect(page.get_by_test_id("run-status")).to_have_text("stopped")
    runs = api(studio_up, f"/api/runs?robot_id={robot_id}&include_series=false")["items"]
    ended = [(r["id"], r["reason"], r["steps"], r["safety_events"]) for r in runs]
    assert page.get_by_test_id("run-reason").inner_text() == "estop", ended
    expect(page.get_by_test_id("live-events")).to_contain_text("safety estop")
    # The keyboard stops too (Escape, wherever the focus is): no run to stop now, but sent.
    page.get_by_test_id("robot-name").focus()
    page.keyboard.press("Escape")
    expect(page.get_by_test_id("estop-result")).to_have_text(f"Stop sent to {ROBOT}")
    assert (runs[-1]["status"], runs[-1]["outcome"], runs[-1]["reason"]) == ("stopped", "stopped", "estop")
    assert len(runs) == 1, ended

    # The stopped run's camera path, the robot's, as a Nuke .chan (docs/camera_paths.md).
    page.get_by_test_id("camera-path-real").locator("summary").click()
    with page.expect_download() as download:
        page.get_by_test_id("camera-path-real-chan").click()
    assert download.value.suggested_filename == f"run-{runs[-1]['id']}-real-camera.chan"
    lines = Path(download.value.path()).read_text().splitlines()
    assert lines and all(len(line.split()) == 8 for line in lines)

    # The stopped run counts in the policy's sim-to-real report.
    expect(page.get_by_test_id("report-runs")).to_contain_text(f"{len(runs)} run")
    expect(page.get_by_test_id("table-ii")).to_contain_text("Centre (P3)")
    expect(page.get_by_test_id("table-iii")).to_be_visible()
    expect(page.get_by_test_id("report-markdown")).to_have_attribute(
        "href", re.compile(rf"/api/policies/{policy_id}/sim2real\?format=markdown$")
    )
    screenshot(page, "robot-stopped")

    # A sim-to-real campaign (one run from each of P1, P3, P5): its progress, then cancel it.
    page.get_by_test_id("campaign-runs-per-start").fill("1")
    page.get_by_test_id("campaign-random-runs").fill("0")
    page.get_by_test_id("campaign-start").click()
    progress = page.get_by_test_id("campaign-progress")
    expect(progress).to_have_attribute("data-status", "running")
    expect(progress).to_contain_text("/ 3 runs")
    page.get_by_test_id("campaign-cancel").click()
    expect(progress).to_have_attribute("data-status", "cancelled")
    assert api(studio_up, f"/api/robots/{robot_id}/sim2real")["status"] == "cancelled"
    screenshot(page, "robot-campaign")


def register_on_the_page(page, studio, name: str) -> tuple[int, str]:
    """Register a twin robot from the Robot page: its id and the token the page shows once."""
    page.goto(f"{studio.url}/#/robot")
    page.get_by_test_id("robot-name").fill(name)
    page.get_by_test_id("robot-backend").select_option("twin")
    page.get_by_test_id("robot-register").click()
    token = page.get_by_test_id("robot-token").inner_text().strip()
    robot_id = next(r["id"] for r in api(studio, "/api/robots")["items"] if r["name"] == name)
    return robot_id, token


def test_a_run_the_watchdog_stops_says_why_and_what_to_do(page, studio_up, agent_of):
    from playwright.sync_api import expect

    policy_id = register_policy(studio_up.data_dir)
    robot_id, token = register_on_the_page(page, studio_up, "e2e-busy")
    # A deadline (10 ms) shorter than one control period (33 ms): the loop, pacing itself to
    # 30 Hz, always misses it, as a loop on a machine too busy to keep time would.
    agent_of(studio_up, token, "e2e-busy", deadline_ms=10)
    row = page.locator(f'[data-testid="robot-row"][data-robot-id="{robot_id}"]')
    expect(row.get_by_test_id("robot-online")).to_have_attribute("data-online", "true")
    row.click()
    expect(page.get_by_test_id("robot-selected")).to_have_attribute("data-robot-id", str(robot_id))
    page.get_by_test_id("deploy-policy").select_option(str(policy_id))
    page.get_by_test_id("deploy-button").click()
    selected = page.get_by_test_id("robot-selected")
    expect(selected.get_by_test_id("deploy-status")).to_have_attribute("data-status", "ready")
    expect(page.get_by_test_id("run-realtime")).to_be_checked()
    page.get_by_test_id("run-button").click()

    expect(page.get_by_test_id("run-status")).to_have_text("stopped")
    expect(page.get_by_test_id("run-reason")).to_have_text("watchdog")
    help_text = page.get_by_test_id("run-stop-help")
    expect(help_text).to_contain_text("too busy to drive the robot in real time")
    expect(help_text).to_contain_text("untick “realtime”")
    expect(page.get_by_test_id("live-events")).to_contain_text("sent no command for")
    expect(page.get_by_test_id("live-events")).to_contain_text("the limit is 10 ms")
    run = api(studio_up, f"/api/runs?robot_id={robot_id}&include_series=false")["items"][-1]
    assert (run["status"], run["reason"]) == ("stopped", "watchdog")
    screenshot(page, "robot-watchdog-stop")


def test_an_operator_takes_over_a_running_robot_with_the_gamepad(page, studio_up, agent_of):
    """Holding LB on the (virtual) pad during a run: the robot drives with the sticks, the Run
    panel says "you"; letting go hands back to the policy; the run logs one takeover."""
    from playwright.sync_api import expect

    policy_id = register_policy(studio_up.data_dir)
    robot_id, token = register_on_the_page(page, studio_up, "e2e-takeover")
    agent_of(studio_up, token, "e2e-takeover")
    row = page.locator(f'[data-testid="robot-row"][data-robot-id="{robot_id}"]')
    expect(row.get_by_test_id("robot-online")).to_have_attribute("data-online", "true")
    row.click()
    selected = page.get_by_test_id("robot-selected")
    expect(selected).to_have_attribute("data-robot-id", str(robot_id))
    page.get_by_test_id("deploy-policy").select_option(str(policy_id))
    page.get_by_test_id("deploy-button").click()
    expect(selected.get_by_test_id("deploy-status")).to_have_attribute("data-status", "ready")
    page.get_by_test_id("run-start").select_option("P3")
    page.get_by_test_id("run-button").click()
    expect(page.get_by_test_id("run-status")).to_have_text("running")
    assert step_reached(page, 5) is not None
    driver = page.get_by_test_id("run-driver")
    expect(driver).to_have_text("policy")
    expect(page.get_by_test_id("takeover-hint")).to_contain_text("Hold LB or RB")

    # LB held, the sticks centred: the operator holds the robot still while the policy would drive.
    page.evaluate("window.__pad.set([0, 0, 0, 0], true)")
    expect(driver).to_have_text("you")
    expect(page.get_by_test_id("takeover-hint")).to_contain_text("You are driving (gamepad)")
    held_from = step_reached(page, 0)
    assert held_from is not None and step_reached(page, held_from + 10) is not None
    screenshot(page, "robot-takeover")
    page.evaluate("window.__pad.set([0, 0, 0, 0], false)")
    expect(driver).to_have_text("policy")
    expect(page.get_by_test_id("live-events")).to_contain_text("handed back to the policy")

    page.get_by_test_id("estop").click()
    expect(page.get_by_test_id("run-status")).to_have_text("stopped")
    takeovers = page.get_by_test_id("run-takeovers")
    expect(takeovers).to_have_attribute("data-count", "1")
    expect(takeovers).to_contain_text("1 takeover")
    expect(page.get_by_test_id("run-takeover")).to_contain_text("released")
    run = api(studio_up, f"/api/runs?robot_id={robot_id}&include_series=false")["items"][-1]
    assert [t["reason"] for t in run["takeovers"]] == ["released"], run
    assert run["operator_steps"] >= 10 and 0 < run["operator_share"] < 1
    screenshot(page, "robot-takeover-log")
