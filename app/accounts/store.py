"""Accounts: users and their passwords, browser sessions, API tokens, one-time sign-in links.

`AccountStore` answers "who is this?" for the request guard (`principal_for_session`,
`principal_for_token`) and does the lifecycle the API and the CLI expose. Secrets are
made here with `secrets.token_urlsafe(32)` and leave only once, to their owner; the
tables keep hashes (app.accounts.tables). A session cookie is also signed with the
studio's secret (`app.accounts.signing`): a cookie the studio did not issue is refused
before the database is asked.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, update
from sqlalchemy.exc import IntegrityError
from sqlmodel import col, select

import app.accounts.passwords as passwords
from app.accounts.lifetimes import SESSION_DAYS, SIGN_IN_LINK_MINUTES, TOKEN_MAX_DAYS
from app.accounts.principal import Principal, Role, Via
from app.accounts.sign_in_limits import SignInLimiter
from app.accounts.signing import sign, unsign
from app.accounts.tables import NAME_MAX_LENGTH, ApiToken, SignInLink, User, UserSession
from app.core.db import Database
from app.library.errors import ConflictError, NotFoundError
from app.models import utc_now

SECRET_BYTES = 32
TOKEN_PREFIX = "dolly_"
"""API tokens start with this, so that a leaked one is easy to recognise (and to scan for)."""
LAST_USED_RESOLUTION = timedelta(minutes=1)
"""A token's `last_used_at` is written at most this often (not on every request)."""
LOCAL_USER = "local"
"""The name of the local user of the loopback single-user mode."""
PASSWORD_MIN_LENGTH = 8


class AccountError(ValueError):
    """A request the account rules refuse (a short password, an unknown role): 422."""


class SignInError(Exception):
    """Wrong name or password, or a disabled user: 401 (the message says no more)."""


def _hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def _aware(moment: datetime | None) -> datetime | None:
    """SQLite gives back naive datetimes: they are UTC."""
    if moment is not None and moment.tzinfo is None:
        return moment.replace(tzinfo=UTC)
    return moment


def token_active(token: ApiToken, now: datetime) -> bool:
    """Neither revoked nor expired."""
    expires_at = _aware(token.expires_at)
    return token.revoked_at is None and (expires_at is None or expires_at > now)


def check_name(name: str) -> str:
    name = name.strip()
    if not name or len(name) > NAME_MAX_LENGTH or not name.isprintable():
        raise AccountError(f"a name is 1 to {NAME_MAX_LENGTH} printable characters, got {name!r}")
    return name


def check_password(password: str) -> str:
    if len(password) < PASSWORD_MIN_LENGTH:
        raise AccountError(f"a password needs at least {PASSWORD_MIN_LENGTH} characters")
    if len(password) > passwords.MAX_LENGTH:
        raise AccountError(f"a password has at most {passwords.MAX_LENGTH} characters")
    return password


@dataclass(frozen=True)
class NewToken:
    token: ApiToken
    secret: str
    """The token itself: shown this once."""


