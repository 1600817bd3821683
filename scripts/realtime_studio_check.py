"""Real-time runs on the studio's whole path, on a busy machine (docs/benchmarks.md).

`dolly bench realtime` measures the control loop alone; this drives a running studio as
a filmmaker does: the twin's agent started by `dolly up`, its runs queued through the
REST API, the Robot page open in Chromium (live views of both cameras), while
`--burners` CPU-bound processes (plain Python loops) share the cores. Prints every run's
outcome and worst loop period, and how many runs the watchdog stopped.

    dolly up --no-viewer &            # in another terminal, or as a service
    python scripts/realtime_studio_check.py --policy 3 --runs 20 --burners 12 --browser

`--policy` is deployed to `--robot` first (with `force`, as the Robot page's confirmation
does). A run that is not finished within `--run-timeout-s` fails the check.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import statistics
import sys
import time
import urllib.request
from typing import Any

CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
ENDED = {"finished", "stopped", "failed"}


def burn(stop: Any) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10_000))


class Studio:
    def __init__(self, url: str) -> None:
        self.url = url.rstrip("/")

    def call(self, method: str, path: str, body: dict[str, Any] | None = None) -> Any:
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(f"{self.url}{path}", data=data, method=method)
        request.add_header("content-type", "application/json")
        with urllib.request.urlopen(request, timeout=30) as response:
            return json.loads(response.read())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studio", default="http://127.0.0.1:8000")
    parser.add_argument("--robot", type=int, default=1, help="the robot's id (dolly up's twin is 1)")
    parser.add_argument("--policy", type=int, required=True, help="the policy to deploy and run")
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--burners", type=int, default=12, help="CPU-bound processes meanwhile (0: none)")
    parser.add_argument("--browser", action="store_true", help="keep the Robot page open in Chromium")
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--run-timeout-s", type=float, default=300.0)
    args = parser.parse_args()

    studio = Studio(args.studio)
    robot = studio.call("GET", f"/api/robots/{args.robot}")
    if robot["deployed_policy_id"] != args.policy or robot["deploy_status"] != "ready":
        studio.call("POST", f"/api/robots/{args.robot}/deploy", {"policy_id": args.policy, "force": True})
        while (status := studio.call("GET", f"/api/robots/{args.robot}")["deploy_status"]) == "pending":
            time.sleep(0.5)
        if status != "ready":
            print(f"the robot did not take policy {args.policy}: {status}", file=sys.stderr)
            return 1

    context = multiprocessing.get_context("spawn")
    stop = context.Event()
    burners = [context.Process(target=burn, args=(stop,), daemon=True) for _ in range(args.burners)]
    for burner in burners:
        burner.start()
    playwright = browser = None
    stopped = 0
    try:
        if args.browser:
            from playwright.sync_api import sync_playwright

            playwright = sync_playwright().start()
            browser = playwright.chromium.launch(executable_path=args.chromium, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(f"{args.studio}/#/robot")
        for index in range(args.runs):
            order = {"start": f"P{index % 5 + 1}", "realtime": True, "frame_hz": 10, "max_seconds": 30}
            run = studio.call("POST", f"/api/robots/{args.robot}/run", order)
            give_up = time.monotonic() + args.run_timeout_s
            while (run := studio.call("GET", f"/api/runs/{run['id']}"))["status"] not in ENDED:
                if time.monotonic() > give_up:
                    print(f"run {run['id']} did not end within {args.run_timeout_s:g} s", file=sys.stderr)
                    return 1
                time.sleep(0.3)
            periods = (run.get("series") or {}).get("real", {}).get("loop_ms", [])[2:]
            stopped += run["reason"] == "watchdog"
            worst = f"{max(periods):6.1f}" if periods else "   n/a"
            median = f"{statistics.median(periods):5.1f}" if periods else "  n/a"
            print(
                f"run {index + 1:2d} from {order['start']}: {run['status']:8s} {run['outcome'] or '':8s} "
                f"{run['reason'] or '':9s} {run['steps']:4d} steps, loop period p50 {median} ms, max {worst} ms",
                flush=True,
            )
    finally:
        stop.set()
        if browser is not None:
            browser.close()
        if playwright is not None:
            playwright.stop()
    print(f"watchdog stops: {stopped} of {args.runs}")
    return 0 if stopped == 0 else 2


if __name__ == "__main__":
    sys.exit(main())
