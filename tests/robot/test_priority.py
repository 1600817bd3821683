"""A process's CPU priority (`robot.priority`): every thread gets it, and a priority the
process may not take is refused with what to do, leaving it as it was.

Each case runs in a fresh interpreter: a priority set here would stay with the test run.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from robot.priority import set_nice

SCRIPT = """
import json, os, sys, threading
from pathlib import Path
from robot.priority import set_nice

if sys.argv[2] == "unprivileged" and os.geteuid() == 0:
    os.setuid(65534)  # nobody: no right to raise a priority
before = os.getpriority(os.PRIO_PROCESS, 0)
started = threading.Event()
done = threading.Event()
# A thread that exists before the call, as a library's might: it must get the priority too.
thread = threading.Thread(target=lambda: (started.set(), done.wait()), daemon=True)
thread.start()
started.wait()
refused = set_nice(int(sys.argv[1]), "the agent")
nices = [int(Path(f"/proc/self/task/{t}/stat").read_text().rsplit(")", 1)[1].split()[16])
         for t in os.listdir("/proc/self/task")]
done.set()
print(json.dumps({"before": before, "refused": refused, "threads": nices}))
"""


def run_at(nice: int, who: str = "privileged") -> dict:
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(nice), who], capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(result.stdout)


@pytest.mark.skipif(sys.platform != "linux", reason="nice values per thread are Linux's")
def test_a_lower_priority_reaches_every_thread():
    report = run_at(10)
    assert report["refused"] is None
    assert len(report["threads"]) >= 2 and set(report["threads"]) == {10}


@pytest.mark.skipif(sys.platform != "linux", reason="nice values per thread are Linux's")
def test_a_higher_priority_without_the_right_is_refused_saying_how_and_changes_nothing():
    report = run_at(-10, "unprivileged")
    assert report["refused"] is not None
    assert "CAP_SYS_NICE" in report["refused"] and "Nice=-10" in report["refused"]
    assert set(report["threads"]) == {report["before"]}


def test_a_nice_value_out_of_range_is_an_error():
    with pytest.raises(ValueError, match="between -20 and 19"):
        set_nice(-21, "the agent")
