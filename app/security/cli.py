"""`dolly users`, `dolly tokens` and `dolly login-link`: accounts from a shell on the studio's machine.

Whoever can run these can read the studio's database anyway, so they need no sign-in;
they are how the first admin is made (`dolly users create NAME --admin`) and how scripts
and CI get their tokens (`dolly tokens create --role operator --name ci`).
"""

from __future__ import annotations

import argparse
import getpass
import sys
from typing import TYPE_CHECKING, Any

from app.accounts import TOKEN_DEFAULT_DAYS, Role
from app.core.config import WILDCARD_BINDS, Settings

if TYPE_CHECKING:  # the store imports the database: loaded when a command runs, not for --help
    from app.accounts import AccountStore


def studio_url(settings: Settings) -> str:
    host = "127.0.0.1" if settings.host in WILDCARD_BINDS else settings.host
    host = f"[{host}]" if ":" in host else host
    return f"http://{host}:{settings.port}"


def sign_in_link(settings: Settings, accounts: AccountStore, user: str | None = None) -> str:
    """A one-time link that signs a browser in: as the local user (single-user mode) or as `user`."""
    return f"{studio_url(settings)}/api/auth/link?code={accounts.create_sign_in_code(user)}"


def sign_in_banner(settings: Settings, accounts: AccountStore) -> list[str]:
    """What `dolly up` and `dolly serve` print about signing in."""
    if settings.local_mode:
        return [
            f"Open this link to sign the browser in (once, within 15 minutes): {sign_in_link(settings, accounts)}",
            "Scripts on this machine need no token (loopback single-user mode); `dolly login-link` makes a new link.",
        ]
    first = accounts.ensure_first_admin()
    if first is None:
        return [f"Sign in at {studio_url(settings)}/ (users: dolly users list; scripts: dolly tokens create)."]
    name, password = first
    return [
        f"Created the first admin: user {name!r}, password {password!r}. It is shown only now: sign in at "
        f"{studio_url(settings)}/ and change it (or: dolly users passwd {name}).",
    ]


def _accounts() -> tuple[Settings, AccountStore]:
    from app.studio import Studio

    studio = Studio(Settings())
    return studio.settings, studio.accounts


def _password(args: argparse.Namespace) -> str:
    if args.password_stdin:
        return sys.stdin.readline().rstrip("\n")
    first = getpass.getpass("password: ")
    if getpass.getpass("again: ") != first:
        raise ValueError("the two passwords differ")
    return first


def _run_users_create(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    role = Role.admin if args.admin else Role(args.role)
    user = accounts.create_user(args.name, _password(args), role)
    print(f"user {user.name!r} created ({user.role})")
    return 0


def _run_users_list(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    for user in accounts.users():
        disabled = "\tdisabled" if user.disabled else ""
        print(f"{user.id}\t{user.name}\t{user.role}{disabled}")
    return 0


def _run_users_passwd(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    user = accounts.user_named(args.name)
    assert user.id is not None
    accounts.update_user(user.id, password=_password(args))
    print(f"the password of {user.name!r} changed; their sessions ended")
    return 0


def _run_users_delete(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    user = accounts.user_named(args.name)
    assert user.id is not None
    accounts.delete_user(user.id)
    print(f"user {user.name!r} deleted")
    return 0


def _run_tokens_create(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    made = accounts.create_token(args.name, Role(args.role), args.expires_days, created_by="dolly tokens")
    print(made.secret)  # alone on stdout, for `TOKEN=$(dolly tokens create ...)`
    expires = made.token.expires_at.date().isoformat() if made.token.expires_at else "never"
    print(
        f"token {made.token.id} {made.token.name!r} ({made.token.role}, expires {expires}): shown only now",
        file=sys.stderr,
    )
    return 0


def _run_tokens_list(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    for token in accounts.tokens():
        state = "revoked" if token.revoked_at else "active"
        expires = token.expires_at.date().isoformat() if token.expires_at else "never"
        print(f"{token.id}\t{token.name}\t{token.role}\t{token.prefix}...\texpires {expires}\t{state}")
    return 0


def _run_tokens_revoke(args: argparse.Namespace) -> int:
    _, accounts = _accounts()
    token = accounts.revoke_token(args.id)
    print(f"token {token.id} {token.name!r} revoked")
    return 0


def _run_login_link(args: argparse.Namespace) -> int:
    settings, accounts = _accounts()
    if args.port is not None:  # the link names the port the studio runs on (`dolly up --port`)
        settings = settings.model_copy(update={"port": args.port})
    if args.user is None and not settings.local_mode:
        raise ValueError("the studio is not in the single-user mode: give --user NAME")
    print(sign_in_link(settings, accounts, args.user))
    return 0


def add_access_commands(commands: Any) -> None:
    users = commands.add_parser("users", help="the studio's users: create, list, passwd, delete")
    actions = users.add_subparsers(dest="action", required=True, metavar="ACTION")
    create = actions.add_parser("create", help="create a user (the password is asked, or read from stdin)")
    create.add_argument("name")
    create.add_argument("--role", choices=[role.value for role in Role], default=Role.viewer.value)
    create.add_argument("--admin", action="store_true", help="the admin role (the same as --role admin)")
    create.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    create.set_defaults(handler=_run_users_create)
    actions.add_parser("list", help="list the users").set_defaults(handler=_run_users_list)
    passwd = actions.add_parser("passwd", help="set a user's password (their sessions end)")
    passwd.add_argument("name")
    passwd.add_argument("--password-stdin", action="store_true", help="read the password from stdin")
    passwd.set_defaults(handler=_run_users_passwd)
    delete = actions.add_parser("delete", help="delete a user")
    delete.add_argument("name")
    delete.set_defaults(handler=_run_users_delete)

    tokens = commands.add_parser("tokens", help="API tokens for scripts and CI: create, list, revoke")
    actions = tokens.add_subparsers(dest="action", required=True, metavar="ACTION")
    create = actions.add_parser("create", help="a new token, printed once (Authorization: Bearer <token>)")
    create.add_argument("--name", required=True, help="what it is for (ci, nightly-export)")
    create.add_argument("--role", choices=[role.value for role in Role], default=Role.operator.value)
    create.add_argument("--expires-days", type=float, default=TOKEN_DEFAULT_DAYS, help="default %(default)s")
    create.set_defaults(handler=_run_tokens_create)
    actions.add_parser("list", help="list the tokens (never the tokens themselves)").set_defaults(
        handler=_run_tokens_list
    )
    revoke = actions.add_parser("revoke", help="revoke a token by id")
    revoke.add_argument("id", type=int)
    revoke.set_defaults(handler=_run_tokens_revoke)

    link = commands.add_parser("login-link", help="print a one-time link that signs a browser in")
    link.add_argument("--user", help="sign in as this user (needed outside the single-user mode)")
    link.add_argument("--port", type=int, help="the studio's port, if not DOLLY_PORT (as `dolly up --port`)")
    link.set_defaults(handler=_run_login_link)
