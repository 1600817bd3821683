#!/usr/bin/env python
"""`dolly bench library` on SQLite and on PostgreSQL, in one run (make bench-databases).

PostgreSQL is a throwaway cluster of Debian's binaries on loopback (tests/postgres.py),
started durable (fsync and synchronous commits on, as a production server runs) so that
a save costs what it would; SQLite is the studio's default WAL file. Same demos, same
queries, same seed: the two tables compare like with like.

    .venv/bin/python scripts/bench_databases.py [--demos 10000] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.api.bench import bench_library, format_library_report
from tests.postgres import PostgresServer


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--demos", type=int, default=10_000)
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--saves", type=int, default=40)
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    args = parser.parse_args()
    sizes = {"demos": args.demos, "queries": args.queries, "saves": args.saves}
    reports = [bench_library(**sizes)]
    server = PostgresServer.start_managed(durable=True)
    try:
        reports.append(bench_library(**sizes, database_url=server.create_database("dolly_bench")))
    finally:
        server.close()
    if args.json:
        print(json.dumps(reports, indent=2))
    else:
        print("\n\n".join(format_library_report(report) for report in reports))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
