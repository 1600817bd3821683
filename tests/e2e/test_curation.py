"""Curation you can trust, in the browser: a dataset made from a selection says what it
leaves out, and a person's own takes are not judged against the synthetic samples.

Runs the real `dolly up` on loopback and drives Debian's Chromium with Playwright.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import urllib.request

import pytest

from tests.e2e.conftest import eventually, screenshot
from tests.e2e.test_studio import open_capture, record_a_take, wait_for_take_steps
from tests.test_cli import DOLLY

pytestmark = pytest.mark.slow

SAMPLES = 5
"""Synthetic base demos, as `dolly up` seeds into an empty library: enough to judge among."""


def api(studio, path: str) -> dict:
    with urllib.request.urlopen(f"{studio.url}{path}", timeout=30) as response:
        return json.loads(response.read())


def drive(page) -> None:
    page.evaluate("window.__pad.set([0.3, -1, 0.5, 0], true)")  # LB held: the dead-man lets it drive


def stop_driving(page) -> None:
    page.evaluate("window.__pad.set([0, 0, 0, 0], true)")


def row(page, demo_id: int):
    return page.locator(f'[data-testid="demo-row"][data-demo-id="{demo_id}"]')


def test_a_selection_says_what_it_leaves_out_and_my_takes_are_not_judged_against_samples(page, studio_up):
    from playwright.sync_api import expect

    seeded = subprocess.run(
        [DOLLY, "demos", "seed", "--task", "base", "--count", str(SAMPLES)],
        env={**os.environ, "DOLLY_DATA_DIR": str(studio_up.data_dir)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert seeded.returncode == 0, seeded.stderr
    samples = sorted(d["id"] for d in api(studio_up, "/api/demos?tag=synthetic&limit=100")["items"])

    # My take, driven with the gamepad; then a second one, interrupted by closing the page.
    open_capture(page, studio_up)
    mine = record_a_take(page, lambda: drive(page), lambda: stop_driving(page), "mine")
    page.get_by_test_id("record-button").click()
    drive(page)
    wait_for_take_steps(page, 40)  # past the first flush: there is something to keep
    page.goto("about:blank")  # the tab leaves the studio mid-take
    interrupted = eventually(
        lambda: [d["id"] for d in api(studio_up, "/api/demos?status=incomplete")["items"]], "the take was interrupted"
    )[0]

    # One sample excluded by hand, then "select all" picks up everything on the page.
    page.goto(f"{studio_up.url}/#/library")
    rows = page.get_by_test_id("demo-row")
    expect(rows).to_have_count(SAMPLES + 2)
    row(page, samples[0]).get_by_test_id("row-excluded").check()
    eventually(lambda: api(studio_up, f"/api/demos/{samples[0]}")["excluded"] is True)
    page.get_by_test_id("select-all").check()
    expect(page.get_by_test_id("selection-count")).to_have_text(f"{SAMPLES + 2} selected")
    expect(page.get_by_test_id("selection-left-out")).to_have_text(
        "1 interrupted and 1 excluded will be left out of a dataset"
    )
    page.get_by_test_id("dataset-name-input").fill("curated")
    make = page.get_by_test_id("make-dataset-button")
    expect(make).to_have_text(f"Make dataset from {SAMPLES}")
    make.click()
    status = page.get_by_test_id("dataset-status")
    expect(status).to_contain_text(f"{SAMPLES + 2} selected, 1 interrupted and 1 excluded left out")
    expect(status).to_contain_text(f"with {SAMPLES} demos")
    expect(page.get_by_test_id("library-action-error")).to_have_count(0)
    dataset = api(studio_up, "/api/datasets")["items"][0]
    version = api(studio_up, f"/api/datasets/{dataset['id']}/versions/{dataset['version_id']}")
    assert version["demo_ids"] == sorted([*samples[1:], mine])
    assert interrupted not in version["demo_ids"] and samples[0] not in version["demo_ids"]

    # My take is no outlier among the scripted samples: it is compared with teleop takes only.
    assert api(studio_up, f"/api/demos/{mine}")["outlier"] is False
    expect(row(page, mine).get_by_test_id("outlier-badge")).to_have_count(0)
    row(page, mine).get_by_test_id("row-play").click()
    expect(page.get_by_test_id("demo-detail")).to_have_attribute("data-detail-id", str(mine))
    expect(page.get_by_test_id("detail-outlier")).to_have_text(
        re.compile(r"^not compared yet: 1 teleop base take, 5 needed")
    )
    screenshot(page, "library-curation")


def test_a_corrected_rollout_says_how_much_i_drove_and_the_library_filters_on_it(page, studio_up):
    """A policy rollout that the person took over for half its steps (saved as the rollout
    mode will save one): the library says so and its Corrected filter finds it."""
    from dataclasses import replace

    import numpy as np
    from playwright.sync_api import expect

    from app.core.config import Settings
    from app.library.seeding import seed_demos
    from app.studio import Studio

    studio = Studio(Settings(data_dir=studio_up.data_dir))
    try:
        (source,) = seed_demos(studio.library, "base", 1, diversity="high", seed=77)
        take = studio.library.load(source)
        flags = np.zeros(len(take), dtype=bool)
        flags[: len(take) // 2] = True
        rollout = replace(take, meta={**take.meta, "policy_id": 1}, intervention=flags)
        corrected = studio.library.add(rollout, "base", start=source.start, operator="me")
    finally:
        studio.close()

    page.goto(f"{studio_up.url}/#/library")
    badge = row(page, corrected.id).get_by_test_id("corrected-badge")
    expect(badge).to_have_text(f"you drove {round(100 * (len(take) // 2) / len(take))}%")
    expect(badge).to_have_attribute("title", re.compile("policy 1"))
    expect(row(page, source.id).get_by_test_id("corrected-badge")).to_have_count(0)  # a take
    page.get_by_test_id("demo-filter-corrected").select_option("true")
    expect(page.get_by_test_id("demo-row")).to_have_count(1)
    expect(row(page, corrected.id)).to_be_visible()
    screenshot(page, "library-corrected-rollout")
