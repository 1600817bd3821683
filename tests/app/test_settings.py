"""Service settings: the secret, the auth mode, the hosts and origins served."""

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


STRONG = "k3Jx9-a-secret-of-our-own-0123456789abcdef"


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "studio.example.com", "::"])
def test_beyond_loopback_a_strong_secret_of_ones_own_is_needed(host):
    for weak in (None, "", DEFAULT_SECRET_KEY, "changeme", "x", "a-real-secret-of-our-own", "Secret"):
        with pytest.raises(ValueError, match="DOLLY_SECRET_KEY") as refused:
            Settings(host=host, secret_key=weak).check_safe_to_serve()
        assert "secrets.token_urlsafe(32)" in str(refused.value)  # says how to make one
    Settings(host=host, secret_key=STRONG).check_safe_to_serve()
    with pytest.raises(ValueError, match="single-user mode is for loopback"):
        Settings(host=host, secret_key=STRONG, auth="local").check_safe_to_serve()


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1", "127.0.0.2"])
def test_on_loopback_the_studio_makes_its_own_secret(host, tmp_path):
    settings = Settings(host=host, data_dir=tmp_path / "data")
    settings.check_safe_to_serve()
    secret = settings.resolved_secret()
    assert len(secret) >= 32 and secret not in (DEFAULT_SECRET_KEY, "")
    path = tmp_path / "data" / "secret_key"
    assert path.stat().st_mode & 0o777 == 0o600  # nobody else on the machine reads it
    assert Settings(host=host, data_dir=tmp_path / "data").resolved_secret() == secret  # kept across restarts
    assert Settings(data_dir=tmp_path / "other").resolved_secret() != secret


def test_the_mode_and_the_hosts_follow_the_bind_address():
    assert Settings(host="127.0.0.1").local_mode and not Settings(host="0.0.0.0", secret_key=STRONG).local_mode
    assert not Settings(host="127.0.0.1", auth="accounts").local_mode
    hosts = Settings(host="0.0.0.0", allowed_hosts="studio.example.com, Studio").host_allow_list
    assert hosts == {"localhost", "127.0.0.1", "::1", "studio.example.com", "studio"}
    assert "10.0.0.5" in Settings(host="10.0.0.5").host_allow_list
    origins = Settings(allowed_origins="https://Studio.example.com/, http://localhost:5173").origin_allow_list
    assert origins == {"https://studio.example.com", "http://localhost:5173"}
