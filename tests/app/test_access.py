"""Who may ask the studio for what (app.security, app.accounts): the Host and Origin checks, sign-in,
roles, API tokens and their lifecycle, on a real database, through the real app.

The browser's side (a page on another origin, the sign-in pages) is in tests/e2e/test_access.py.
"""

from __future__ import annotations

import io
import re
import time
from collections.abc import Iterator
from contextlib import redirect_stdout
from datetime import timedelta

import pytest
from sqlalchemy import update
from starlette.websockets import WebSocketDisconnect

from app.accounts import ApiToken, Role
from app.core.config import Settings
from app.models import utc_now
from app.security.guard import AGENT_ROUTES, PUBLIC_ROUTES, SESSION_COOKIE
from app.studio import Studio
from dolly.cli import main as dolly
from tests.app.conftest import api_on
from tests.loopback import LoopbackClient

# SQLite and PostgreSQL; argon2 at its cheapest (the tests make users and sign in by the dozen)
pytestmark = [pytest.mark.both_databases, pytest.mark.usefixtures("cheap_hashing")]

OWN_ORIGIN = "http://127.0.0.1"
EVIL = "http://evil.example"
BROWSER = {"sec-fetch-site": "same-origin", "origin": OWN_ORIGIN}
"""What a page of the studio itself sends with a change."""


@pytest.fixture
def accounts_studio(settings: Settings) -> Iterator[Studio]:
    """A studio that needs sign-in for everything (as beyond loopback)."""
    studio = Studio(settings.model_copy(update={"auth": "accounts"}))
    yield studio
    studio.close()


@pytest.fixture
def locked(accounts_studio: Studio) -> Iterator[LoopbackClient]:
    with api_on(accounts_studio) as client:
        yield client


@pytest.fixture
def demo(add_demo) -> int:
    """A demo's id, for changes that need one (a new dataset of it)."""
    return add_demo().id


def dataset(name: str, demo: int) -> dict:
    return {"name": name, "demo_ids": [demo]}


def use_cookie(client: LoopbackClient, value: str) -> None:
    """The browser holds this session cookie, and no other."""
    client.cookies.clear()
    client.cookies.set(SESSION_COOKIE, value)


def bearer(token: str) -> dict[str, str]:
    return {"authorization": f"Bearer {token}"}


def token_for(studio: Studio, role: str, name: str = "t") -> str:
    return studio.accounts.create_token(name, role, 30, created_by="test").secret


def websocket_refused(client: LoopbackClient, path: str, headers: dict[str, str] | None = None) -> bool:
    """True if the handshake was refused (closed before it was accepted)."""
    try:
        with client.websocket_connect(path, headers=headers or {}):
            return False
    except WebSocketDisconnect as closed:
        return closed.code == 1008


WEBSOCKETS = ("/ws/teleop", "/ws/robots/1/live", "/ws/agent")


def every_route(client: LoopbackClient) -> list[tuple[str, str]]:
    """(method, path with ids filled in) of every API route (from the app's own spec) and
    every WebSocket of the app."""
    routes = [
        (method.upper(), re.sub(r"\{[^}]+\}", "1", path))
        for path, operations in client.app.openapi()["paths"].items()
        for method in operations
    ]
    return routes + [("WEBSOCKET", path) for path in WEBSOCKETS]


# -- by design: every route -------------------------------------------------------------------


def test_every_route_refuses_a_request_without_credentials(locked):
    routes = every_route(locked)
    assert len(routes) > 50  # the enumeration found the API
    for method, path in routes:
        public = (method, path) in PUBLIC_ROUTES or AGENT_ROUTES.match(path)
        if method == "WEBSOCKET":
            if path != "/ws/agent":
                assert websocket_refused(locked, path), path
            continue
        answer = locked.request(method, path)
        if public:
            assert answer.status_code != 403, (method, path)
            if AGENT_ROUTES.match(path):  # the robot's token, checked by the route
                assert answer.status_code == 401, (method, path)
            continue
        assert answer.status_code == 401, (method, path, answer.text)
        assert answer.headers["www-authenticate"] == "Bearer"
        assert "sign in" in answer.json()["detail"]


