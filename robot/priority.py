"""This process's CPU priority: the robot agent raises its own, the training worker lowers its own.

On a busy two-core machine the robot's 30 Hz control loop competes for the CPU with
everything else as an equal, and when a training job, a browser and a CPU hog share
the cores its periods stretch past the watchdog's deadline (docs/benchmarks.md,
"Real-time runs on a busy machine"). The loop needs about a fifth of a core; with a
higher priority it gets that whenever it wakes, and whatever it leaves goes to the rest.
Training is throughput work: lowering its priority costs it nothing on a quiet machine.

Linux keeps a nice value per thread and a new thread inherits its creator's, so this
sets every thread the process has and is called before any other thread starts.
Raising a priority (a negative nice) needs root or `CAP_SYS_NICE`; without it the
process keeps its priority and the caller gets a sentence saying how to grant it.
"""

from __future__ import annotations

import os
from pathlib import Path

NICE_RANGE = (-20, 19)
AGENT_NICE = -10
"""The robot agent's: its control loop gets the CPU when it wakes, whatever else runs."""
WORKER_NICE = 10
"""The training worker's: training yields the CPU to the studio and the control loop."""


def current_nice() -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def _threads() -> list[int]:
    """The ids of this process's threads (Linux); elsewhere 0, the calling thread."""
    tasks = Path("/proc/self/task")
    return [int(t.name) for t in tasks.iterdir()] if tasks.is_dir() else [0]


def set_nice(nice: int, who: str) -> str | None:
    """Give every thread of this process the nice value `nice` (-20 highest, 19 lowest).

    Returns None when it is set, else why not and what to do, in words for `who` (the
    agent, the worker) to log."""
    low, high = NICE_RANGE
    if not low <= nice <= high:
        raise ValueError(f"a nice value is between {low} and {high}, got {nice}")
    if not hasattr(os, "setpriority"):
        return f"{who} keeps its priority: this system has no nice values"
    try:
        for thread in _threads():
            os.setpriority(os.PRIO_PROCESS, thread, nice)
    except PermissionError:
        return (
            f"{who} could not raise its priority to nice {nice} and runs at nice {current_nice()}: that needs "
            f"root or CAP_SYS_NICE, for example `Nice={nice}` in its systemd unit (docs/deploy.md)"
        )
    except ProcessLookupError:  # a thread ended while we went through them: the rest are set
        pass
    return None
