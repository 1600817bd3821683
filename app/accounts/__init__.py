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

from app.accounts.passwords import MAX_LENGTH as PASSWORD_MAX_LENGTH
from app.accounts.principal import Principal, Role, Via
from app.accounts.sign_in_limits import Backoff, SignInAttempt, SignInLimiter, SignInLimits, SignInThrottledError
from app.accounts.store import (
    LOCAL_USER,
    PASSWORD_MIN_LENGTH,
    SESSION_DAYS,
    SIGN_IN_LINK_MINUTES,
    TOKEN_DEFAULT_DAYS,
    TOKEN_MAX_DAYS,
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