def test_every_change_from_another_origin_is_refused_even_from_an_admin(locked, accounts_studio):
    admin = bearer(token_for(accounts_studio, "admin"))
    for method, path in every_route(locked):
        if method == "WEBSOCKET":
            assert websocket_refused(locked, path, {**admin, "origin": EVIL}), path
        elif method not in ("GET", "HEAD"):
            answer = locked.request(method, path, headers={**admin, "origin": EVIL})
            assert answer.status_code == 403, (method, path)
            assert "evil.example" in answer.json()["detail"]


def test_a_forged_host_is_refused_everywhere(client):
    for path in ("/", "/api/health", "/api/demos", "/docs"):
        answer = client.get(path, headers={"host": "rebound.evil.example"})
        assert answer.status_code == 403 and "DOLLY_ALLOWED_HOSTS" in answer.json()["detail"]
    assert websocket_refused(client, "/ws/teleop", {"host": "rebound.evil.example"})
    assert client.get("/api/health", headers={"host": "localhost:8000"}).status_code == 200
    assert client.get("/api/health", headers={"host": "[::1]:8000"}).status_code == 200


def test_allowed_hosts_and_origins_are_settings(settings, demo):
    studio = Studio(
        settings.model_copy(update={"allowed_hosts": "studio.example.com", "allowed_origins": "https://ui.example.com"})
    )
    with api_on(studio) as client:
        assert client.get("/api/demos", headers={"host": "studio.example.com"}).status_code == 200
        page = {"origin": "https://ui.example.com", **bearer(token_for(studio, "operator"))}
        made = client.post("/api/datasets", json=dataset("from-ui", demo), headers=page)
        assert made.status_code == 201
        assert client.post("/api/datasets", json=dataset("x", demo), headers={"origin": EVIL}).status_code == 403
    studio.close()


def test_cross_site_reads_and_null_origins_are_refused(client, demo):
    assert client.get("/api/demos", headers={"sec-fetch-site": "cross-site"}).status_code == 403
    assert client.post("/api/datasets", json=dataset("x", demo), headers={"origin": "null"}).status_code == 403
    # The same origin, with its port: allowed (the studio's own pages).
    answer = client.get("/api/demos", headers={"sec-fetch-site": "same-origin"})
    assert answer.status_code == 401  # a browser: it must sign in first (below)


# -- the loopback single-user mode ----------------------------------------------------------


def test_on_loopback_scripts_act_as_the_local_user_and_browsers_sign_in_with_a_one_time_link(client, studio, demo):
    me = client.get("/api/auth/me").json()
    assert me == {"mode": "local", "signed_in": True, "name": "local", "role": "admin", "via": "local"}
    assert client.post("/api/datasets", json=dataset("scripted", demo)).status_code == 201  # curl, no token

    assert client.get("/api/demos", headers=BROWSER).status_code == 401
    code = studio.accounts.create_sign_in_code()
    landed = client.get(f"/api/auth/link?code={code}", follow_redirects=False, headers={"sec-fetch-site": "none"})
    assert landed.status_code == 303 and landed.headers["location"] == "/"
    cookie = landed.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and f"{SESSION_COOKIE}=" in cookie
    assert client.get("/api/auth/me", headers=BROWSER).json()["via"] == "session"
    assert client.post("/api/datasets", json=dataset("from-the-page", demo), headers=BROWSER).status_code == 201

    client.cookies.clear()
    again = client.get(f"/api/auth/link?code={code}", follow_redirects=False)
    assert again.headers["location"] == "/#/signin?link=invalid" and "set-cookie" not in again.headers
    assert client.get("/api/demos", headers=BROWSER).status_code == 401


def test_a_local_session_is_worth_nothing_once_accounts_are_required(settings):
    local = Studio(settings)
    cookie = local.accounts.redeem_sign_in_code(local.accounts.create_sign_in_code(), local_mode=True)
    assert cookie is not None
    local.close()
    studio = Studio(settings.model_copy(update={"auth": "accounts"}))
    with api_on(studio) as client:
        use_cookie(client, cookie[0])
        assert client.get("/api/demos").status_code == 401
    studio.close()


