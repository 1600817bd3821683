"""A TestClient that talks to the studio as a script on loopback does.

Starlette's TestClient names its host `testserver`, which the studio's Host check refuses
(app.security.guard): this one is `127.0.0.1`, for HTTP and WebSockets alike.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import urljoin

from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession

LOOPBACK_URL = "http://127.0.0.1"


class LoopbackClient(TestClient):
    def __init__(self, app: Any, base_url: str = LOOPBACK_URL, **kwargs: Any) -> None:
        super().__init__(app, base_url=base_url, **kwargs)

    def websocket_connect(self, url: str, subprotocols: Any = None, **kwargs: Any) -> WebSocketTestSession:
        ws_base = str(self.base_url).replace("http", "ws", 1)
        return super().websocket_connect(urljoin(ws_base, url), subprotocols, **kwargs)
