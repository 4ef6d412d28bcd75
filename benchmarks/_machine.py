"""What else the machine is doing while a benchmark times something (what it is:
``miscgrasp_drake.machine``)."""

from __future__ import annotations

import os
import time


def busy_cores(seconds: float = 1.0) -> float | None:
    """Cores the machine kept busy over the next ``seconds`` (Linux ``/proc/stat``; None
    elsewhere): what other jobs take from a timing run right now, which the load average
    (a minute's decaying mean, counting stopped jobs' recent past) does not say."""
    def sample():
        with open("/proc/stat") as f:
            fields = [float(v) for v in f.readline().split()[1:]]
        return sum(fields), fields[3] + fields[4]  # total, idle + iowait

    try:
        total0, idle0 = sample()
        time.sleep(seconds)
        total1, idle1 = sample()
    except (OSError, ValueError, IndexError):
        return None
    return (1 - (idle1 - idle0) / max(total1 - total0, 1e-9)) * (os.cpu_count() or 1)


def busy_cores_note(busy: float | None) -> str:
    """The sentence a results file gives about other work on the cores."""
    if busy is None:
        return "other work on the cores: not measured (no /proc/stat)"
    return (f"other work kept {busy:.1f} of {os.cpu_count()} cores busy when timing began "
            "(/proc/stat over one second; the cores are shared, so times above the idle ones "
            "carry that load)")
