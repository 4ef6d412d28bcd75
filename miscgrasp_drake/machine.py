"""What machine this process runs on: its CPU's model and vector instructions, and the
versions of the libraries whose numbers decide a simulated round.

Results depend on it: the same code trains and detects ≈ 2× faster on an AVX-512 CPU than
on an AVX2 one of the same core count, and a pile that settles on one may fail to settle
on the other (the benchmark then rebuilds that scene from a derived seed), so benchmark runs
record it (``machine_record``) and results tables name it (``cpu_description``).
"""

from __future__ import annotations

import os
import platform
from importlib import metadata

#: this package and the libraries whose arithmetic a round's outcome rests on
LIBRARIES = ("miscgrasp_drake", "drake", "torch", "open3d", "numpy")


def _cpuinfo() -> str | None:
    try:
        with open("/proc/cpuinfo") as f:
            return f.read()
    except OSError:
        return None


def cpu_model_and_flags(cpuinfo: str | None = None) -> tuple[str | None, set[str]]:
    """The first ``model name`` and ``flags`` (``Features`` on ARM) of ``/proc/cpuinfo``
    (or of the text given); (None, set()) where neither can be read."""
    cpuinfo = _cpuinfo() if cpuinfo is None else cpuinfo
    model, flags = None, set()
    for line in (cpuinfo or "").splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model is None:
            model = value.strip()
        elif key in ("flags", "Features") and not flags:
            flags = set(value.split())
    return model, flags


def _native_bf16(flags: set[str]) -> bool:
    return "avx512_bf16" in flags or "amx_bf16" in flags


def cpu_has_native_bf16(cpuinfo: str | None = None) -> bool:
    """Whether this CPU computes bfloat16 in hardware (AVX512_BF16 or AMX), where oneDNN's
    bfloat16 convolutions beat float32 ones (False where it cannot be read)."""
    return _native_bf16(cpu_model_and_flags(cpuinfo)[1])


def cpu_description(cpuinfo: str | None = None) -> str | None:
    """The CPU's model, core count and widest vector instructions, e.g. ``AMD EPYC, 2 cores,
    AVX-512 with BF16`` (Linux ``/proc/cpuinfo``; None elsewhere)."""
    model, flags = cpu_model_and_flags(cpuinfo)
    if model is None and not flags:
        return None
    if "avx512f" in flags:
        vector = "AVX-512" + (" with BF16" if _native_bf16(flags) else "")
    elif "avx2" in flags:
        vector = "AVX2"
    else:
        vector = None
    parts = [model or "unknown model", f"{os.cpu_count()} cores"] + ([vector] if vector else [])
    return ", ".join(parts)


def machine_record() -> dict:
    """This machine as a run records it: CPU, architecture, Python and library versions."""
    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"cpu": cpu_description() or platform.processor() or None,
            "architecture": platform.machine(), "python": platform.python_version(),
            **versions}
