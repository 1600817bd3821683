"""The layout's rules, checked on the source: imports run one way, and no module imports
itself round a cycle.

- `robot` (the sim, the envs, the robot agent) imports nothing of ours.
- `app`, the studio, imports `robot` and its own data layer, never `worker`: the server
  never trains.
- `worker` imports `robot` and the studio's data layer only (`app.core`, `app.library`,
  `app.accounts`, `app.jobs`, `app.models`, `app.studio`), never the server's routes, hub,
  teleop, viewer or request guard.
- Inside `app`, imports never climb back up its layers (`APP_LAYERS`): `app.core` at the
  bottom imports nothing else of `app`; `app.models` imports the core at most; then
  `app.library` and `app.accounts` beside it (the stored users, sessions and tokens; it
  reads the library's errors), `app.studio` (the object that holds their services) and
  `app.jobs` (whose submission reads the studio); the server's rooms (`app.api`,
  `app.robots`, `app.teleop`, `app.viewer`, `app.security`, `app.experiments`, `app.cli`,
  `app.launcher`) stand on top, and the data layer never imports them. Every module of
  `app` has a layer, so a new room is placed on purpose.
- `dolly`, the command that assembles the parts' commands, is imported by nothing.
- No cycles between modules. Every import counts: at the top, inside a function (the lazy
  imports that keep `dolly --help` fast) and under `TYPE_CHECKING`.
- No Python file in `app`, `robot` or `worker` (Alembic's migrations aside) is over
  `MAX_LINES` lines: past that a file holds more than one concept, and is split by concept.

`make lint` runs this file too.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("robot", "worker", "app", "dolly")
DATA_LAYER = ("app.core", "app.library", "app.accounts", "app.jobs", "app.models", "app.studio")
SERVER_ROOMS = (
    "app.api",
    "app.robots",
    "app.teleop",
    "app.viewer",
    "app.security",
    "app.experiments",
    "app.cli",
    "app.launcher",
)
APP_LAYERS: tuple[tuple[str, ...], ...] = (
    ("app.core",),
    ("app.models",),
    ("app.library", "app.accounts"),
    ("app.studio",),
    ("app.jobs",),
    SERVER_ROOMS,
)
"""`app`'s layers, bottom first: a module imports its own layer and those below it only."""
MAX_LINES = 500


def modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if "migrations" in parts:  # alembic's scripts, loaded by alembic
                continue
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


MODULES = modules()


def _resolve(name: str) -> str | None:
    """The module of ours that `import name` loads (`app.models.Job` -> `app.models`)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str) -> Iterator[tuple[str, int]]:
    """(module of ours, line) for every import in `module`, wherever it stands."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [base, *(f"{base}.{alias.name}" for alias in node.names)]
        for name in names:
            if name.split(".")[0] in PACKAGES and (target := _resolve(name)) and target != module:
                yield target, node.lineno


GRAPH = {module: sorted(set(imports_of(module))) for module in MODULES}


def _in(module: str, prefixes: tuple[str, ...]) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def app_layer(module: str) -> int | None:
    """The index in `APP_LAYERS` of a module of `app` (None for `app` itself, or an unplaced one)."""
    return next((i for i, layer in enumerate(APP_LAYERS) if _in(module, layer)), None)


def climbs(importer: str, imported: str) -> str | None:
    """Why `importer`, in `app`, may not import `imported`, in `app` above it, or None."""
    below, above = app_layer(importer), app_layer(imported)
    if below is None or above is None or above <= below:
        return None
    if below == 0:
        return "app.core imports nothing else of app"
    if above == len(APP_LAYERS) - 1:
        return f"the studio's data layer never imports the server's rooms ({', '.join(SERVER_ROOMS)})"
    layers = " < ".join("/".join(layer) for layer in APP_LAYERS[:-1])
    return f"imports inside the data layer run down only ({layers})"


def forbidden(importer: str, imported: str) -> str | None:
    """Why `importer` may not import `imported`, or None."""
    source, target = importer.split(".")[0], imported.split(".")[0]
    if target == "dolly" and source != "dolly":
        return "nothing imports the `dolly` command"
    if source == "robot" and target != "robot":
        return "robot imports nothing of ours"
    if source == "app" and target == "worker":
        return "the studio never imports the worker"
    if source == "worker" and target == "app" and imported != "app" and not _in(imported, DATA_LAYER):
        return f"the worker imports the studio's data layer only ({', '.join(DATA_LAYER)})"
    if source == "app" and target == "app":
        return climbs(importer, imported)
    return None


def test_imports_run_one_way():
    broken = [
        f"{MODULES[a].relative_to(ROOT)}:{line} imports {b}: {why}"
        for a, targets in GRAPH.items()
        for b, line in targets
        if (why := forbidden(a, b))
    ]
    assert not broken, "\n".join(broken)


def test_every_module_of_the_studio_has_a_layer():
    unplaced = sorted(m for m in MODULES if m.startswith("app.") and app_layer(m) is None)
    assert not unplaced, f"add these to a layer of APP_LAYERS: {', '.join(unplaced)}"


def test_the_data_layer_is_the_layers_below_the_server():
    assert {m for layer in APP_LAYERS[:-1] for m in layer} == set(DATA_LAYER)


def test_no_file_is_over_the_line_limit():
    lengths = {
        path.relative_to(ROOT): len(path.read_text().splitlines())
        for module, path in MODULES.items()
        if module.split(".")[0] in ("app", "robot", "worker")
    }
    too_long = [f"{path}: {lines} lines" for path, lines in sorted(lengths.items()) if lines > MAX_LINES]
    assert not too_long, f"over {MAX_LINES} lines (split by concept):\n" + "\n".join(too_long)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for target in sorted(graph.get(module, ())):
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in on_stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return found


def test_no_module_imports_itself_round_a_cycle():
    graph = {module: {target for target, _ in targets} for module, targets in GRAPH.items()}
    assert cycles(graph) == []


@pytest.mark.parametrize(
    ("graph", "expected"),
    [
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
        ({"a": {"b"}, "b": set()}, []),
    ],
)
def test_the_cycle_check_finds_a_cycle_of_three(graph, expected):
    assert cycles(graph) == expected


def test_the_rules_refuse_what_the_layout_forbids():
    assert forbidden("robot.agent.control", "app.models")
    assert forbidden("app.jobs.submit", "worker.experiments")
    assert forbidden("worker.jobs", "app.robots.hub")
    assert forbidden("app.cli", "dolly.cli")
    assert forbidden("worker.runner", "app.studio") is None
    assert forbidden("dolly.cli", "worker.cli") is None


def test_the_studio_s_layers_refuse_an_import_that_climbs():
    assert forbidden("app.core.config", "app.teleop.mapping") == "app.core imports nothing else of app"
    assert forbidden("app.core.db", "app.models")
    assert forbidden("app.models", "app.library.demos")
    assert forbidden("app.library.bench", "app.studio")
    assert "server's rooms" in (forbidden("app.jobs.submit", "app.experiments.takeover") or "")
    assert "server's rooms" in (forbidden("app.studio", "app.viewer.server") or "")
    assert forbidden("app.jobs.submit", "app.studio") is None
    assert forbidden("app.library.demos", "app.core.storage") is None
    assert forbidden("app.api.routes.jobs", "app.jobs.submit") is None
    assert forbidden("app.teleop.session", "app.robots.hub") is None  # rooms beside each other
