"""Who may ask the studio for what: accounts, sessions, API tokens, the request guard and
their commands. Imports `app.core`, `app.models` and the library's errors.
"""
