"""The deployment files, docker-compose.yml and the Dockerfile, checked without Docker.

No Docker engine runs on the build machine, so nothing here starts a container: the files
are parsed and checked for what `docker compose up` relies on (the services, the health
gates, ports, volumes), and every command is parsed by the real `dolly` parser, so a
renamed subcommand or flag fails here rather than in someone's deployment.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import re
import tomllib
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml
from sqlalchemy.engine import make_url

from app.api.main import create_app
from app.core.config import Settings
from dolly.cli import build_parser
from tests.loopback import LoopbackClient

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"
DEPLOY_DOC = ROOT / "docs" / "deploy.md"

DOLLY_SERVICES = {"studio": "up", "worker": "worker", "twin": "agent"}
"""The services that run the Dolly image, and the `dolly` subcommand each runs."""
AGENT_VARIABLES = {"DOLLY_AGENT_TOKEN"}
"""DOLLY_* variables that are no Settings field: `dolly agent` reads its token itself."""
ENVIRONMENT = {
    "POSTGRES_PASSWORD": "a-password",
    "DOLLY_SECRET_KEY": "0123456789abcdef-a-secret-of-our-own",
    "DOLLY_ALLOWED_HOSTS": "studio.lab.example",
}
"""What a user puts in .env: the two variables the compose file insists on."""

_VARIABLE = re.compile(r"\$\$|\$\{(?P<name>[A-Za-z_]\w*)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}")


class MissingVariableError(ValueError):
    pass


def interpolate(value: Any, environment: dict[str, str]) -> Any:
    """Compose's interpolation: `${VAR}`, `${VAR:-default}`, `${VAR-default}`, `${VAR:?error}`,
    `${VAR?error}` and `$$`, through strings, lists and mappings."""
    if isinstance(value, dict):
        return {key: interpolate(item, environment) for key, item in value.items()}
    if isinstance(value, list):
        return [interpolate(item, environment) for item in value]
    if not isinstance(value, str):
        return value

    def replace(match: re.Match[str]) -> str:
        if match.group(0) == "$$":
            return "$"
        name, op, arg = match.group("name"), match.group("op"), match.group("arg")
        found = environment.get(name)
        missing = found is None or (found == "" and op is not None and op.startswith(":"))
        if op in (":?", "?") and missing:
            raise MissingVariableError(f"{name}: {arg}")
        if op in (":-", "-") and missing:
            return arg
        return found or ""

    return _VARIABLE.sub(replace, value)


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    """docker-compose.yml as a user with the documented .env would have it."""
    return interpolate(yaml.safe_load(COMPOSE.read_text()), ENVIRONMENT)


@pytest.fixture(scope="module")
def dockerfile() -> list[tuple[str, str]]:
    """The Dockerfile's instructions, (INSTRUCTION, arguments), continuation lines joined."""
    instructions: list[tuple[str, str]] = []
    pending = ""
    for line in DOCKERFILE.read_text().splitlines():
        # Comments may sit inside a continued instruction too; blank lines only between them.
        if line.lstrip().startswith("#") or (not pending and not line.strip()):
            continue
        pending += line.rstrip().removesuffix("\\").strip() + " "
        if not line.rstrip().endswith("\\"):
            keyword, _, arguments = pending.strip().partition(" ")
            instructions.append((keyword.upper(), arguments.strip()))
            pending = ""
    return instructions


def parse_dolly(argv: list[str]) -> argparse.Namespace:
    """`dolly ARGS...` through the real parser; a failure says what argparse said."""
    assert argv[0] == "dolly", f"not a dolly command: {argv}"
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors):
            return build_parser().parse_args(argv[1:])
    except SystemExit:
        pytest.fail(f"{' '.join(argv)}: {errors.getvalue().strip()}")


def depends_healthy(service: dict[str, Any], name: str) -> bool:
    return service.get("depends_on", {}).get(name, {}).get("condition") == "service_healthy"


def container_ports(service: dict[str, Any]) -> dict[int, str]:
    """{container port: the host side ('ADDRESS:PORT' or 'PORT')} of a service's short-syntax ports."""
    published = {}
    for entry in service.get("ports", []):
        host, _, container = str(entry).rpartition(":")
        published[int(container)] = host
    return published


