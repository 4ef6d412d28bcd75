"""What the machine is and what else it is doing while a benchmark times something."""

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


def cpu_description(cpuinfo: str | None = None) -> str | None:
    """The CPU's model, core count and widest vector instructions, e.g. ``AMD EPYC, 2 cores,
    AVX-512 with BF16`` (Linux ``/proc/cpuinfo``; None elsewhere). Timings here differ ≈ 2×
    between an AVX2 and an AVX-512 machine of the same core count, so a table says which."""
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo") as f:
                cpuinfo = f.read()
        except OSError:
            return None
    model, flags = None, set()
    for line in cpuinfo.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model is None:
            model = value.strip()
        elif key in ("flags", "Features") and not flags:
            flags = set(value.split())
    if model is None and not flags:
        return None
    if "avx512f" in flags:
        vector = "AVX-512" + (" with BF16" if "avx512_bf16" in flags or "amx_bf16" in flags
                              else "")
    elif "avx2" in flags:
        vector = "AVX2"
    else:
        vector = None
    parts = [model or "unknown model", f"{os.cpu_count()} cores"] + ([vector] if vector else [])
    return ", ".join(parts)
