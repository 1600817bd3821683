"""/api/auth: who am I, sign in with a password or a one-time link, sign out.

Failed password checks slow the next ones down, per name and per client address (429 with
Retry-After; app.accounts.sign_in_limits). The address is the connection's, or the one a
proxy in FORWARDED_ALLOW_IPS forwarded (uvicorn's rule; docs/deploy.md, "Security").

A signed-in browser holds the `dolly_session` cookie: HttpOnly (no script reads it),
SameSite=Strict (no other site's page sends it), signed with the studio's secret, and
Secure when DOLLY_SECURE_COOKIES is set or the request came over HTTPS. The request
guard (app.security.guard) reads it on every request.
"""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from fastapi.responses import RedirectResponse
from pydantic import BaseModel, Field

from app.accounts import (
    NAME_MAX_LENGTH,
    PASSWORD_MAX_LENGTH,
    SESSION_DAYS,
    AccountError,
    Principal,
    Role,
    SignInError,
    SignInThrottledError,
)
from app.api.deps import PrincipalDep, StudioDep
from app.models import RequestModel
from app.security.guard import SESSION_COOKIE

router = APIRouter(prefix="/auth", tags=["auth"])


class Me(BaseModel):
    mode: Literal["local", "accounts"]
    """`local`: the loopback single-user mode; `accounts`: sign-in required."""
    signed_in: bool
    name: str | None
    role: Role | None
    via: Literal["session", "token", "local"] | None
    """How this request proved who it is: a session cookie, an API token, or (single-user
    mode, not a browser) being on this machine."""


class SignIn(RequestModel):
    name: str = Field(min_length=1, max_length=NAME_MAX_LENGTH)
    password: str = Field(min_length=1, max_length=PASSWORD_MAX_LENGTH)


class PasswordChange(RequestModel):
    current_password: str = Field(min_length=1, max_length=PASSWORD_MAX_LENGTH)
    new_password: str = Field(min_length=1, max_length=PASSWORD_MAX_LENGTH)


def _me(request: Request, principal: Principal | None) -> Me:
    mode: Literal["local", "accounts"] = "local" if request.app.state.studio.settings.local_mode else "accounts"
    if principal is None:
        return Me(mode=mode, signed_in=False, name=None, role=None, via=None)
    return Me(mode=mode, signed_in=True, name=principal.name, role=principal.role, via=principal.via)


def _principal(request: Request) -> Principal | None:
    principal = request.scope.get("state", {}).get("principal")
    return principal if isinstance(principal, Principal) else None


def _client_address(request: Request) -> str:
    # No client only under an ASGI server that does not say (not uvicorn): one shared count.
    return request.client.host if request.client is not None else "unknown"


def _too_many(throttled: SignInThrottledError) -> HTTPException:
    return HTTPException(
        status.HTTP_429_TOO_MANY_REQUESTS, throttled.detail, headers={"Retry-After": str(throttled.retry_after_s)}
    )


THROTTLED_RESPONSE: dict[str, Any] = {
    "description": "too many failed password checks from this address or for this name: wait the "
    "Retry-After header's seconds (no password is checked meanwhile)",
    "headers": {"Retry-After": {"description": "seconds to wait", "schema": {"type": "integer"}}},
}


def _set_session_cookie(request: Request, response: Response, cookie: str) -> None:
    settings = request.app.state.studio.settings
    response.set_cookie(
        SESSION_COOKIE,
        cookie,
        max_age=int(SESSION_DAYS * 24 * 3600),
        path="/",
        httponly=True,
        samesite="strict",
        secure=settings.secure_cookies or request.url.scheme == "https",
    )


@router.get("/me", response_model=Me)
def me(request: Request) -> Me:
    """Who this request acts as (`signed_in` false when nobody), and the studio's mode."""
    return _me(request, _principal(request))


@router.post(
    "/login",
    response_model=Me,
    responses={401: {"description": "wrong name or password"}, 429: THROTTLED_RESPONSE},
)
async def login(studio: StudioDep, request: Request, response: Response, body: SignIn) -> Me:
    """Sign in with a name and password: sets the session cookie."""
    try:
        cookie, principal = await asyncio.to_thread(
            studio.accounts.sign_in, body.name, body.password, _client_address(request)
        )
    except SignInError as error:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, str(error)) from None
    except SignInThrottledError as throttled:
        raise _too_many(throttled) from None
    _set_session_cookie(request, response, cookie)
    return _me(request, principal)


@router.post("/logout", status_code=status.HTTP_204_NO_CONTENT)
async def logout(studio: StudioDep, request: Request) -> Response:
    """Sign this browser out: its session ends (on the server too) and the cookie goes."""
    cookie = request.cookies.get(SESSION_COOKIE)
    if cookie:
        await asyncio.to_thread(studio.accounts.sign_out, cookie)
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    response.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict")
    return response


@router.get("/link", response_class=RedirectResponse, status_code=status.HTTP_303_SEE_OTHER)
async def sign_in_with_link(
    studio: StudioDep, request: Request, code: Annotated[str, Query(min_length=1, max_length=256)]
) -> Response:
    """A one-time sign-in link (`dolly up` prints one; `dolly login-link` makes one): signs
    the browser in and goes to the studio. A used, expired or wrong code goes to the
    sign-in page, which says so."""
    redeemed = await asyncio.to_thread(studio.accounts.redeem_sign_in_code, code, studio.settings.local_mode)
    if redeemed is None:
        return RedirectResponse("/#/signin?link=invalid", status_code=status.HTTP_303_SEE_OTHER)
    response = RedirectResponse("/", status_code=status.HTTP_303_SEE_OTHER)
    _set_session_cookie(request, response, redeemed[0])
    return response


@router.post(
    "/password",
    status_code=status.HTTP_204_NO_CONTENT,
    responses={
        401: {"description": "wrong password"},
        409: {"description": "this principal has no password (an API token, the local user)"},
        429: THROTTLED_RESPONSE,
    },
)
async def change_password(
    studio: StudioDep, principal: PrincipalDep, request: Request, body: PasswordChange
) -> Response:
    """Change the signed-in user's own password: their other sessions end, this one goes on."""
    if principal.user_id is None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"{principal.name} has no password to change")
    try:
        cookie = await asyncio.to_thread(
            studio.accounts.change_password,
            principal.user_id,
            body.current_password,
            body.new_password,
            _client_address(request),
        )
    except SignInError:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "the current password is wrong") from None
    except SignInThrottledError as throttled:
        raise _too_many(throttled) from None
    except AccountError as error:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error)) from None
    response = Response(status_code=status.HTTP_204_NO_CONTENT)
    _set_session_cookie(request, response, cookie)
    return response