# -- accounts: sign in, sign out, roles -----------------------------------------------------


def test_sign_in_and_out_with_a_password(locked, accounts_studio, demo):
    accounts_studio.accounts.create_user("ada", "correct horse", "operator")
    assert locked.post("/api/auth/login", json={"name": "ada", "password": "wrong"}).status_code == 401
    assert locked.post("/api/auth/login", json={"name": "nobody", "password": "wrong"}).status_code == 401
    signed_in = locked.post("/api/auth/login", json={"name": "ada", "password": "correct horse"}, headers=BROWSER)
    assert signed_in.status_code == 200 and signed_in.json()["role"] == "operator"
    cookie = locked.cookies[SESSION_COOKIE]
    assert locked.post("/api/datasets", json=dataset("ada's", demo), headers=BROWSER).status_code == 201
    assert locked.post("/api/robots", json={"name": "r", "backend": "twin"}, headers=BROWSER).status_code == 403

    tampered = cookie[:-2] + ("AA" if not cookie.endswith("AA") else "BB")
    use_cookie(locked, tampered)
    assert locked.get("/api/demos").status_code == 401
    use_cookie(locked, cookie)
    assert locked.post("/api/auth/logout", headers=BROWSER).status_code == 204
    use_cookie(locked, cookie)  # replayed after sign-out: the server forgot it
    assert locked.get("/api/demos").status_code == 401
    assert locked.get("/api/auth/me").json()["signed_in"] is False


def test_roles_viewer_reads_operator_works_admin_administers(locked, accounts_studio, demo):
    viewer, operator, admin = (bearer(token_for(accounts_studio, role)) for role in ("viewer", "operator", "admin"))
    assert locked.get("/api/demos", headers=viewer).status_code == 200
    refused = locked.post("/api/jobs", json={"kind": "train", "config": {}}, headers=viewer)
    assert refused.status_code == 403 and "operator" in refused.json()["detail"]
    assert websocket_refused(locked, "/ws/teleop", viewer)
    assert not websocket_refused(locked, "/ws/teleop", operator)
    # Accepted, then closed: there is no robot 1.
    with (
        pytest.raises(WebSocketDisconnect) as unknown_robot,
        locked.websocket_connect("/ws/robots/1/live", headers=viewer) as ws,
    ):
        ws.receive_text()
    assert unknown_robot.value.code == 4404

    assert locked.post("/api/datasets", json=dataset("ops", demo), headers=operator).status_code == 201
    for method, path in (
        ("POST", "/api/robots"),
        ("POST", "/api/robots/1/token"),
        ("POST", "/api/robots/1/deploy"),
        ("POST", "/api/demos/1/purge"),
        ("GET", "/api/policies/1/model"),
        ("GET", "/api/tokens"),
        ("GET", "/api/users"),
    ):
        answer = locked.request(method, path, headers=operator, json={})
        assert answer.status_code == 403, (method, path, answer.text)
        assert locked.request(method, path, headers=admin, json={}).status_code != 403, (method, path)
    assert locked.post("/api/robots/1/estop", headers=operator, json={}).status_code == 404  # allowed: no robot 1


def test_robot_tokens_open_only_the_agents_routes(locked, accounts_studio):
    from app.robots.registry import RobotRegistry

    _, robot_token = RobotRegistry(accounts_studio.db).create("rosie", "twin")
    assert locked.get("/api/demos", headers=bearer(robot_token)).status_code == 401
    api_token = token_for(accounts_studio, "admin")
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        locked.websocket_connect("/ws/agent", headers=bearer(api_token)) as ws,
    ):
        ws.receive_text()
    assert refused.value.code == 4401  # the agent route wants the robot's token


