"""Browser tests: the real studio (`dolly up`) on loopback, driven in Debian's Chromium.

Screenshots go to `test-artifacts/` (kept by CI). A virtual gamepad replaces
`navigator.getGamepads` before the page loads; the test moves its sticks through
`window.__pad`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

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


def start_studio(data_dir: Path) -> tuple[subprocess.Popen[str], Studio]:
    """`dolly up` on free loopback ports, once it answers."""
    assert UI_BUILT.exists(), "the UI is not built: run `make test` (it builds frontend/dist first)"
    port, viewer_port = free_port(), free_port()
    env = {**os.environ, "DOLLY_DATA_DIR": str(data_dir)}
    process = subprocess.Popen(
        [DOLLY, "up", "--port", str(port), "--viewer-port", str(viewer_port), "--no-samples"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 90
    while True:
        try:
            with urllib.request.urlopen(f"{url}/api/health", timeout=2):
                break
        except OSError:
            if process.poll() is not None or time.monotonic() > deadline:
                process.kill()
                raise AssertionError(f"dolly up did not start:\n{process.stdout.read()}") from None
            time.sleep(0.3)
    return process, Studio(url, f"http://127.0.0.1:{viewer_port}", data_dir)


def stop_studio(process: subprocess.Popen[str]) -> None:
    """Ctrl-C, as a user stops it: the studio must shut down cleanly."""
    process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, process.stdout.read() if process.stdout else ""


@pytest.fixture(scope="module")
def studio_up(tmp_path_factory) -> Iterator[Studio]:
    process, studio = start_studio(tmp_path_factory.mktemp("studio") / "data")
    yield studio
    stop_studio(process)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "the browser tests need Debian's chromium (make test installs it)"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS, headless=True)
        yield browser
        browser.close()


@pytest.fixture
def page(browser, studio_up):
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    context.add_init_script(VIRTUAL_GAMEPAD)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    yield page
    context.close()
    assert not errors, f"errors in the page: {errors}"


def screenshot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path
