"""A policy rollout on the Capture page, as an operator corrects one: run a registered
policy, take over with the pad's dead-man, hand back, save; the saved take says who drove
every step.

Runs the real `dolly up` on loopback (no worker: nothing is trained) and drives Debian's
Chromium with Playwright; the virtual gamepad (conftest) stands in for the pad.
"""

from __future__ import annotations

import re
import urllib.request
from collections.abc import Iterator

import numpy as np
import pytest

from tests.e2e.conftest import Studio, screenshot, start_studio, stop_studio
from tests.e2e.test_robot_page import register_policy
from tests.e2e.test_studio import api, open_capture

pytestmark = pytest.mark.slow

POLICY_STEPS = 15
"""Steps each driver holds the take before the test moves on: half a second at 30 Hz.
Every wait counts the server's steps (the driver panel's data attributes), never seconds."""


@pytest.fixture(scope="module")
def studio_up(tmp_path_factory) -> Iterator[Studio]:
    """This module's studio (the `page` fixture signs in to it): no worker, no 3D viewer."""
    process, studio = start_studio(
        tmp_path_factory.mktemp("rollout") / "data", extra_args=("--no-worker", "--no-viewer")
    )
    yield studio
    stop_studio(process)


def wait_for_driver_steps(page, attribute: str, at_least: int) -> None:
    """Wait until the driver panel's `data-steps` (the take's steps) or
    `data-intervention-steps` (those you drove), as the server counts them, reach `at_least`."""
    page.wait_for_function(
        """([name, n]) => {
            const panel = document.querySelector('[data-testid="driver-panel"]');
            return panel !== null && Number(panel.getAttribute(name)) >= n;
        }""",
        arg=[attribute, at_least],
    )


def driver_steps(page, attribute: str) -> int:
    return int(page.get_by_test_id("driver-panel").get_attribute(attribute) or "0")


def saved_take(studio: Studio, demo_id: int):
    """The demo file as the studio serves it (loopback scripts act as the local user)."""
    from app.library.demo_files import decode

    with urllib.request.urlopen(f"{studio.url}/api/demos/{demo_id}/trajectory", timeout=30) as response:
        return decode(response.read())


def test_the_operator_takes_over_a_rollout_and_hands_back(page, studio_up):
    from playwright.sync_api import expect

    policy_id = register_policy(studio_up.data_dir, task="full")
    open_capture(page, studio_up)
    picker = page.get_by_test_id("rollout-policy")
    expect(picker.locator(f'option[value="{policy_id}"]')).to_have_text(f"{policy_id} · ppo · Full · framed 95%")
    picker.select_option(str(policy_id))
    page.get_by_test_id("start-select").select_option("P2")
    page.get_by_test_id("rollout-start").click()

    driver = page.get_by_test_id("driver")
    expect(driver).to_have_text("Policy driving")
    expect(page.get_by_test_id("driver-hint")).to_have_text(
        "Hold LB or RB (or a drive key) to take over; let go to hand back"
    )
    expect(page.get_by_test_id("task-select")).to_have_value("full")  # the session follows the policy's task
    expect(page.get_by_test_id("rollout-start")).to_be_disabled()
    wait_for_driver_steps(page, "data-steps", POLICY_STEPS)
    screenshot(page, "capture-rollout-policy-driving")

    page.evaluate("window.__pad.set([0, -0.5, 0, 0], true)")  # LB held, left stick half up: take over
    expect(driver).to_have_text("You are driving")
    wait_for_driver_steps(page, "data-intervention-steps", POLICY_STEPS)
    expect(page.get_by_test_id("driver-share")).to_have_text(re.compile(r"^you drove \d+ of \d+ steps$"))
    screenshot(page, "capture-rollout-you-driving")

    page.evaluate("window.__pad.set([0, 0, 0, 0], false)")  # let go: the policy drives again
    expect(driver).to_have_text("Policy driving")
    wait_for_driver_steps(page, "data-steps", driver_steps(page, "data-steps") + POLICY_STEPS)

    page.get_by_test_id("stop-button").click()
    expect(page.get_by_test_id("recording-state")).to_have_text("stopped")
    expect(driver).to_have_text("Rollout over")
    page.get_by_test_id("save-button").click()
    status = page.get_by_test_id("save-status")
    expect(status).to_have_text(re.compile(r"Saved demo \d+"))
    expect(page.get_by_test_id("driver-panel")).to_have_count(0)
    demo_id = int(re.search(r"\d+", status.inner_text()).group())

    take = saved_take(studio_up, demo_id)
    flags = take.intervention
    assert flags is not None and flags.dtype == bool
    # Policy, then one hold of LB (column 4 of the raw pad input), then policy again.
    assert take.meta["operator_input_fields"][4] == "lb"
    held = take.operator_input[:, 4] > 0.5
    assert not held[0] and not held[-1] and np.count_nonzero(np.diff(held.astype(np.int8))) == 2
    # Every step you drove had LB held, and you drove the hold: a step of it counts as yours
    # unless the page's input had gone stale (none for 250 ms: the policy drives on then),
    # which a stalled browser could cause, so the test allows for it rather than time it.
    assert not (flags & ~held).any()
    assert flags.sum() >= POLICY_STEPS and not flags[0] and not flags[-1]
    assert take.meta["policy_id"] == policy_id and take.meta["task"] == "full"
    assert api(studio_up, f"/api/demos/{demo_id}")["policy_id"] == policy_id
