"""What the Train page tells a filmmaker about a job: a budget too small is refused with its
minimum before anything is sent, a failed job says one sentence (the traceback only behind
"details"), a running job says its phase and how far along it is, its Cancel reads whole.

The studio runs without a worker: the jobs are put in the states a worker leaves them in
through the queue's own calls (`JobQueue`, on the studio's database), so that the page is
tested on each state at once, with no training to wait for.
"""

from __future__ import annotations

import json
import re
import urllib.request
from collections.abc import Iterator
from datetime import timedelta
from typing import Any

import pytest

from tests.e2e.conftest import Studio, screenshot, start_studio, stop_studio

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def studio_up(tmp_path_factory) -> Iterator[Studio]:
    """This module's studio (the `page` fixture signs in to it): no worker, no 3D viewer."""
    process, studio = start_studio(
        tmp_path_factory.mktemp("job-feedback") / "data", extra_args=("--no-worker", "--no-viewer")
    )
    yield studio
    stop_studio(process)


def queue_job(studio: Studio) -> int:
    """A PPO job, queued through the API as the page would (loopback scripts act as the local user)."""
    body = json.dumps({"algo": "ppo", "task": "base", "total_timesteps": 2048}).encode()
    request = urllib.request.Request(
        f"{studio.url}/api/jobs", method="POST", headers={"Content-Type": "application/json"}, data=body
    )
    with urllib.request.urlopen(request, timeout=30) as response:
        return int(json.loads(response.read())["id"])


def as_a_worker(studio: Studio, job_id: int, act: Any) -> None:
    """Claim the (only queued) job as a worker does, then `act(queue)` on it."""
    from app.core.config import Settings
    from app.core.db import Database
    from app.jobs.queue import JobQueue

    db = Database(Settings(data_dir=studio.data_dir), upgrade=False)
    try:
        queue = JobQueue(db)
        claimed = queue.claim("e2e-worker")
        assert claimed is not None and claimed.id == job_id
        act(queue)
    finally:
        db.dispose()


CLIPPED = """(element) => {
    // The button's box, its text's box, and what of the box its scrolling or clipping
    // ancestors leave visible (a table scrolled sideways cut "Cancel" to "Cance").
    const rect = (r) => ({ left: r.left, right: r.right, top: r.top, bottom: r.bottom });
    const box = rect(element.getBoundingClientRect());
    const range = document.createRange();
    range.selectNodeContents(element);
    const text = rect(range.getBoundingClientRect());
    const shown = { ...box };
    for (let parent = element.parentElement; parent; parent = parent.parentElement) {
      const style = getComputedStyle(parent);
      if (style.overflowX === "visible" && style.overflowY === "visible") continue;
      const clip = parent.getBoundingClientRect();
      shown.left = Math.max(shown.left, clip.left);
      shown.right = Math.min(shown.right, clip.right);
      shown.top = Math.max(shown.top, clip.top);
      shown.bottom = Math.min(shown.bottom, clip.bottom);
    }
    return { box, text, shown, overflows: element.scrollWidth > element.clientWidth };
}"""


def assert_reads_whole(button) -> None:
    """The button's box holds its text, and nothing around it cuts the box."""
    geometry = button.evaluate(CLIPPED)
    box, text, shown = geometry["box"], geometry["text"], geometry["shown"]
    assert not geometry["overflows"], geometry
    assert box["left"] <= text["left"] and text["right"] <= box["right"], geometry
    assert box["top"] <= text["top"] and text["bottom"] <= box["bottom"], geometry
    assert shown == box, f"the button is cut by what holds it: {geometry}"


def test_the_form_refuses_a_budget_too_small_and_says_the_minimum(page, studio_up):
    from playwright.sync_api import expect

    page.goto(f"{studio_up.url}/#/train")
    page.get_by_test_id("train-algo").select_option("gail")
    steps, error, submit = (page.get_by_test_id(name) for name in ("train-steps", "train-steps-error", "train-submit"))
    expect(error).to_have_count(0)  # the default budget trains
    for typed, says in (
        ("100", "GAIL needs at least 2,048 steps"),
        ("0", "GAIL needs at least 2,048 steps"),
        ("abc", "steps must be a whole number: GAIL needs at least 2,048"),
    ):
        steps.fill(typed)
        expect(error).to_contain_text(says)
        expect(steps).to_have_attribute("aria-invalid", "true")
        expect(submit).to_be_disabled()
    screenshot(page, "job-feedback-form")
    page.get_by_test_id("train-algo").select_option("td3")
    steps.fill("5000")
    expect(error).to_contain_text("TD3 needs at least 5,032 steps")
    steps.fill("5032")
    expect(error).to_have_count(0)
    expect(submit).to_be_enabled()


