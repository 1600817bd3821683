"""Browser tests: the real studio (`dolly up`) on loopback, driven in Debian's Chromium.

Screenshots go to `test-artifacts/` (kept by CI). A virtual gamepad replaces
`navigator.getGamepads` before the page loads; the test moves its sticks through
`window.__pad`. The studio runs with its auth on, as a user's does: the `page` fixture signs
the browser in with a fresh one-time link (`sign_in`), as a user opens the one `dolly up`
printed; scripts on loopback (no Origin, no Sec-Fetch-*) act as the local user.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
import urllib.request
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.app.test_serve import free_port
from tests.test_cli import DOLLY

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
]
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
PATIENCE_MS = 60_000
"""How long an assertion on the page waits for what it expects (Playwright's default is
5 s). Only a failing test waits this long; a busy or slow machine needs more than 5 s."""

PATIENCE_S = PATIENCE_MS / 1000


def eventually(
    check: Callable[[], Any], what: str = "the change reached the server", timeout_s: float = PATIENCE_S
) -> Any:
    """Poll `check()` until it gives something true, and give that back (the UI writes to
    the API asynchronously; a studio prints its lines once it answers)."""
    deadline = time.monotonic() + timeout_s
    while not (result := check()):
        if time.monotonic() > deadline:
            raise AssertionError(f"never happened: {what}")
        time.sleep(0.1)
    return result


UI_BUILT = Path(__file__).resolve().parents[2] / "frontend" / "dist" / "index.html"

VIRTUAL_GAMEPAD = """
(() => {
  const pad = {
    id: "Virtual Xbox Controller (STANDARD GAMEPAD)", index: 0, connected: true, mapping: "standard",
    timestamp: 0, axes: [0, 0, 0, 0],
    buttons: Array.from({ length: 17 }, () => ({ pressed: false, touched: false, value: 0 })),
  };
  window.__pad = {
    plugged: true,
    set(axes, held) {
      pad.axes = axes.slice();
      pad.buttons[4] = { pressed: held, touched: held, value: held ? 1 : 0 };
      pad.timestamp = performance.now();
    },
  };
  navigator.getGamepads = () => [window.__pad.plugged ? pad : null, null, null, null];
})();
"""


class Studio:
    def __init__(self, url: str, viewer_url: str, data_dir: Path) -> None:
        self.url, self.viewer_url, self.data_dir = url, viewer_url, data_dir


_LOGS: dict[int, Path] = {}
"""The output file of each `dolly up` started here, by pid. A file, not a pipe: nobody reads
a pipe while the studio runs, and a full one would block the studio mid-test."""


def studio_output(process: subprocess.Popen[str]) -> str:
    """What a `dolly up` started by `start_studio` printed so far."""
    log = _LOGS.get(process.pid)
    return log.read_text(errors="replace") if log is not None and log.exists() else ""


def start_studio(
    data_dir: Path, extra_env: dict[str, str] | None = None, extra_args: tuple[str, ...] = ()
) -> tuple[subprocess.Popen[str], Studio]:
    """`dolly up` on free loopback ports, once it answers (`extra_env`: e.g. DOLLY_AUTH;
    `extra_args`: e.g. --no-worker)."""
    assert UI_BUILT.exists(), "the UI is not built: run `make test` (it builds frontend/dist first)"
    port, viewer_port = free_port(), free_port()
    env = {**os.environ, "DOLLY_DATA_DIR": str(data_dir), **(extra_env or {})}
    data_dir.parent.mkdir(parents=True, exist_ok=True)
    log = data_dir.parent / f"dolly-up-{port}.log"
    with log.open("w") as output:
        process = subprocess.Popen(
            [DOLLY, "up", "--port", str(port), "--viewer-port", str(viewer_port), "--no-samples", *extra_args],
            env=env,
            stdout=output,
            stderr=subprocess.STDOUT,
            text=True,
        )
    _LOGS[process.pid] = log
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 240  # generous: a slow, busy machine imports torch slowly
    while True:
        try:
            with urllib.request.urlopen(f"{url}/api/health", timeout=5):
                break
        except OSError:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                process.wait()
                raise AssertionError(f"dolly up did not start:\n{studio_output(process)}") from None
            time.sleep(0.3)
    return process, Studio(url, f"http://127.0.0.1:{viewer_port}", data_dir)


def stop_studio(process: subprocess.Popen[str]) -> None:
    """Ctrl-C, as a user stops it: the studio must shut down cleanly."""
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, studio_output(process)


def sign_in_link(studio: Studio, user: str | None = None) -> str:
    """A fresh one-time sign-in link, as `dolly login-link` makes one: for the local user
    (single-user mode) or for `user`. Made here, on the studio's own database."""
    from app.accounts import AccountStore
    from app.core.config import Settings
    from app.core.db import Database

    db = Database(Settings(data_dir=studio.data_dir), upgrade=False)
    try:
        code = AccountStore(db, secret_key="unused: codes are not signed").create_sign_in_code(user)
    finally:
        db.dispose()
    return f"{studio.url}/api/auth/link?code={code}"


def sign_in(page, studio: Studio, user: str | None = None) -> None:
    """Sign the browser in with a fresh one-time link, as a user opens the one `dolly up`
    printed; returns once the studio shows who is signed in."""
    from playwright.sync_api import expect

    page.goto(sign_in_link(studio, user))
    expect(page.get_by_test_id("nav-user")).to_be_visible()


@pytest.fixture(scope="module")
def studio_up(tmp_path_factory) -> Iterator[Studio]:
    process, studio = start_studio(tmp_path_factory.mktemp("studio") / "data")
    yield studio
    stop_studio(process)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """One Chromium per browser file. Not one per test process: Playwright's sync API keeps
    its event loop marked running in the main thread while it is open, so a later file in
    the same process that calls `asyncio.run` (the takeover tests do) would fail."""
    from playwright.sync_api import expect, sync_playwright

    expect.set_options(timeout=PATIENCE_MS)
    assert Path(CHROMIUM).exists(), "the browser tests need Debian's chromium (make test installs it)"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS, headless=True)
        yield browser
        browser.close()


@pytest.fixture
def page(browser, studio_up):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    context.set_default_timeout(PATIENCE_MS)
    context.add_init_script(VIRTUAL_GAMEPAD)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    sign_in(page, studio_up)
    # Off the studio again: the test's first goto loads the page afresh, running the init
    # scripts it adds (a goto that changes only the #fragment would keep this document).
    page.goto("about:blank")
    yield page
    context.close()
    assert not errors, f"errors in the page: {errors}"


def screenshot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path


def still_screenshot(locator, name: str) -> bytes:
    """A screenshot of `locator` once it stopped changing: two shots alike in a row (viser
    fades new scene nodes in, and a camera image arrives a render later). Saved as `name`."""
    deadline = time.monotonic() + PATIENCE_S
    last = locator.screenshot()
    while (shot := locator.screenshot()) != last:
        assert time.monotonic() < deadline, f"{name}: the page never stood still"
        last = shot
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / f"{name}.png").write_bytes(shot)
    return shot
