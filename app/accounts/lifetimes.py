"""How long what the accounts issue lives. A module of plain numbers, apart from the store, so
that the access commands' parser (`dolly tokens create --expires-days`) reads them without
importing the database (sqlmodel, argon2): `dolly --help` stays fast."""

SESSION_DAYS = 30.0
"""A browser session, from sign-in."""
SIGN_IN_LINK_MINUTES = 15.0
"""A one-time sign-in link, from when it is made."""
TOKEN_DEFAULT_DAYS = 90
"""An API token, unless its creator says otherwise."""
TOKEN_MAX_DAYS = 3650
"""The longest an API token may be made to live."""