def test_a_failed_job_says_one_sentence_and_keeps_its_traceback_behind_details(page, studio_up):
    """A job queued behind the API's checks with 100 steps fails as it would in the worker."""
    from playwright.sync_api import expect

    from app.jobs.train import TrainConfig

    job_id = queue_job(studio_up)

    def fail(queue: Any) -> None:
        try:
            TrainConfig.from_json({"algo": "ppo", "task": "base", "total_timesteps": 100})
        except ValueError as error:
            queue.fail(job_id, error)

    as_a_worker(studio_up, job_id, fail)
    sentence = "the job failed: PPO needs at least 2,048 steps: it learns from whole rollouts (8 envs x 256 steps)"

    page.goto(f"{studio_up.url}/#/train")
    row = page.locator(f'[data-testid="job-row"][data-job-id="{job_id}"]')
    expect(row.get_by_test_id("job-status")).to_have_text("failed")
    expect(row.get_by_test_id("job-error")).to_have_text(sentence)
    row.get_by_test_id("job-status").click()
    detail = page.get_by_test_id("job-detail")
    expect(detail.get_by_test_id("job-failure-sentence")).to_have_text(sentence)
    expect(detail.get_by_test_id("job-log")).to_contain_text(sentence)
    trace = detail.get_by_test_id("job-failure-trace")
    expect(trace).to_be_hidden()  # behind "details", and so is the log's copy
    expect(detail.get_by_text("Traceback (most recent call last)")).to_have_count(2)
    for copy in detail.get_by_text("Traceback (most recent call last)").all():
        expect(copy).to_be_hidden()
    detail.get_by_test_id("job-failure-details").locator("summary").click()
    expect(trace).to_be_visible()
    expect(trace).to_contain_text("Traceback (most recent call last)")
    expect(trace).to_contain_text("ValueError: PPO needs at least 2,048 steps")
    screenshot(page, "job-feedback-failed")


def test_a_running_job_shows_its_phase_and_its_cancel_reads_whole(page, studio_up):
    from playwright.sync_api import expect

    from app.models import JobPhase, JobPhaseName, utc_now

    job_id = queue_job(studio_up)

    def evaluate(queue: Any) -> None:
        queue.report(job_id, 2048, 1.0, {"mean_return": -40.0})  # training done
        began = utc_now() - timedelta(seconds=10)
        phase = JobPhase(name=JobPhaseName.evaluating, done=40, total=100, unit="episodes", started_at=began)
        queue.set_phase(job_id, phase)

    as_a_worker(studio_up, job_id, evaluate)

    page.goto(f"{studio_up.url}/#/train")
    row = page.locator(f'[data-testid="job-row"][data-job-id="{job_id}"]')
    expect(row.get_by_test_id("job-status")).to_have_text("running")
    expect(row.get_by_test_id("job-phase")).to_have_text("evaluating 40/100")
    expect(row.get_by_role("progressbar", name="evaluating 40/100 episodes")).to_have_attribute("aria-valuenow", "40")
    expect(row.get_by_test_id("job-eta")).to_have_text(re.compile(r"^~\d+ s$"))  # the phase's, not "finishing…"
    row.get_by_test_id("job-status").click()
    detail = page.get_by_test_id("job-detail")
    expect(detail.get_by_test_id("job-detail-phase")).to_have_text("now: evaluating 40/100 episodes")
    cancel = detail.get_by_test_id("job-detail-cancel")
    expect(cancel).to_have_text("Cancel")
    assert_reads_whole(cancel)
    assert_reads_whole(row.get_by_test_id("job-cancel"))  # beside the open detail, unscrolled
    screenshot(page, "job-feedback-evaluating")

    cancel.click()
    expect(cancel).to_have_text("Cancelling…")
    expect(cancel).to_be_disabled()
