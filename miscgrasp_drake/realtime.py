"""Real-time scheduling (``SCHED_FIFO``) of the thread that runs the drivers' diagram.

A robot host runs its RTDE control thread at real-time priority (ur_rtde's
``RTDEControlInterface`` takes an ``rt_priority`` and uses ``SCHED_FIFO``): on a loaded
machine the scheduler otherwise leaves a ready thread waiting behind other processes, and
the UR driver's ticks (8 ms apart at 125 Hz) stop for longer than its 50 ms host watchdog
(``benchmarks/results/tick_gaps.md``). ``Ur5RtdeDriver.realtime_priority`` asks for it;
``realtime_scheduling`` applies it around a run::

    with realtime_scheduling(80, option="model_drivers.ur5.realtime_priority"):
        simulator.AdvanceTo(t)

Linux schedules threads, not processes: ``os.sched_setscheduler(0, ...)`` sets the policy of
the *calling* thread only; threads that exist already keep theirs. The policy is set with
``SCHED_RESET_ON_FORK``, so every thread and process started from that thread afterwards
(the perception worker thread, the ``spawn`` child of ``AsyncPerception``, a library's
thread pool) starts at ``SCHED_OTHER``: a busy real-time child could starve the machine (the
kernel's real-time throttling leaves the others only 5 % of a core), and nothing but the
diagram's own events needs the priority. ``drop_realtime_priority`` resets a worker
explicitly as well (``systems/async_worker.py``), whoever started it.

stdlib only.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from miscgrasp_drake.errors import InputValueError, check_range

logger = logging.getLogger(__name__)

#: Linux's SCHED_FIFO priorities are 1–99; 0 means "leave the scheduling alone".
MAX_PRIORITY = 99

_REALTIME = tuple(getattr(os, p) for p in ("SCHED_FIFO", "SCHED_RR") if hasattr(os, p))
_RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)


def check_priority(name: str, value) -> int:
    """``value`` if it is an integer in [0, 99], else a one-line ``InputValueError`` naming
    ``name`` (a dotted scenario field)."""
    try:
        return check_range(name, value, lo=0, hi=MAX_PRIORITY, integer=True, field=name)
    except InputValueError as e:
        raise InputValueError(f"{e} (0: normal scheduling, 1–{MAX_PRIORITY}: SCHED_FIFO at "
                              f"that priority)", field=name) from None


def policy_name(tid: int = 0) -> str:
    """The scheduling policy of thread (or process) ``tid`` (0: the calling thread), e.g.
    ``"SCHED_OTHER"`` or ``"SCHED_FIFO 80"``; ``"unknown"`` where the OS cannot say."""
    try:
        policy = os.sched_getscheduler(tid) & ~_RESET_ON_FORK
        priority = os.sched_getparam(tid).sched_priority
    except (AttributeError, OSError):
        return "unknown"
    names = {getattr(os, n): n for n in ("SCHED_OTHER", "SCHED_BATCH", "SCHED_IDLE",
                                         "SCHED_FIFO", "SCHED_RR") if hasattr(os, n)}
    name = names.get(policy, f"policy {policy}")
    return f"{name} {priority}" if policy in _REALTIME else name


def is_realtime(tid: int = 0) -> bool:
    """Whether thread ``tid`` (0: the calling thread) runs SCHED_FIFO or SCHED_RR."""
    try:
        return os.sched_getscheduler(tid) & ~_RESET_ON_FORK in _REALTIME
    except (AttributeError, OSError):
        return False


def drop_realtime_priority() -> None:
    """Puts the calling thread back to SCHED_OTHER if it runs at real-time priority (always
    permitted: lowering needs no privilege). Workers call it first: their jobs are long and
    must not starve the OS or the diagram (``AsyncWorker``)."""
    if is_realtime():
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


@contextmanager
def realtime_scheduling(priority: int, *, option: str = "realtime_priority") -> Iterator[bool]:
    """Runs the calling thread at ``SCHED_FIFO`` ``priority`` inside the block, then restores
    its policy; yields whether the priority was applied.

    ``priority`` 0 leaves the scheduling alone. If the OS refuses (no ``CAP_SYS_NICE``, an
    ``rtprio`` limit below ``priority``), one warning line names ``option`` and how to grant
    it, and the block runs at the normal policy.
    """
    check_priority(option, priority)
    if priority == 0:
        yield False
        return
    if not hasattr(os, "sched_setscheduler"):
        logger.warning("%s %d: this OS has no sched_setscheduler; running at normal "
                       "scheduling", option, priority)
        yield False
        return
    previous = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | _RESET_ON_FORK, os.sched_param(priority))
    except PermissionError as e:
        logger.warning("%s %d: SCHED_FIFO refused (%s); running at normal scheduling. Grant "
                       "it with CAP_SYS_NICE (e.g. setcap cap_sys_nice+ep on the Python "
                       "binary, or --cap-add SYS_NICE for a container) or an rtprio limit "
                       "≥ %d (limits.conf: '<user> - rtprio %d'), or set %s: 0",
                       option, priority, e.strerror or e, priority, priority, option)
        yield False
        return
    logger.info("%s: the diagram's thread runs %s (threads and processes it starts: "
                "SCHED_OTHER)", option, policy_name())
    try:
        yield True
    finally:
        os.sched_setscheduler(0, *previous)