def settings_variables() -> set[str]:
    prefix = Settings.model_config.get("env_prefix", "")
    return {f"{prefix}{name}".upper() for name in Settings.model_fields}


def test_compose_runs_postgres_the_studio_workers_and_a_twin_from_one_image(compose):
    services = compose["services"]
    assert set(services) >= {"postgres", *DOLLY_SERVICES}
    assert services["postgres"]["image"].startswith("postgres:15")
    images = {services[name]["image"] for name in DOLLY_SERVICES}
    assert len(images) == 1, images
    for name in DOLLY_SERVICES:
        assert services[name]["build"] == ".", name  # the Dockerfile beside the compose file


def test_postgres_healthcheck_gates_every_service_on_the_database(compose):
    services = compose["services"]
    postgres = services["postgres"]
    assert "pg_isready" in " ".join(postgres["healthcheck"]["test"])
    users = [name for name, service in services.items() if "DOLLY_DATABASE_URL" in service.get("environment", {})]
    assert set(users) >= {"studio", "worker", "twin"}
    for name in users:
        assert depends_healthy(services[name], "postgres"), f"{name} does not wait for a healthy postgres"
        url = make_url(services[name]["environment"]["DOLLY_DATABASE_URL"])
        assert url.drivername == "postgresql+psycopg"
        assert (url.host, url.port) == ("postgres", 5432)
        assert url.username == postgres["environment"]["POSTGRES_USER"]
        assert url.password == postgres["environment"]["POSTGRES_PASSWORD"] == ENVIRONMENT["POSTGRES_PASSWORD"]
        assert url.database == postgres["environment"]["POSTGRES_DB"]


def test_workers_and_twin_wait_for_a_healthy_studio_and_only_it_keeps_the_images_check(compose):
    services = compose["services"]
    for name in ("worker", "twin"):
        assert depends_healthy(services[name], "studio"), f"{name} does not wait for a healthy studio"
        # The image's HEALTHCHECK asks port 8000, where these serve nothing: they would show unhealthy.
        assert services[name]["healthcheck"] == {"disable": True}, name
    for name, service in services.items():
        for target, condition in service.get("depends_on", {}).items():
            if condition.get("condition") == "service_healthy":
                check = services[target].get("healthcheck", {})
                assert check.get("test") and not check.get("disable"), f"{name} waits on {target}, never healthy"


def test_ports_volumes_and_scaling(compose):
    services = compose["services"]
    studio, worker = services["studio"], services["worker"]
    published = container_ports(studio)
    viewer_port = int(studio["environment"]["DOLLY_VIEWER_PORT"])
    assert 8000 in published
    # The UI embeds the viewer at its own port on the page's host: both sides must agree.
    assert published[viewer_port] == str(viewer_port) == "8080"
    assert container_ports(services["postgres"]) == {5432: "127.0.0.1:5432"}  # loopback unless asked
    assert "ports" not in worker and "container_name" not in worker  # replicas would collide
    assert int(worker["deploy"]["replicas"]) >= 1

    declared = set(compose["volumes"])
    mounts = {name: dict(v.split(":")[:2] for v in s.get("volumes", [])) for name, s in services.items()}
    used = {source for mounted in mounts.values() for source in mounted}
    assert used == declared, "every named volume is declared, and every declared one is used"
    assert mounts["postgres"]["postgres-data"] == "/var/lib/postgresql/data"
    # Workers read the demos and write the checkpoints and policies the studio serves.
    data_dir = studio["environment"]["DOLLY_DATA_DIR"]
    assert worker["environment"]["DOLLY_DATA_DIR"] == data_dir
    shared = {v for v, path in mounts["studio"].items() if path == data_dir}
    assert shared and shared == {v for v, path in mounts["worker"].items() if path == data_dir}


@pytest.mark.parametrize("name", sorted(DOLLY_SERVICES))
def test_every_command_is_a_real_dolly_command(compose, name):
    args = parse_dolly(compose["services"][name]["command"])
    assert args.command == DOLLY_SERVICES[name]
    if name == "twin":
        assert args.backend == "twin"
        # Its priority is the container's CPU weight: ahead of the workers', which yield.
        services = compose["services"]
        assert services["twin"]["cpu_shares"] > 1024 > services["worker"]["cpu_shares"]
        studio = urlsplit(args.studio)
        assert (studio.hostname, studio.port) == ("studio", 8000)
        assert 8000 in container_ports(compose["services"]["studio"])
        assert any(v.endswith(f":{args.state_dir}") for v in compose["services"]["twin"]["volumes"])
    if name == "studio":
        assert not args.no_viewer  # port 8080 is published for it


