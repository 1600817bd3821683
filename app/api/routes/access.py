"""/api/tokens and /api/users: API tokens for scripts and CI, and the studio's users (admins only).

A token is shown once, when it is made (`dolly_...`); the studio keeps its sha256. It
acts with its role until it expires or is revoked. `dolly tokens` and `dolly users` do
the same from a shell on the studio's machine.
"""

from __future__ import annotations

import asyncio
from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Response, status
from pydantic import BaseModel, Field, StringConstraints

from app.accounts import (
    NAME_MAX_LENGTH,
    PASSWORD_MAX_LENGTH,
    PASSWORD_MIN_LENGTH,
    TOKEN_DEFAULT_DAYS,
    TOKEN_MAX_DAYS,
    AccountError,
    ApiToken,
    Role,
    User,
    token_active,
)
from app.api.deps import AdminOnly, PrincipalDep, StudioDep
from app.api.error_responses import conflict
from app.models import RequestModel, TextInJson, utc_now

router = APIRouter(tags=["access"], dependencies=[AdminOnly])

RowId = Annotated[int, Path(ge=1, le=2**31 - 1)]
Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=NAME_MAX_LENGTH)]
"""1 to 64 characters once stripped (and printable: `app.accounts.check_name` says so)."""
Password = Annotated[str, Field(min_length=PASSWORD_MIN_LENGTH, max_length=PASSWORD_MAX_LENGTH)]


class TokenCreate(RequestModel):
    name: Name
    """What the token is for (`ci`, `nightly-export`)."""
    role: Annotated[Role, TextInJson] = Role.operator
    expires_in_days: float = Field(default=TOKEN_DEFAULT_DAYS, gt=0, le=TOKEN_MAX_DAYS, allow_inf_nan=False)


class TokenPublic(BaseModel):
    id: int
    name: str
    role: Role
    prefix: str
    """The token's first characters, to recognise it."""
    created_by: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None
    last_used_at: datetime | None
    active: bool
    """Neither revoked nor expired."""


class TokenCreated(TokenPublic):
    token: str
    """The token itself: shown this once. Send it as `Authorization: Bearer <token>`."""


class TokenList(BaseModel):
    items: list[TokenPublic]
    total: int


class UserCreate(RequestModel):
    name: Name
    password: Password
    role: Annotated[Role, TextInJson] = Role.viewer


class UserUpdate(RequestModel):
    """Only what is given changes; a new password or disabling signs the user out everywhere."""

    # Unset: unchanged. The default is never validated, but an explicit null is (and refused).
    role: Annotated[Role, TextInJson] = Field(default=None)  # type: ignore[assignment]
    password: Password = Field(default=None)  # type: ignore[assignment]
    disabled: bool = Field(default=None)  # type: ignore[assignment]


class UserPublic(BaseModel):
    id: int
    name: str
    role: Role
    disabled: bool
    created_at: datetime


class UserList(BaseModel):
    items: list[UserPublic]
    total: int


def _token_public(token: ApiToken) -> TokenPublic:
    assert token.id is not None
    return TokenPublic(**token.model_dump(exclude={"token_hash"}), active=token_active(token, utc_now()))


def _user_public(user: User) -> UserPublic:
    assert user.id is not None
    return UserPublic(
        id=user.id, name=user.name, role=Role(user.role), disabled=user.disabled, created_at=user.created_at
    )


def _unprocessable(error: AccountError) -> HTTPException:
    return HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(error))


# -- tokens --------------------------------------------------------------------------------


@router.get("/tokens", response_model=TokenList)
async def list_tokens(studio: StudioDep) -> TokenList:
    tokens = await asyncio.to_thread(studio.accounts.tokens)
    return TokenList(items=[_token_public(token) for token in tokens], total=len(tokens))


@router.post("/tokens", response_model=TokenCreated, status_code=status.HTTP_201_CREATED)
async def create_token(studio: StudioDep, principal: PrincipalDep, body: TokenCreate) -> TokenCreated:
    """A new API token, shown this once."""
    try:
        made = await asyncio.to_thread(
            studio.accounts.create_token, body.name, body.role, body.expires_in_days, principal.name
        )
    except AccountError as error:
        raise _unprocessable(error) from None
    return TokenCreated(**_token_public(made.token).model_dump(), token=made.secret)


@router.delete("/tokens/{token_id}", response_model=TokenPublic)
async def revoke_token(studio: StudioDep, token_id: RowId) -> TokenPublic:
    """Revoke a token: refused from the next request on."""
    return _token_public(await asyncio.to_thread(studio.accounts.revoke_token, token_id))


# -- users ---------------------------------------------------------------------------------


@router.get("/users", response_model=UserList)
async def list_users(studio: StudioDep) -> UserList:
    users = await asyncio.to_thread(studio.accounts.users)
    return UserList(items=[_user_public(user) for user in users], total=len(users))


@router.post(
    "/users",
    response_model=UserPublic,
    status_code=status.HTTP_201_CREATED,
    responses=conflict("a user of that name exists already."),
)
async def create_user(studio: StudioDep, body: UserCreate) -> UserPublic:
    try:
        user = await asyncio.to_thread(studio.accounts.create_user, body.name, body.password, body.role)
    except AccountError as error:
        raise _unprocessable(error) from None
    return _user_public(user)


@router.patch(
    "/users/{user_id}",
    response_model=UserPublic,
    responses=conflict("the change would leave the studio with no admin (the last admin's role, or disabling them)."),
)
async def update_user(studio: StudioDep, user_id: RowId, body: UserUpdate) -> UserPublic:
    """Change a user's role, password or disabled state (409 for the last admin's role)."""
    given = body.model_fields_set
    try:
        user = await asyncio.to_thread(
            studio.accounts.update_user,
            user_id,
            role=body.role if "role" in given else None,
            password=body.password if "password" in given else None,
            disabled=body.disabled if "disabled" in given else None,
        )
    except AccountError as error:
        raise _unprocessable(error) from None
    return _user_public(user)


@router.delete(
    "/users/{user_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    responses=conflict("the user is the last admin."),
)
async def delete_user(studio: StudioDep, user_id: RowId) -> Response:
    """Delete a user and their sessions (409 for the last admin)."""
    await asyncio.to_thread(studio.accounts.delete_user, user_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
