"""Values signed with the studio's secret (HMAC-SHA256), for the session cookie.

`sign(secret, value)` is `value.signature`; `unsign` gives the value back only if the
signature is the studio's, compared in constant time. Changing the secret signs every
browser out.
"""

from __future__ import annotations

import base64
import hashlib
import hmac


def _signature(secret: str, value: str) -> str:
    digest = hmac.new(secret.encode(), b"dolly-session:" + value.encode(), hashlib.sha256).digest()
    return base64.urlsafe_b64encode(digest).rstrip(b"=").decode()


def sign(secret: str, value: str) -> str:
    return f"{value}.{_signature(secret, value)}"


def unsign(secret: str, signed: str) -> str | None:
    value, dot, signature = signed.rpartition(".")
    if not dot or not value or not hmac.compare_digest(signature, _signature(secret, value)):
        return None
    return value