def test_dolly_variables_are_real_settings_and_the_secret_is_required(compose, dockerfile):
    known = settings_variables() | AGENT_VARIABLES
    for name in DOLLY_SERVICES:
        unknown = {v for v in compose["services"][name].get("environment", {}) if v.startswith("DOLLY_")} - known
        assert not unknown, f"{name} sets variables the studio does not read: {unknown}"
    image_variables = {v.split("=")[0] for kind, args in dockerfile if kind == "ENV" for v in args.split()}
    assert not {v for v in image_variables if v.startswith("DOLLY_")} - known

    studio = compose["services"]["studio"]["environment"]
    served = Settings(
        host=studio["DOLLY_HOST"], secret_key=studio["DOLLY_SECRET_KEY"], allowed_hosts=studio["DOLLY_ALLOWED_HOSTS"]
    )
    served.check_safe_to_serve()
    assert not served.local_mode  # beyond loopback: accounts
    # The twin's agent reaches the studio as `studio`; browsers by the names in .env.
    assert {"studio", "studio.lab.example"} <= served.host_allow_list
    with pytest.raises(MissingVariableError, match="DOLLY_SECRET_KEY"):
        interpolate(yaml.safe_load(COMPOSE.read_text()), {"POSTGRES_PASSWORD": "a-password"})


def test_dockerfile_builds_the_ui_and_a_cpu_torch_and_runs_dolly_as_a_user(dockerfile):
    stages = [args.split() for kind, args in dockerfile if kind == "FROM"]
    assert stages[0][0].startswith("node:20") and stages[0][-1] == "frontend"
    assert stages[-1][0] == "python:3.11-slim"
    runs = " ".join(args for kind, args in dockerfile if kind == "RUN")
    assert "npm ci" in runs and "npm run build" in runs
    dependencies = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    torch_pin = next(d for d in dependencies if d.startswith("torch=="))
    assert f"download.pytorch.org/whl/cpu {torch_pin}" in runs  # never PyPI's CUDA build
    assert "'.[s3]'" in runs

    copies = [args.split() for kind, args in dockerfile if kind == "COPY" and args.startswith("--from=frontend")]
    environment = dict(v.split("=", 1) for kind, args in dockerfile if kind == "ENV" for v in args.split())
    assert [copy[-1] for copy in copies] == [environment["DOLLY_FRONTEND_DIR"]]
    assert {"8000", "8080"} <= {p for kind, args in dockerfile if kind == "EXPOSE" for p in args.split()}
    users = [args for kind, args in dockerfile if kind == "USER"]
    assert users and users[-1] not in ("root", "0")
    command = json.loads(next(args for kind, args in reversed(dockerfile) if kind == "CMD"))
    assert parse_dolly(command).command in ("up", "serve")
    assert not [args for kind, args in dockerfile if kind == "ENTRYPOINT"]


def test_healthchecks_ask_a_route_that_answers(compose, dockerfile, settings):
    image_check = next(args for kind, args in dockerfile if kind == "HEALTHCHECK")
    studio_check = " ".join(compose["services"]["studio"]["healthcheck"]["test"])
    paths = {m for check in (image_check, studio_check) for m in re.findall(r"127\.0\.0\.1:[^/]+(/[\w/]+)", check)}
    assert paths == {"/api/health"}
    app = create_app(settings)
    with LoopbackClient(app) as client:
        answer = client.get(paths.pop())
    assert answer.status_code == 200 and answer.json()["status"] == "ok"


def test_deploy_doc_names_every_setting_and_every_variable_of_the_compose_file(compose):
    doc = DEPLOY_DOC.read_text()
    used = {v for s in compose["services"].values() for v in s.get("environment", {}) if v.startswith("DOLLY_")}
    missing = sorted(v for v in settings_variables() | used | AGENT_VARIABLES if f"`{v}`" not in doc)
    assert not missing, f"docs/deploy.md does not mention {missing}"
