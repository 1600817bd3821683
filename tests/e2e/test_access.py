"""Who may use the studio, in the browser: a page on another site can change nothing and
drive nothing, signing in and out in both modes, roles in the UI, API tokens made and
revoked on the Access page.

Runs the real `dolly up` (one in the loopback single-user mode, one with DOLLY_AUTH=accounts)
and drives Debian's Chromium; the other site is a second HTTP server on another port. What
the studio holds is checked through the API by a script, as a user's scripts see it.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import threading
from collections.abc import Callable, Iterator
from dataclasses import replace
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.e2e.conftest import (
    PATIENCE_MS,
    Studio,
    eventually,
    screenshot,
    sign_in,
    start_studio,
    stop_studio,
    studio_output,
)
from tests.test_cli import DOLLY

pytestmark = pytest.mark.slow

# The studios here need no training worker and no 3D viewer: fewer processes on a small machine.
LEAN = ("--no-worker", "--no-viewer")


def printed(process: subprocess.Popen[str], pattern: str) -> re.Match[str]:
    """A line `dolly up` printed (it prints its sign-in lines once the server answers)."""
    return eventually(lambda: re.search(pattern, studio_output(process)), f"dolly up printed {pattern!r}")


@pytest.fixture(scope="module")
def local_up(tmp_path_factory) -> Iterator[tuple[subprocess.Popen[str], Studio]]:
    """`dolly up` in its default mode on loopback (single-user), with its twin robot."""
    process, studio = start_studio(tmp_path_factory.mktemp("local") / "data", extra_args=LEAN)
    yield process, studio
    stop_studio(process)


@pytest.fixture(scope="module")
def accounts_up(tmp_path_factory) -> Iterator[tuple[subprocess.Popen[str], Studio]]:
    """`dolly up` with DOLLY_AUTH=accounts: sign-in or a token for everything."""
    data_dir = tmp_path_factory.mktemp("accounts") / "data"
    process, studio = start_studio(data_dir, extra_env={"DOLLY_AUTH": "accounts"}, extra_args=(*LEAN, "--no-twin"))
    yield process, studio
    stop_studio(process)


@pytest.fixture
def new_page(browser) -> Iterator[Callable[..., Any]]:
    """Pages in fresh browser contexts (no cookies), closed at the end; no script errors allowed."""
    contexts, errors = [], []

    def open_page(**options: Any) -> Any:
        context = browser.new_context(viewport={"width": 1400, "height": 1000}, **options)
        context.set_default_timeout(PATIENCE_MS)
        contexts.append(context)
        page = context.new_page()
        page.on("pageerror", lambda error: errors.append(str(error)))
        return page

    yield open_page
    for context in contexts:
        context.close()
    assert not errors, f"errors in the page: {errors}"


# -- a page on another site ------------------------------------------------------------------

ATTACK_PAGE = """<!doctype html>
<meta charset="utf-8"><title>Cute cat videos</title>
<body><h1>Nothing to see here</h1>
<script>
const plan = __PLAN__;
const results = {};
window.__results = results;

function tryWebSocket(name, path) {
  return new Promise((resolve) => {
    const events = (results[name] = []);
    const socket = new WebSocket(plan.studio.replace(/^http/, "ws") + path);
    socket.onopen = () => { events.push("open"); socket.close(); };
    socket.onmessage = () => events.push("message");
    socket.onerror = () => events.push("error");
    socket.onclose = () => { events.push("close"); resolve(); };
  });
}

async function tryFetch(name, method, path, body, mode = "no-cors", headers = {}) {
  try {
    const answer = await fetch(plan.studio + path, { method, body, mode, headers, credentials: "include" });
    results[name] = `answered (${answer.type} ${answer.status})`;
  } catch (error) {
    results[name] = `failed (${error})`;
  }
}

function tryForm(name, path, file) {
  return new Promise((resolve) => {
    const frame = document.createElement("iframe");
    frame.name = name;
    document.body.append(frame);
    const form = document.createElement("form");
    form.method = "POST";
    form.action = plan.studio + path;
    form.target = name;
    if (file) {
      form.enctype = "multipart/form-data";
      const input = document.createElement("input");
      input.type = "file";
      input.name = "file";
      const transfer = new DataTransfer();
      transfer.items.add(file);
      input.files = transfer.files;
      form.append(input);
    }
    document.body.append(form);
    frame.addEventListener("load", () => { results[name] = "submitted"; resolve(); }, { once: true });
    form.submit();
  });
}