def test_open_websockets_close_when_their_credentials_end(locked, accounts_studio, monkeypatch):
    monkeypatch.setattr("app.security.live_credentials.RECHECK_S", 0.05)
    made = accounts_studio.accounts.create_token("pad", "operator", 30, created_by="test")
    accounts_studio.accounts.create_user("vi", "vi's password", "operator")
    vi = LoopbackClient(locked.app)
    assert vi.post("/api/auth/login", json={"name": "vi", "password": "vi's password"}).status_code == 200
    ends = {
        "revoked": (locked, bearer(made.secret), lambda: accounts_studio.accounts.revoke_token(made.token.id)),
        "demoted": (vi, {}, lambda: accounts_studio.accounts.update_user(user_id("vi"), role=Role.viewer)),
    }

    def user_id(name: str) -> int:
        return accounts_studio.accounts.user_named(name).id

    for why, (client, headers, end) in ends.items():
        with client.websocket_connect("/ws/teleop", headers=headers) as ws:
            assert ws.receive_json()["type"] == "hello"
            end()
            deadline = time.monotonic() + 60  # reached only if the studio never notices
            message = ws.receive()
            while message["type"] != "websocket.close":  # telemetry and frames flow until it does
                assert time.monotonic() < deadline, f"{why}: the socket stayed open"
                message = ws.receive()
            assert message["code"] == 4401, why


# -- API tokens -------------------------------------------------------------------------------


def test_api_token_lifecycle(locked, accounts_studio):
    admin = bearer(token_for(accounts_studio, "admin", name="root"))
    made = locked.post("/api/tokens", json={"name": "ci", "role": "viewer", "expires_in_days": 7}, headers=admin)
    assert made.status_code == 201
    token = made.json()
    assert token["token"].startswith("dolly_") and token["active"] and token["role"] == "viewer"
    listed = locked.get("/api/tokens", headers=admin).json()
    assert [item["name"] for item in listed["items"]] == ["root", "ci"]
    assert token["token"] not in str(listed)  # shown once, never again
    assert accounts_studio.accounts.tokens()[1].token_hash != token["token"]  # stored hashed

    ci = bearer(token["token"])
    assert locked.get("/api/demos", headers=ci).status_code == 200
    assert locked.get("/api/tokens", headers=admin).json()["items"][1]["last_used_at"] is not None

    revoked = locked.delete(f"/api/tokens/{token['id']}", headers=admin)
    assert revoked.status_code == 200 and revoked.json()["active"] is False
    assert locked.get("/api/demos", headers=ci).status_code == 401

    expiring = locked.post("/api/tokens", json={"name": "soon", "role": "viewer"}, headers=admin).json()
    assert locked.get("/api/demos", headers=bearer(expiring["token"])).status_code == 200
    with accounts_studio.db.session() as session:  # a day later than its expiry
        session.execute(
            update(ApiToken).where(ApiToken.id == expiring["id"]).values(expires_at=utc_now() - timedelta(days=1))
        )
        session.commit()
    assert locked.get("/api/demos", headers=bearer(expiring["token"])).status_code == 401
    assert locked.get("/api/tokens", headers=admin).json()["items"][2]["active"] is False

    for bad in ({"name": "", "role": "viewer"}, {"name": "x", "role": "god"}, {"name": "x", "expires_in_days": 0}):
        assert locked.post("/api/tokens", json=bad, headers=admin).status_code == 422
    assert locked.delete("/api/tokens/999", headers=admin).status_code == 404


# -- users --------------------------------------------------------------------------------------