class AccountStore:
    def __init__(self, db: Database, secret_key: str, sign_in_limits: SignInLimiter | None = None) -> None:
        self.db = db
        self.secret_key = secret_key
        self.sign_in_limits = sign_in_limits or SignInLimiter()
        """Failed password checks per name and client address (app.accounts.sign_in_limits):
        `sign_in` and `change_password` go through it; `verify` alone does not."""

    # -- users -----------------------------------------------------------------------------
    def create_user(self, name: str, password: str, role: Role | str) -> User:
        user = User(
            name=check_name(name), password_hash=passwords.hash_password(check_password(password)), role=Role(role)
        )
        with self.db.session() as session:
            session.add(user)
            try:
                session.commit()
            except IntegrityError:
                raise ConflictError(f"a user named {user.name!r} exists already") from None
            session.refresh(user)
            return user

    def users(self) -> list[User]:
        with self.db.session() as session:
            return list(session.exec(select(User).order_by(col(User.name))).all())

    def get_user(self, user_id: int) -> User:
        with self.db.session() as session:
            user = session.get(User, user_id)
            if user is None:
                raise NotFoundError(f"no user {user_id}")
            return user

    def user_named(self, name: str) -> User:
        with self.db.session() as session:
            user = session.exec(select(User).where(User.name == name.strip())).first()
            if user is None:
                raise NotFoundError(f"no user named {name!r}")
            return user

    def update_user(
        self, user_id: int, role: Role | None = None, password: str | None = None, disabled: bool | None = None
    ) -> User:
        """Change a user; a new password or disabling signs them out everywhere."""
        with self.db.session() as session:
            user = session.get(User, user_id)
            if user is None:
                raise NotFoundError(f"no user {user_id}")
            losing_admin = (role is not None and role != Role.admin) or disabled
            if user.role == Role.admin and losing_admin and self._other_admins(user_id) == 0:
                raise ConflictError("the last admin cannot lose the admin role: make another admin first")
            if role is not None:
                user.role = role.value
            if password is not None:
                user.password_hash = passwords.hash_password(check_password(password))
            if disabled is not None:
                user.disabled = disabled
            session.add(user)
            if password is not None or disabled:
                session.execute(delete(UserSession).where(col(UserSession.user_id) == user_id))
            session.commit()
            session.refresh(user)
            return user

    def delete_user(self, user_id: int) -> None:
        with self.db.session() as session:
            user = session.get(User, user_id)
            if user is None:
                raise NotFoundError(f"no user {user_id}")
            if user.role == Role.admin and self._other_admins(user_id) == 0:
                raise ConflictError("the last admin cannot be deleted: make another admin first")
            # Explicitly, not only by the foreign keys' cascade: SQLite enforces those only
            # with its foreign_keys pragma on.
            session.execute(delete(UserSession).where(col(UserSession.user_id) == user_id))
            session.execute(delete(SignInLink).where(col(SignInLink.user_id) == user_id))
            session.delete(user)
            session.commit()

    def _other_admins(self, user_id: int) -> int:
        with self.db.session() as session:
            query = select(User).where(User.role == Role.admin.value, col(User.id) != user_id, ~col(User.disabled))
            return len(session.exec(query).all())

    def has_users(self) -> bool:
        with self.db.session() as session:
            return session.exec(select(User.id).limit(1)).first() is not None

    def ensure_first_admin(self) -> tuple[str, str] | None:
        """With no users at all, create `admin` with a random password and return (name,
        password) for the caller to print, once; None when there are users already."""
        if self.has_users():
            return None
        password = secrets.token_urlsafe(12)
        try:
            self.create_user("admin", password, Role.admin)
        except ConflictError:  # another process made it first
            return None
        return "admin", password

    # -- sign in, sessions ------------------------------------------------------------------
    def verify(self, name: str, password: str) -> User:
        """The user whose right password this is; SignInError otherwise (or if disabled)."""
        with self.db.session() as session:
            user = session.exec(select(User).where(User.name == name.strip())).first()
        if user is None:
            passwords.verify_password(passwords.dummy_hash(), password)  # as long as a real check
            raise SignInError("wrong name or password")
        if not passwords.verify_password(user.password_hash, password) or user.disabled:
            raise SignInError("wrong name or password")
        return user

    def verify_limited(self, name: str, password: str, address: str) -> User:
        """`verify`, from a client `address`, held back after failures: SignInThrottledError
        (before any password is checked) while a delay runs."""
        name = name.strip()
        attempt = self.sign_in_limits.attempt(name, address)
        try:
            user = self.verify(name, password)
        except SignInError:
            raise  # counted: that is what the limiter is for
        except BaseException:
            self.sign_in_limits.take_back(attempt)
            raise
        self.sign_in_limits.succeeded(attempt)
        return user

    def sign_in(self, name: str, password: str, address: str) -> tuple[str, Principal]:
        """A new session cookie value for a user's right password, sent from `address`
        (SignInThrottledError after too many failures)."""
        user = self.verify_limited(name, password, address)
        assert user.id is not None
        return self._new_session(user.id), self._principal_of(user, "session")

    def change_password(self, user_id: int, current: str, new: str, address: str) -> str:
        """Set a user's own password (their current one given, from `address`: as limited
        as signing in, or a stolen session could guess it): every session of theirs ends,
        and a new one is returned for the browser that asked."""
        user = self.get_user(user_id)
        self.verify_limited(user.name, current, address)
        self.update_user(user_id, password=new)
        return self._new_session(user_id)

    def _new_session(self, user_id: int | None) -> str:
        token = secrets.token_urlsafe(SECRET_BYTES)
        with self.db.session() as session:
            session.add(
                UserSession(
                    token_hash=_hash(token), user_id=user_id, expires_at=utc_now() + timedelta(days=SESSION_DAYS)
                )
            )
            session.commit()
        return sign(self.secret_key, token)

    def principal_for_session(self, cookie: str, local_mode: bool) -> Principal | None:
        """Who a session cookie signs in, or None (forged, expired, signed out, a local
        session outside the local mode, a disabled user)."""
        token = unsign(self.secret_key, cookie)
        if token is None:
            return None
        with self.db.session() as session:
            row = session.exec(select(UserSession).where(UserSession.token_hash == _hash(token))).first()
            if row is None or (_aware(row.expires_at) or utc_now()) <= utc_now():
                return None
            if row.user_id is None:
                if not local_mode:
                    return None
                return Principal(name=LOCAL_USER, role=Role.admin, via="session", session_id=row.id)
            user = session.get(User, row.user_id)
            if user is None or user.disabled:
                return None
            return self._principal_of(user, "session", session_id=row.id)

    def sign_out(self, cookie: str) -> None:
        token = unsign(self.secret_key, cookie)
        if token is not None:
            with self.db.session() as session:
                session.execute(delete(UserSession).where(col(UserSession.token_hash) == _hash(token)))
                session.commit()

    @staticmethod
    def _principal_of(user: User, via: Via, session_id: int | None = None) -> Principal:
        return Principal(name=user.name, role=Role(user.role), via=via, user_id=user.id, session_id=session_id)

    # -- one-time sign-in links ---------------------------------------------------------------
    def create_sign_in_code(self, user_name: str | None = None) -> str:
        """A code for `/api/auth/link?code=...`, usable once within SIGN_IN_LINK_MINUTES:
        for the local user (None) or for a user by name."""
        user_id = None
        if user_name is not None:
            user_id = self.user_named(user_name).id
        code = secrets.token_urlsafe(SECRET_BYTES)
        expires_at = utc_now() + timedelta(minutes=SIGN_IN_LINK_MINUTES)
        with self.db.session() as session:
            session.add(SignInLink(code_hash=_hash(code), user_id=user_id, expires_at=expires_at))
            session.commit()
        return code

    def redeem_sign_in_code(self, code: str, local_mode: bool) -> tuple[str, Principal] | None:
        """A session for a valid code, which is used up; None for a wrong, used or expired
        code (or a local one outside the local mode)."""
        with self.db.session() as session:
            row = session.exec(select(SignInLink).where(SignInLink.code_hash == _hash(code))).first()
            if row is None:
                return None
            # Deleted first, in its own statement: of two browsers racing with one code, one wins.
            used = session.execute(delete(SignInLink).where(col(SignInLink.id) == row.id))
            session.commit()
            if used.rowcount != 1 or (_aware(row.expires_at) or utc_now()) <= utc_now():  # type: ignore[attr-defined]
                return None
            user_id = row.user_id
        if user_id is None and not local_mode:
            return None
        cookie = self._new_session(user_id)
        principal = self.principal_for_session(cookie, local_mode)
        return (cookie, principal) if principal is not None else None

    # -- API tokens -------------------------------------------------------------------------
    def create_token(self, name: str, role: Role | str, expires_in_days: float | None, created_by: str) -> NewToken:
        if expires_in_days is not None and not 0 < expires_in_days <= TOKEN_MAX_DAYS:
            raise AccountError(f"a token expires in 1 to {TOKEN_MAX_DAYS} days")
        secret = TOKEN_PREFIX + secrets.token_urlsafe(SECRET_BYTES)
        expires_at = None if expires_in_days is None else utc_now() + timedelta(days=expires_in_days)
        token = ApiToken(
            name=check_name(name),
            role=Role(role).value,
            token_hash=_hash(secret),
            prefix=secret[: len(TOKEN_PREFIX) + 6],
            created_by=created_by[:NAME_MAX_LENGTH],
            expires_at=expires_at,
        )
        with self.db.session() as session:
            session.add(token)
            session.commit()
            session.refresh(token)
        return NewToken(token=token, secret=secret)

    def tokens(self) -> list[ApiToken]:
        with self.db.session() as session:
            return list(session.exec(select(ApiToken).order_by(col(ApiToken.id))).all())

    def revoke_token(self, token_id: int) -> ApiToken:
        with self.db.session() as session:
            token = session.get(ApiToken, token_id)
            if token is None:
                raise NotFoundError(f"no API token {token_id}")
            if token.revoked_at is None:
                token.revoked_at = utc_now()
                session.add(token)
                session.commit()
                session.refresh(token)
            return token

    def principal_for_token(self, secret: str) -> Principal | None:
        """Who an API token acts as, or None (unknown, revoked, expired)."""
        if not secret.startswith(TOKEN_PREFIX):
            return None
        now = utc_now()
        with self.db.session() as session:
            token = session.exec(select(ApiToken).where(ApiToken.token_hash == _hash(secret))).first()
            if token is None or not token_active(token, now):
                return None
            last_used = _aware(token.last_used_at)
            if last_used is None or now - last_used >= LAST_USED_RESOLUTION:
                session.execute(update(ApiToken).where(col(ApiToken.id) == token.id).values(last_used_at=now))
                session.commit()
            return Principal(name=f"token:{token.name}", role=Role(token.role), via="token", token_id=token.id)

    # -- still valid? -------------------------------------------------------------------------
    def current(self, principal: Principal) -> Principal | None:
        """The principal as it stands now (its role may have changed), or None once its
        session ended, its token was revoked or expired, or its user was disabled: what an
        open WebSocket checks from time to time (app.security.live_credentials)."""
        if principal.via == "local":
            return principal
        now = utc_now()
        with self.db.session() as session:
            if principal.via == "token":
                token = session.get(ApiToken, principal.token_id)
                if token is None or not token_active(token, now):
                    return None
                return Principal(name=principal.name, role=Role(token.role), via="token", token_id=token.id)
            row = session.get(UserSession, principal.session_id)
            if row is None or (_aware(row.expires_at) or now) <= now:
                return None
            if row.user_id is None:
                return principal
            user = session.get(User, row.user_id)
            if user is None or user.disabled:
                return None
            return self._principal_of(user, "session", session_id=row.id)
