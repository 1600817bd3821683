"""The browser UI's build inputs stay in step with the server."""

from __future__ import annotations

import json
from pathlib import Path

from tests.test_cli import dolly

FRONTEND = Path(__file__).resolve().parents[2] / "frontend"


def test_the_committed_openapi_spec_is_the_servers():
    """The UI's API client is generated from frontend/openapi.json: it must be current."""
    result = dolly("openapi")
    assert result.returncode == 0, result.stderr
    committed = json.loads((FRONTEND / "openapi.json").read_text())
    assert committed == json.loads(result.stdout), "run `make openapi` and commit frontend/openapi.json"


def test_the_built_ui_is_served_at_the_root(client):
    page = client.get("/")
    assert page.status_code == 200 and "<html" in page.text.lower()
    if (FRONTEND / "dist" / "index.html").exists():
        assert "Dolly Studio" in page.text
        assert client.get("/api/health").json()["status"] == "ok"  # the API wins over the static files
