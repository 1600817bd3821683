"""The tables of accounts: users, their browser sessions, API tokens and sign-in links.

Nothing secret is stored as it is: a password as its argon2 hash, a session, token or
sign-in code as its sha256 (each is 256 random bits, so a fast hash is enough; only a
password, chosen by a person, needs a slow one).
"""

from __future__ import annotations

from datetime import datetime

from sqlmodel import Field, SQLModel

from app.models import utc_now

NAME_MAX_LENGTH = 64


class User(SQLModel, table=True):
    __tablename__ = "users"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=NAME_MAX_LENGTH, unique=True, index=True)
    password_hash: str = Field(max_length=255)
    role: str = Field(max_length=16)
    disabled: bool = False
    """A disabled user cannot sign in, and their sessions stop working."""
    created_at: datetime = Field(default_factory=utc_now)


class UserSession(SQLModel, table=True):
    """A signed-in browser (the `dolly_session` cookie). `user_id` is None for the local
    user of the loopback single-user mode."""

    __tablename__ = "user_sessions"

    id: int | None = Field(default=None, primary_key=True)
    token_hash: str = Field(max_length=64, unique=True, index=True)
    user_id: int | None = Field(default=None, foreign_key="users.id", index=True, ondelete="CASCADE")
    created_at: datetime = Field(default_factory=utc_now)
    expires_at: datetime


class ApiToken(SQLModel, table=True):
    """A token for scripts and CI (`Authorization: Bearer dolly_...`), shown once."""

    __tablename__ = "api_tokens"

    id: int | None = Field(default=None, primary_key=True)
    name: str = Field(max_length=NAME_MAX_LENGTH)
    role: str = Field(max_length=16)
    token_hash: str = Field(max_length=64, unique=True, index=True)
    prefix: str = Field(max_length=16)
    """The token's first characters, to tell tokens apart in a list."""
    created_by: str = Field(default="", max_length=NAME_MAX_LENGTH)
    created_at: datetime = Field(default_factory=utc_now)
    expires_at: datetime | None = None
    revoked_at: datetime | None = None
    last_used_at: datetime | None = None


class SignInLink(SQLModel, table=True):
    """A one-time link that signs a browser in (`dolly up` prints one, `dolly login-link`
    makes one): usable once, within minutes."""

    __tablename__ = "sign_in_links"

    id: int | None = Field(default=None, primary_key=True)
    code_hash: str = Field(max_length=64, unique=True, index=True)
    user_id: int | None = Field(default=None, foreign_key="users.id", ondelete="CASCADE")
    created_at: datetime = Field(default_factory=utc_now)
    expires_at: datetime