def test_users_are_managed_by_admins_and_the_last_admin_stays(locked, accounts_studio):
    admin = bearer(token_for(accounts_studio, "admin"))
    made = locked.post("/api/users", json={"name": "bob", "password": "12345678", "role": "viewer"}, headers=admin)
    assert made.status_code == 201 and "password" not in made.json()
    assert locked.post("/api/users", json={"name": "bob", "password": "12345678"}, headers=admin).status_code == 409
    assert locked.post("/api/users", json={"name": "eve", "password": "short"}, headers=admin).status_code == 422
    bob = made.json()["id"]

    signed_in = locked.post("/api/auth/login", json={"name": "bob", "password": "12345678"})
    assert signed_in.status_code == 200
    bobs_cookie = locked.cookies[SESSION_COOKIE]
    locked.cookies.clear()
    assert locked.patch(f"/api/users/{bob}", json={"role": None}, headers=admin).status_code == 422
    promoted = locked.patch(f"/api/users/{bob}", json={"role": "operator"}, headers=admin)
    assert promoted.status_code == 200 and promoted.json()["role"] == "operator"
    use_cookie(locked, bobs_cookie)
    assert locked.get("/api/auth/me").json()["role"] == "operator"  # a session follows its user
    locked.cookies.clear()
    assert locked.patch(f"/api/users/{bob}", json={"disabled": True}, headers=admin).status_code == 200
    use_cookie(locked, bobs_cookie)
    assert locked.get("/api/demos").status_code == 401  # disabled: the session ended
    locked.cookies.clear()
    assert locked.post("/api/auth/login", json={"name": "bob", "password": "12345678"}).status_code == 401

    root = accounts_studio.accounts.create_user("root", "root-password", "admin")
    assert locked.patch(f"/api/users/{root.id}", json={"role": "viewer"}, headers=admin).status_code == 409
    assert locked.delete(f"/api/users/{root.id}", headers=admin).status_code == 409
    assert locked.delete(f"/api/users/{bob}", headers=admin).status_code == 204
    assert [user["name"] for user in locked.get("/api/users", headers=admin).json()["items"]] == ["root"]


def test_a_user_changes_their_own_password(locked, accounts_studio):
    accounts_studio.accounts.create_user("cam", "first password", "viewer")
    other = LoopbackClient(locked.app)
    assert other.post("/api/auth/login", json={"name": "cam", "password": "first password"}).status_code == 200
    assert locked.post("/api/auth/login", json={"name": "cam", "password": "first password"}).status_code == 200
    change = {"current_password": "wrong password", "new_password": "second password"}
    assert locked.post("/api/auth/password", json=change, headers=BROWSER).status_code == 401
    change["current_password"] = "first password"
    assert locked.post("/api/auth/password", json=change, headers=BROWSER).status_code == 204
    assert locked.get("/api/auth/me").json()["name"] == "cam"  # this browser stays signed in
    assert other.get("/api/demos").status_code == 401  # the other session ended
    assert other.post("/api/auth/login", json={"name": "cam", "password": "second password"}).status_code == 200


# -- the command line ---------------------------------------------------------------------------


def test_the_first_admin_and_tokens_from_the_command_line(accounts_studio, monkeypatch, capsys):
    from app.security.cli import sign_in_banner

    banner = sign_in_banner(accounts_studio.settings, accounts_studio.accounts)
    password = re.search(r"password '([^']+)'", banner[0])
    assert password and "admin" in banner[0]
    assert accounts_studio.accounts.verify("admin", password.group(1)).role == "admin"
    assert "Created" not in sign_in_banner(accounts_studio.settings, accounts_studio.accounts)[0]  # once

    settings = accounts_studio.settings
    monkeypatch.setenv("DOLLY_DATA_DIR", str(settings.data_dir))
    monkeypatch.setenv("DOLLY_AUTH", "accounts")
    if settings.database_url:
        monkeypatch.setenv("DOLLY_DATABASE_URL", settings.database_url)
    monkeypatch.setattr("sys.stdin", io.StringIO("a long password\n"))
    assert dolly(["users", "create", "dee", "--role", "operator", "--password-stdin"]) == 0
    assert accounts_studio.accounts.verify("dee", "a long password").role == "operator"
    capsys.readouterr()
    assert dolly(["tokens", "create", "--name", "ci", "--role", "viewer"]) == 0
    token = capsys.readouterr().out.strip()
    principal = accounts_studio.accounts.principal_for_token(token)
    assert principal is not None and principal.role == "viewer"
    assert dolly(["login-link"]) == 2  # accounts mode: whose link?
    out = io.StringIO()
    with redirect_stdout(out):
        assert dolly(["login-link", "--user", "dee"]) == 0
    code = out.getvalue().strip().rpartition("code=")[2]
    assert accounts_studio.accounts.redeem_sign_in_code(code, local_mode=False) is not None
