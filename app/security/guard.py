"""The request guard: every HTTP request and WebSocket handshake passes here first.

The studio drives robots, so a request it should not obey is a safety problem. What
Jupyter and Ray's dashboard learned, in one ASGI middleware (so that no route can forget
it), in this order:

1. **Host.** The Host header must name a host the studio serves under (the loopback
   names, DOLLY_HOST, DOLLY_ALLOWED_HOSTS): a page that rebinds its own DNS name to
   127.0.0.1 sends its own name, and is refused (403).
2. **Origin.** A WebSocket handshake, and a request that may change something (POST, PUT,
   PATCH, DELETE), carrying an Origin must come from the studio's own origin or one in
   DOLLY_ALLOWED_ORIGINS; `Sec-Fetch-Site: cross-site` is refused too, for any `/api`
   request. Browsers always send these and a page cannot forge them: no other web page
   can change or drive anything, whatever it learned.
3. **Who.** An `Authorization: Bearer` API token, or the `dolly_session` cookie of a
   signed-in browser (HttpOnly, SameSite=Strict, signed with the secret). In the loopback
   single-user mode, a request that is not a browser's (no Origin, no Sec-Fetch-Site:
   curl, scripts on this machine) acts as the local user; a browser signs in with the
   one-time link `dolly up` prints. Otherwise 401.
4. **Role floor.** Reading needs `viewer`, changing or a WebSocket `operator`; routes that
   need `admin` say so (`AdminOnly` in app.api.deps) and can only raise the floor.

Robot agents present their robot's token on their own routes (`/ws/agent`, the deployed
policy's files), which check it; Host and Origin hold there too. A WebSocket refused
here is closed before it is accepted (the browser sees the handshake fail with 403).
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Callable
from http.cookies import SimpleCookie

import anyio
from starlette.types import ASGIApp, Receive, Scope, Send

from app.accounts import LOCAL_USER, AccountStore, Principal, Role
from app.api.deps import bearer_token
from app.core.config import Settings

log = logging.getLogger("dolly.security")

SESSION_COOKIE = "dolly_session"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
PUBLIC_ROUTES = frozenset(
    {
        ("GET", "/api/health"),
        ("GET", "/api/auth/me"),
        ("POST", "/api/auth/login"),
        ("POST", "/api/auth/logout"),
        ("GET", "/api/auth/link"),
    }
)
"""Answered to anyone who passes the Host and Origin checks (they say who you are, or
sign you in or out)."""
AGENT_ROUTES = re.compile(r"^(/ws/agent|/api/robots/[^/]+/policy/(onnx|contract))$")
"""Robot agents' routes: they check the robot's token themselves (app.robots.registry)."""
VIEWER_WEBSOCKETS = re.compile(r"^/ws/robots/[^/]+/live$")
"""WebSockets that only read (a robot's live feed): viewer, not operator."""
ANY_ROLE_ROUTES = frozenset({("POST", "/api/auth/password")})
"""Changes anyone signed in makes to their own account."""
GUARDED_PREFIXES = ("/api/", "/ws/")
"""Paths that need a principal; the rest (the UI's files, the API docs) hold no data."""

SIGN_IN_HINT = {
    True: "sign in: open the link `dolly up` printed, or make one with `dolly login-link`",
    False: "sign in, or send an API token (Authorization: Bearer ...)",
}


class RefusedError(Exception):
    def __init__(self, status: int, detail: str) -> None:
        super().__init__(detail)
        self.status = status
        self.detail = detail


def host_name(host_header: str) -> str:
    """`127.0.0.1:8000` → `127.0.0.1`, `[::1]:8000` → `::1`, lower case."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rpartition(":")[0] if host.count(":") == 1 else host


def _headers(scope: Scope) -> dict[str, str]:
    # A repeated header keeps its first value: Host, Origin and Cookie are sent once by
    # browsers, and a request that repeats them gains nothing.
    headers: dict[str, str] = {}
    for raw_name, raw_value in scope.get("headers", []):
        headers.setdefault(raw_name.decode("latin-1").lower(), raw_value.decode("latin-1"))
    return headers


def _cookie(headers: dict[str, str], name: str) -> str | None:
    if "cookie" not in headers:
        return None
    jar: SimpleCookie = SimpleCookie()
    try:
        jar.load(headers["cookie"])
    except Exception:  # a malformed Cookie header: as if there were none
        return None
    morsel = jar.get(name)
    return morsel.value if morsel is not None else None


class RequestGuard:
    def __init__(self, app: ASGIApp, settings: Settings, accounts: Callable[[Scope], AccountStore]) -> None:
        self.app = app
        self.settings = settings
        self.accounts = accounts
        self.hosts = settings.host_allow_list
        self.origins = settings.origin_allow_list
        self.local_mode = settings.local_mode

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        try:
            principal = await self.check(scope)
        except RefusedError as refused:
            await self._refuse(scope, receive, send, refused)
            return
        scope.setdefault("state", {})["principal"] = principal
        await self.app(scope, receive, send)

    async def check(self, scope: Scope) -> Principal | None:
        headers = _headers(scope)
        path: str = scope["path"]
        method = "WEBSOCKET" if scope["type"] == "websocket" else scope["method"]
        self._check_host(headers)
        self._check_origin(scope, headers, method, path)
        if not path.startswith(GUARDED_PREFIXES) or AGENT_ROUTES.match(path):
            return None
        principal = await self._who(scope, headers)
        if (method, path) in PUBLIC_ROUTES:
            return principal
        if principal is None:
            raise RefusedError(401, SIGN_IN_HINT[self.local_mode])
        needed = self._floor(method, path)
        if not principal.allows(needed):
            raise RefusedError(403, f"this needs the {needed.value} role; {principal.name} is {principal.role.value}")
        return principal

    def _check_host(self, headers: dict[str, str]) -> None:
        if "*" in self.hosts:
            return
        name = host_name(headers.get("host", ""))
        if name not in self.hosts:
            raise RefusedError(
                403, f"the host {name!r} is not one this studio serves under (add it to DOLLY_ALLOWED_HOSTS)"
            )

    def _check_origin(self, scope: Scope, headers: dict[str, str], method: str, path: str) -> None:
        origin = headers.get("origin")
        fetch_site = headers.get("sec-fetch-site", "")
        changes = method not in SAFE_METHODS  # WEBSOCKET included: it drives the robot
        if origin is not None and changes and not self._origin_allowed(scope, headers, origin):
            raise RefusedError(403, f"requests from {origin!r} may not change anything here (DOLLY_ALLOWED_ORIGINS)")
        cross_site = fetch_site == "cross-site" and not (origin and origin.rstrip("/").lower() in self.origins)
        if cross_site and (changes or path.startswith("/api/")) and (method, path) != ("GET", "/api/auth/link"):
            raise RefusedError(403, "cross-site requests are refused")

    def _origin_allowed(self, scope: Scope, headers: dict[str, str], origin: str) -> bool:
        origin = origin.rstrip("/").lower()
        if origin in self.origins:
            return True
        scheme = {"ws": "http", "wss": "https"}.get(scope.get("scheme", "http"), scope.get("scheme", "http"))
        return origin == f"{scheme}://{headers.get('host', '').lower()}"

    async def _who(self, scope: Scope, headers: dict[str, str]) -> Principal | None:
        accounts = self.accounts(scope)
        authorization = headers.get("authorization")
        if authorization is not None:
            token = bearer_token(authorization)
            principal = await anyio.to_thread.run_sync(accounts.principal_for_token, token) if token else None
            if principal is None:
                raise RefusedError(401, "a missing, wrong, expired or revoked API token")
            return principal
        cookie = _cookie(headers, SESSION_COOKIE)
        if cookie:
            principal = await anyio.to_thread.run_sync(accounts.principal_for_session, cookie, self.local_mode)
            if principal is not None:
                return principal
        from_a_browser = "origin" in headers or "sec-fetch-site" in headers or "sec-fetch-mode" in headers
        if self.local_mode and not from_a_browser:
            return Principal(name=LOCAL_USER, role=Role.admin, via="local")
        return None

    @staticmethod
    def _floor(method: str, path: str) -> Role:
        if (method, path) in ANY_ROLE_ROUTES:
            return Role.viewer
        if method == "WEBSOCKET":
            return Role.viewer if VIEWER_WEBSOCKETS.match(path) else Role.operator
        return Role.viewer if method in SAFE_METHODS else Role.operator

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, refused: RefusedError) -> None:
        client = scope.get("client")
        log.warning(
            "refused %s %s from %s: %s", scope.get("method", "WEBSOCKET"), scope["path"], client, refused.detail
        )
        if scope["type"] == "websocket":
            await receive()  # the handshake's websocket.connect
            await send({"type": "websocket.close", "code": 1008, "reason": refused.detail[:120]})
            return
        body = json.dumps({"detail": refused.detail}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        if refused.status == 401:
            headers.append((b"www-authenticate", b"Bearer"))
        await send({"type": "http.response.start", "status": refused.status, "headers": headers})
        await send({"type": "http.response.body", "body": body})
