"""The server's room for who may ask the studio for what: the request guard (`guard`),
open WebSockets that follow their credentials (`live_credentials`) and the access
commands (`cli`). The accounts they check are stored data, in `app.accounts`.
"""
