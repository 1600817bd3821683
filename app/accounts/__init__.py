"""Accounts, the studio's stored data about who may ask it for what: users and their
passwords (`passwords`: argon2id), browser sessions (signed with the studio's secret,
`signing`), API tokens and one-time sign-in codes, in their tables (`tables`); the roles
and the principal a request acts as (`principal`); the brake on guessing passwords
(`sign_in_limits`); and `AccountStore` (`store`), which keeps them and answers "who is
this?". Imports `app.core`, `app.models` and the library's errors only: the server's
request guard, live credentials and access commands (`app.security`) stand on it.

Import from here: `from app.accounts import AccountStore`; this module's `__all__` is the
public set.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from app.accounts.lifetimes import SESSION_DAYS, SIGN_IN_LINK_MINUTES, TOKEN_DEFAULT_DAYS, TOKEN_MAX_DAYS
    from app.accounts.passwords import MAX_LENGTH as PASSWORD_MAX_LENGTH
    from app.accounts.principal import Principal, Role, Via
    from app.accounts.sign_in_limits import Backoff, SignInAttempt, SignInLimiter, SignInLimits, SignInThrottledError
    from app.accounts.store import (
        LOCAL_USER,
        PASSWORD_MIN_LENGTH,
        TOKEN_PREFIX,
        AccountError,
        AccountStore,
        NewToken,
        SignInError,
        check_name,
        check_password,
        token_active,
    )
    from app.accounts.tables import NAME_MAX_LENGTH, ApiToken, SignInLink, User, UserSession

_EXPORTS: dict[str, tuple[str, str]] = {
    "LOCAL_USER": ("app.accounts.store", "LOCAL_USER"),
    "NAME_MAX_LENGTH": ("app.accounts.tables", "NAME_MAX_LENGTH"),
    "PASSWORD_MAX_LENGTH": ("app.accounts.passwords", "MAX_LENGTH"),
    "PASSWORD_MIN_LENGTH": ("app.accounts.store", "PASSWORD_MIN_LENGTH"),
    "SESSION_DAYS": ("app.accounts.lifetimes", "SESSION_DAYS"),
    "SIGN_IN_LINK_MINUTES": ("app.accounts.lifetimes", "SIGN_IN_LINK_MINUTES"),
    "TOKEN_DEFAULT_DAYS": ("app.accounts.lifetimes", "TOKEN_DEFAULT_DAYS"),
    "TOKEN_MAX_DAYS": ("app.accounts.lifetimes", "TOKEN_MAX_DAYS"),
    "TOKEN_PREFIX": ("app.accounts.store", "TOKEN_PREFIX"),
    "AccountError": ("app.accounts.store", "AccountError"),
    "AccountStore": ("app.accounts.store", "AccountStore"),
    "ApiToken": ("app.accounts.tables", "ApiToken"),
    "Backoff": ("app.accounts.sign_in_limits", "Backoff"),
    "NewToken": ("app.accounts.store", "NewToken"),
    "Principal": ("app.accounts.principal", "Principal"),
    "Role": ("app.accounts.principal", "Role"),
    "SignInAttempt": ("app.accounts.sign_in_limits", "SignInAttempt"),
    "SignInError": ("app.accounts.store", "SignInError"),
    "SignInLimiter": ("app.accounts.sign_in_limits", "SignInLimiter"),
    "SignInLimits": ("app.accounts.sign_in_limits", "SignInLimits"),
    "SignInLink": ("app.accounts.tables", "SignInLink"),
    "SignInThrottledError": ("app.accounts.sign_in_limits", "SignInThrottledError"),
    "User": ("app.accounts.tables", "User"),
    "UserSession": ("app.accounts.tables", "UserSession"),
    "Via": ("app.accounts.principal", "Via"),
    "check_name": ("app.accounts.store", "check_name"),
    "check_password": ("app.accounts.store", "check_password"),
    "token_active": ("app.accounts.store", "token_active"),
}
"""Each public name: (its module, its name there). Loaded on first use (PEP 562), so that
`dolly --help` and commands that only need `Role` do not import sqlmodel and argon2."""

__all__ = [
    "LOCAL_USER",
    "NAME_MAX_LENGTH",
    "PASSWORD_MAX_LENGTH",
    "PASSWORD_MIN_LENGTH",
    "SESSION_DAYS",
    "SIGN_IN_LINK_MINUTES",
    "TOKEN_DEFAULT_DAYS",
    "TOKEN_MAX_DAYS",
    "TOKEN_PREFIX",
    "AccountError",
    "AccountStore",
    "ApiToken",
    "Backoff",
    "NewToken",
    "Principal",
    "Role",
    "SignInAttempt",
    "SignInError",
    "SignInLimiter",
    "SignInLimits",
    "SignInLink",
    "SignInThrottledError",
    "User",
    "UserSession",
    "Via",
    "check_name",
    "check_password",
    "token_active",
]


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value  # the next use is a plain lookup
    return value
