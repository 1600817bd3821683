"""Service settings and the loopback-only default secret."""

from __future__ import annotations

import pytest

from app.core.config import DEFAULT_SECRET_KEY, Settings


def test_defaults_and_environment_overrides(monkeypatch, tmp_path):
    for name in ("DOLLY_DATA_DIR", "DOLLY_DATABASE_URL", "DOLLY_HOST", "DOLLY_PORT", "DOLLY_SECRET_KEY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.chdir(tmp_path)
    settings = Settings()
    assert str(settings.data_dir) == "data"
    assert settings.database_url == "sqlite:///data/studio.db"
    assert (settings.host, settings.port) == ("127.0.0.1", 8000)
    monkeypatch.setenv("DOLLY_DATA_DIR", str(tmp_path / "elsewhere"))
    monkeypatch.setenv("DOLLY_PORT", "9123")
    settings = Settings()
    assert settings.database_url == f"sqlite:///{tmp_path / 'elsewhere' / 'studio.db'}"
    assert settings.port == 9123 and settings.demos_dir == tmp_path / "elsewhere" / "demos"
    monkeypatch.setenv("DOLLY_DATABASE_URL", "postgresql+psycopg://dolly@localhost/dolly")
    assert Settings().database_url == "postgresql+psycopg://dolly@localhost/dolly"


def test_bad_settings_are_refused(monkeypatch):
    monkeypatch.setenv("DOLLY_PORT", "99999")
    with pytest.raises(ValueError):
        Settings()


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "studio.example.com", "::"])
def test_the_default_secret_is_refused_beyond_loopback(host):
    with pytest.raises(ValueError, match="DOLLY_SECRET_KEY"):
        Settings(host=host, secret_key=DEFAULT_SECRET_KEY).check_safe_to_serve()
    Settings(host=host, secret_key="a-real-secret-of-our-own").check_safe_to_serve()


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1", "127.0.0.2"])
def test_the_default_secret_is_fine_on_loopback(host):
    Settings(host=host).check_safe_to_serve()