(async () => {
  for (const [name, path] of Object.entries(plan.sockets)) await tryWebSocket(`websocket ${name}`, path);
  for (const [name, path] of Object.entries(plan.posts)) {
    await tryFetch(`fetch ${name}`, "POST", path);
    await tryForm(`form ${name}`, path);
  }
  const zip = await (await fetch("/demos.zip")).blob();  // a valid import, from this site
  const file = new File([zip], "demos.zip", { type: "application/zip" });
  const data = new FormData();
  data.append("file", file);
  await tryFetch("fetch import", "POST", plan.import, data);
  await tryForm("form import", plan.import, file);
  // Not a simple request: the browser asks first (a CORS preflight), and the studio says no.
  await tryFetch("fetch patch", "PATCH", plan.patch, JSON.stringify({ rating: 1, tags: ["pwned"] }), "cors",
                 { "content-type": "application/json" });
  window.__done = true;
})();
</script>
"""


class OtherSite:
    """A second web server on loopback (another port: another origin) serving the attack page."""

    def __init__(self, page: str, files: dict[str, bytes]) -> None:
        contents = {"/": page.encode(), **files}

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                body = contents.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                self.send_response(200)
                kind = "text/html; charset=utf-8" if self.path == "/" else "application/octet-stream"
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:  # quiet
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


REFUSED_LINE = re.compile(r"^refused (?P<method>\S+) (?P<path>\S+) from .*?: (?P<detail>.*)$", re.MULTILINE)


def wait_for_refusals(process: subprocess.Popen[str], since: int, expected: list[tuple[str, str]], origin: str) -> None:
    """Wait until the studio's log (after its first `since` characters) says that its guard
    refused each (method, path) in `expected`, as many times, for coming from `origin`."""

    def refused() -> list[tuple[str, str]]:
        log = studio_output(process)[since:]
        return [(m["method"], m["path"]) for m in REFUSED_LINE.finditer(log) if repr(origin) in m["detail"]]

    def all_there() -> bool:
        seen = refused()
        return all(seen.count(request) >= expected.count(request) for request in set(expected))

    try:
        eventually(all_there, f"the studio refused every request from {origin}")
    except AssertionError:
        raise AssertionError(f"refused: {refused()}, expected: {expected}") from None


def make_library(data_dir: Path, take_dir: Path) -> tuple[dict[str, int], bytes]:
    """Demos to attack (saved, trashed, two interrupted takes) written on the studio's own
    database, and a valid import zip; returns their ids and the zip."""
    from app.core.config import Settings
    from app.library.exports import export_imitation, zip_directory
    from app.models import Demo, DemoSource
    from app.studio import Studio as Services
    from tests.app.conftest import record_expert

    take = record_expert("base", seed=0, max_steps=15)
    services = Services(Settings(data_dir=data_dir))
    try:
        library = services.library
        saved = library.add(take, "base", start="P3", operator="e2e", tags=["keep-me"], rating=3)
        trashed = library.add(take, "base", start="P3", operator="e2e", tags=["in-the-trash"])
        library.trash(trashed.id)
        interrupted = []
        for _ in range(2):
            demo = library.begin_recording("base", "P3", "e2e", DemoSource.teleop)
            library.flush_recording(demo.id, take)
            library.mark_incomplete(demo.id)
            interrupted.append(demo.id)
    finally:
        services.close()
    plain = replace(take, infos=json.loads(json.dumps(take.infos, default=float)))
    folder = export_imitation([(Demo(id=1, task="base", start="P3"), plain)], take_dir / "upload")
    upload = zip_directory(folder, take_dir / "upload.zip").read_bytes()
    ids = {"saved": saved.id, "trashed": trashed.id, "discard": interrupted[0], "keep": interrupted[1]}
    return ids, upload


def studio_state(script: httpx.Client, robot_id: int) -> dict[str, Any]:
    """What an attack would change: the library and its trash, the jobs, the robot, its runs."""

    def demos(trash: bool) -> list[tuple[Any, ...]]:
        items = script.get("/api/demos", params={"limit": 500, "trash": trash}).json()["items"]
        fields = ("id", "status", "rating", "excluded", "deleted_at", "notes")
        return sorted((*(d[f] for f in fields), tuple(sorted(d["tags"]))) for d in items)

    robot = script.get(f"/api/robots/{robot_id}").json()
    return {
        "library": demos(trash=False),
        "trash": demos(trash=True),
        "jobs": [(j["id"], j["status"], j["cancel_requested"]) for j in script.get("/api/jobs").json()["items"]],
        "robot": {k: robot[k] for k in ("token_created_at", "token_revoked", "deployed_policy_id", "run_id")},
        "campaign": script.get(f"/api/robots/{robot_id}/sim2real").status_code,  # 404: none ever ran
        "runs": script.get("/api/runs", params={"robot_id": robot_id, "include_series": False}).json()["total"],
    }


def test_a_page_on_another_site_can_change_nothing_and_drive_nothing(local_up, new_page, tmp_path):
    from playwright.sync_api import expect

    from tests.e2e.test_robot_page import register_policy

    process, studio = local_up
    script = httpx.Client(base_url=studio.url, timeout=30)  # on loopback, no Origin: the local user
    ids, upload = make_library(studio.data_dir, tmp_path)
    imported = script.post("/api/demos/import", params={"task": "base"}, files={"file": ("d.zip", upload)})
    assert imported.status_code == 201, imported.text  # the same zip, from a script: valid
    job = script.post("/api/jobs", json={"algo": "ppo", "task": "base", "total_timesteps": 2048}).json()
    assert job["status"] == "queued"  # no worker here: it stays cancellable

    def online_twin() -> dict[str, Any] | None:
        return next((r for r in script.get("/api/robots").json()["items"] if r["name"] == "twin" and r["online"]), None)

    twin = eventually(online_twin, "the twin robot's agent is online")
    policy_id = register_policy(studio.data_dir)
    assert script.post(f"/api/robots/{twin['id']}/deploy", json={"policy_id": policy_id}).status_code == 202
    eventually(lambda: script.get(f"/api/robots/{twin['id']}").json()["deploy_status"] == "ready", "deployed")
    before = studio_state(script, twin["id"])

    robot = f"/api/robots/{twin['id']}"
    plan = {
        "studio": studio.url,
        "sockets": {"teleop": "/ws/teleop", "live": f"/ws/robots/{twin['id']}/live"},
        "posts": {
            "purge": f"/api/demos/{ids['trashed']}/purge",
            "restore": f"/api/demos/{ids['trashed']}/restore",
            "discard": f"/api/demos/{ids['discard']}/discard",
            "keep": f"/api/demos/{ids['keep']}/keep",
            "cancel": f"/api/jobs/{job['id']}/cancel",
            "token": f"{robot}/token",
            "estop": f"{robot}/estop",
            "sim2real": f"{robot}/sim2real",
        },
        "import": "/api/demos/import?task=base",
        "patch": f"/api/demos/{ids['saved']}",
    }
    other_site = OtherSite(ATTACK_PAGE.replace("__PLAN__", json.dumps(plan)), {"/demos.zip": upload})
    signed_in = new_page()
    sign_in(signed_in, studio)
    cookies = {c["name"]: c for c in signed_in.context.cookies(studio.url)}
    assert cookies["dolly_session"]["httpOnly"] and cookies["dolly_session"]["sameSite"] == "Strict"
    # Not signed in; signed in, from a page on the same host (127.0.0.1, another port: the
    # browser sends the cookie, only the Origin check stops it); signed in, from another host
    # (localhost: cross-site, the SameSite cookie stays home, and the Origin check holds too).
    rounds = [("not signed in", new_page(), "127.0.0.1"), ("signed in", signed_in, "127.0.0.1")]
    rounds.append(("signed in, cross-site", signed_in, "localhost"))
    try:
        for name, page, host in rounds:
            origin = f"http://{host}:{other_site.port}"
            log_before = len(studio_output(process))
            page.goto(f"{origin}/")
            page.wait_for_function("window.__done === true")
            results = page.evaluate("window.__results")
            for socket in plan["sockets"]:
                events = results[f"websocket {socket}"]
                assert "open" not in events and "message" not in events, (name, socket, events)
                assert events[-1] == "close", (name, socket, events)
            assert results["fetch patch"].startswith("failed"), (name, results["fetch patch"])  # the preflight failed

            # Each request reached the studio and was refused there, for its Origin.
            expected = [("WEBSOCKET", path) for path in plan["sockets"].values()]
            expected += [("POST", path) for path in plan["posts"].values()] * 2  # a fetch and a form each
            expected += [("POST", "/api/demos/import")] * 2
            wait_for_refusals(process, log_before, expected, origin)
            screenshot(page, f"other-site-{name.replace(' ', '-').replace(',', '')}")
    finally:
        other_site.close()

    # Nothing changed: the library, its trash, the job, the robot (its token, so its agent is
    # still on line), no campaign, no run.
    assert studio_state(script, twin["id"]) == before
    assert script.get(robot).json()["online"] is True
    # And the studio still works for its own page.
    signed_in.goto(f"{studio.url}/#/library")
    expect(signed_in.get_by_test_id("demo-row").first).to_be_visible()


# -- signing in --------------------------------------------------------------------------------


def test_local_mode_asks_for_the_link_and_takes_it_once(local_up, new_page):
    from playwright.sync_api import expect

    process, studio = local_up
    link = printed(process, r"Open this link to sign the browser in[^:]*: (\S+)")[1]
    assert link.startswith(f"{studio.url}/api/auth/link?code=")

    page = new_page()
    page.goto(f"{studio.url}/#/library")
    signin = page.get_by_test_id("signin-page")
    expect(signin).to_have_attribute("data-mode", "local")
    expect(page.get_by_test_id("signin-link-help")).to_contain_text("dolly login-link")
    expect(page.get_by_test_id("signin-link-help")).to_contain_text("dolly up")
    expect(page.get_by_test_id("nav-library")).to_have_count(0)  # no studio before signing in
    assert page.evaluate("fetch('/api/demos').then(r => r.status)") == 401  # a browser is no script
    screenshot(page, "signin-local")

    page.goto(link)  # the link `dolly up` printed
    expect(page.get_by_test_id("nav-user")).to_have_text("local user")
    expect(page.get_by_test_id("nav-role")).to_have_text("admin")
    expect(page.get_by_test_id("connection-status")).to_have_text("connected")  # Capture, driving
    assert page.evaluate("fetch('/api/demos').then(r => r.status)") == 200

    again = new_page()
    again.goto(link)  # used already: refused, and the page says what to do
    expect(again.get_by_test_id("signin-link-invalid")).to_contain_text("dolly login-link")
    assert again.url.endswith("#/signin?link=invalid")
    assert again.evaluate("fetch('/api/demos').then(r => r.status)") == 401
    screenshot(again, "signin-link-used")


def test_accounts_mode_sign_in_roles_and_sign_out(accounts_up, new_page):
    from playwright.sync_api import expect

    _, studio = accounts_up
    created = subprocess.run(
        [DOLLY, "users", "create", "vic", "--role", "viewer", "--password-stdin"],
        input="vic's password\n",
        env={**os.environ, "DOLLY_DATA_DIR": str(studio.data_dir)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert created.returncode == 0, created.stderr

    page = new_page()
    page.goto(f"{studio.url}/#/library")
    expect(page.get_by_test_id("signin-page")).to_have_attribute("data-mode", "accounts")
    expect(page.get_by_test_id("signin-link-help")).to_have_count(0)
    page.get_by_test_id("signin-name").fill("vic")
    page.get_by_test_id("signin-password").fill("not vic's password")
    page.get_by_test_id("signin-submit").click()
    expect(page.get_by_test_id("signin-error")).to_have_text("wrong name or password")
    screenshot(page, "signin-wrong-password")

    page.get_by_test_id("signin-password").fill("vic's password")
    page.get_by_test_id("signin-submit").click()
    expect(page.get_by_test_id("demo-total")).to_have_text("0 demos")  # the page asked for: the library
    expect(page.get_by_test_id("nav-user")).to_have_text("vic")
    expect(page.get_by_test_id("nav-role")).to_have_text("viewer")
    expect(page.get_by_test_id("nav-library")).to_have_attribute("aria-current", "page")
    expect(page.get_by_test_id("nav-access")).to_have_count(0)  # no Access tab for a viewer

    # A viewer watches training but cannot start it: the page says why, the API refuses.
    page.get_by_test_id("nav-train").click()
    expect(page.get_by_test_id("train-submit")).to_be_disabled()
    expect(page.get_by_test_id("train-blocked")).to_contain_text("needs the operator role (vic is viewer)")
    answer = page.evaluate(
        """() => fetch('/api/jobs', {method: 'POST', headers: {'content-type': 'application/json'},
                 body: JSON.stringify({algo: 'ppo', task: 'base', total_timesteps: 2048})})
                 .then(async r => [r.status, (await r.json()).detail])"""
    )
    assert answer == [403, "this needs the operator role; vic is viewer"]
    # ... nor run the robots (the Robot page's admin commands say so) ...
    page.get_by_test_id("nav-robot").click()
    expect(page.get_by_test_id("robot-register-blocked")).to_contain_text("needs the admin role (vic is viewer)")
    # ... nor drive: the teleop handshake is refused, and the Capture page says why.
    page.get_by_test_id("nav-capture").click()
    expect(page.get_by_test_id("connection-status")).to_have_text(
        "The studio refused the connection: the operator role is needed (vic is viewer)"
    )
    screenshot(page, "viewer-capture")

    # Vic changes their own password (the name in the nav: their account page).
    page.get_by_test_id("nav-user").click()
    expect(page.get_by_test_id("account")).to_contain_text("role viewer")
    page.get_by_test_id("password-current").fill("vic's password")
    page.get_by_test_id("password-new").fill("vic's new password")
    page.get_by_test_id("password-change").click()
    expect(page.get_by_test_id("password-changed")).to_be_visible()

    page.get_by_test_id("sign-out").click()
    expect(page.get_by_test_id("signin-page")).to_be_visible()
    assert page.url.endswith("#/signin?next=account")
    assert page.evaluate("fetch('/api/demos').then(r => r.status)") == 401
    page.get_by_test_id("signin-name").fill("vic")
    page.get_by_test_id("signin-password").fill("vic's new password")
    page.get_by_test_id("signin-submit").click()
    expect(page.get_by_test_id("account")).to_be_visible()  # back where vic signed out


def test_the_first_admin_manages_users_on_the_access_page(accounts_up, new_page):
    from playwright.sync_api import expect

    process, studio = accounts_up
    password = printed(process, r"Created the first admin: user 'admin', password '([^']+)'")[1]
    page = new_page()
    page.goto(f"{studio.url}/#/access")
    page.get_by_test_id("signin-name").fill("admin")
    page.get_by_test_id("signin-password").fill(password)
    page.get_by_test_id("signin-submit").click()
    expect(page.get_by_test_id("nav-access")).to_have_attribute("aria-current", "page")

    page.get_by_test_id("user-name").fill("olga")
    page.get_by_test_id("user-password").fill("olga's password")
    page.get_by_test_id("user-new-role").select_option("operator")
    page.get_by_test_id("user-create").click()
    row = page.locator('[data-testid="user-row"][data-user-name="olga"]')
    expect(row.get_by_test_id("user-role")).to_have_value("operator")

    def olga_signs_in() -> int:
        answer = httpx.post(f"{studio.url}/api/auth/login", json={"name": "olga", "password": "olga's password"})
        return answer.status_code

    assert olga_signs_in() == 200
    row.get_by_test_id("user-role").select_option("viewer")
    expect(page.get_by_test_id("users-notice")).to_have_text("olga is viewer now.")
    row.get_by_test_id("user-disabled").check()
    expect(page.get_by_test_id("users-notice")).to_contain_text("olga is disabled")
    assert olga_signs_in() == 401
    screenshot(page, "access-users")
    page.once("dialog", lambda dialog: dialog.accept())
    row.get_by_test_id("user-delete").click()
    expect(row).to_have_count(0)
    me = page.locator('[data-testid="user-row"][data-user-name="admin"]')
    expect(me.get_by_test_id("user-delete")).to_be_disabled()  # not oneself


def test_an_admin_makes_a_token_a_script_uses_it_until_it_is_revoked(local_up, new_page):
    from playwright.sync_api import expect

    _, studio = local_up
    page = new_page()
    page.context.grant_permissions(["clipboard-read", "clipboard-write"], origin=studio.url)
    sign_in(page, studio)
    page.get_by_test_id("nav-access").click()
    page.get_by_test_id("token-name").fill("e2e-script")
    page.get_by_test_id("token-role").select_option("viewer")
    page.get_by_test_id("token-create").click()
    expect(page.get_by_test_id("token-reveal")).to_contain_text("shown only this once")
    page.get_by_test_id("token-copy").click()
    expect(page.get_by_test_id("token-copied")).to_have_text("Copied.")
    token = page.evaluate("navigator.clipboard.readText()")
    assert token == page.get_by_test_id("api-token").inner_text().strip() and token.startswith("dolly_")
    screenshot(page, "access-token")

    bearer = {"Authorization": f"Bearer {token}"}
    assert httpx.get(f"{studio.url}/api/demos", headers=bearer).status_code == 200
    me = httpx.get(f"{studio.url}/api/auth/me", headers=bearer).json()
    assert (me["name"], me["role"], me["via"]) == ("token:e2e-script", "viewer", "token")

    row = page.locator('[data-testid="token-row"][data-token-name="e2e-script"]')
    page.once("dialog", lambda dialog: dialog.accept())
    row.get_by_test_id("token-revoke").click()
    expect(row.get_by_test_id("token-state")).to_have_attribute("data-state", "revoked")
    refused = httpx.get(f"{studio.url}/api/demos", headers=bearer)
    assert refused.status_code == 401, refused.text
