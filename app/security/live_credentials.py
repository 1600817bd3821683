"""Open WebSockets follow their credentials: a socket whose session ended (signed out,
password changed, user disabled), whose token was revoked or expired, or whose role
fell below what the socket needs is closed within `RECHECK_S`, whichever process made
the change (the UI, the API, `dolly tokens revoke`)."""

from __future__ import annotations

import asyncio
import logging

import anyio
from fastapi import WebSocket

from app.accounts import AccountStore, Principal, Role

RECHECK_S = 5.0
CLOSE_CREDENTIALS_ENDED = 4401

log = logging.getLogger("dolly.security")


async def close_when_credentials_end(websocket: WebSocket, needed: Role) -> None:
    """Run beside a WebSocket's own loop; closes it (4401) when its principal no longer may."""
    principal = websocket.scope.get("state", {}).get("principal")
    if not isinstance(principal, Principal) or principal.via == "local":
        return  # nothing that can end: a script of the local user
    accounts: AccountStore = websocket.app.state.studio.accounts
    while True:
        await asyncio.sleep(RECHECK_S)
        now = await anyio.to_thread.run_sync(accounts.current, principal)
        if now is None or not now.allows(needed):
            reason = "signed out, or the token was revoked" if now is None else f"needs the {needed.value} role"
            log.info("closing %s of %s: %s", websocket.url.path, principal.name, reason)
            await websocket.close(code=CLOSE_CREDENTIALS_ENDED, reason=reason)
            return
