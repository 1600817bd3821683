"""The worker reports its phases in its own context's words: every module of `worker`
takes `JobPhaseName` from `worker.context` (the job context it reports them through),
never from the studio's models."""

from __future__ import annotations

import ast
from pathlib import Path

WORKER = Path(__file__).resolve().parents[2] / "worker"


def test_the_worker_takes_its_phase_names_from_its_context():
    elsewhere = [
        f"{path.relative_to(WORKER.parent)}:{node.lineno} imports JobPhaseName from {node.module}"
        for path in sorted(WORKER.rglob("*.py"))
        if path != WORKER / "context.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path)))
        if isinstance(node, ast.ImportFrom)
        and node.module != "worker.context"
        and any(alias.name == "JobPhaseName" for alias in node.names)
    ]
    assert not elsewhere, "\n".join(elsewhere)


def test_the_context_names_the_phases_the_queue_stores():
    from app.models import JobPhaseName as Stored
    from worker.context import JobPhaseName

    assert JobPhaseName is Stored  # the Jobs page reads them back from the queue's rows
