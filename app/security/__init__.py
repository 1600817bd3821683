"""Who may ask the studio for what: accounts, sessions, API tokens, and the request guard."""
