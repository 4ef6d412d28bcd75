"""Worker processes that are replaced after a number of tasks, for pydrake's leak.

Data generation (``datagen.runner``, ``datagen.compact``) and the clutter-removal benchmark
(``evaluation.clutter_removal``) build one Drake world per scene or round; both run them here.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import ctypes
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Iterable, Iterator

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to kill this process when its parent dies, however the parent dies
    (``kill -9`` included): a killed benchmark or generator leaves no worker behind that
    goes on writing rounds or scenes. Linux only (elsewhere: nothing)."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)


def _init_worker(parent_pid: int, initializer, initargs: tuple) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def resident_mb() -> float | None:
    """This process's resident memory in MB (Linux ``/proc``; elsewhere None)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return None


def _measured(fn, *args):
    """``fn(*args)`` and the worker's resident memory after it (MB or None)."""
    return fn(*args), resident_mb()


class RecyclingPool:
    """Runs ``fn(*args)`` tasks on ``workers`` spawned processes; after ``worker_tasks``
    tasks a worker (0: never), or as soon as a worker's resident memory after a task passes
    ``max_rss_mb`` (None: no limit), the processes are replaced by fresh ones.

    Why: pydrake 1.51 keeps every Diagram that holds a Python ``LeafSystem`` alive for good —
    the C++ system holds its Python object, which the garbage collector cannot see
    (drake#22515, drake#23161). Each scene's world (plant, scene graph, VTK renderer, the
    gripper controller) stays in memory: measured 5–11 MB a scene, 9 GB in a 2,000-scene
    rebuild. A fresh process every few hundred scenes bounds it, and the labels do not change
    (each scene is seeded alone). Not ``ProcessPoolExecutor(max_tasks_per_child=…)``: on
    Python 3.11 it hangs when the first worker retires (CPython gh-115634). Tasks wait here,
    not in the executor, so that a retiring set of processes can drain before the next one
    starts (the machine never runs more than ``workers`` tasks). Workers die with the
    process that started them (``die_with_parent``). The memory limit is for tasks whose
    leak varies: a round with EGAD's meshes keeps ~10× a procedural round's memory, so a
    task count that suits one set lets another grow to gigabytes.
    """

    def __init__(self, fn, workers: int, worker_tasks: int, *, initializer=None,
                 initargs: tuple = (), max_rss_mb: float | None = None):
        self.fn, self.workers = fn, workers
        self.initializer, self.initargs = initializer, initargs
        self.per_executor = workers * worker_tasks if worker_tasks else None
        self.max_rss_mb = max_rss_mb
        self.retiring = False  # a worker passed max_rss_mb: replace the set when it drains
        self.backlog: collections.deque = collections.deque()
        self.running: set = set()
        self.executor: cf.ProcessPoolExecutor | None = None
        self.started = 0

    def __len__(self) -> int:
        return len(self.backlog) + len(self.running)

    def submit(self, *args) -> None:
        self.backlog.append(args)
        self._top_up()

    def wait(self) -> list:
        """Blocks until at least one task is done; returns the results of those done (the
        first task among them that raised raises here)."""
        done, _ = cf.wait(self.running, return_when=cf.FIRST_COMPLETED)
        self.running -= done
        results = []
        for f in done:
            result, rss = f.result()
            results.append(result)
            if self.max_rss_mb is not None and rss is not None and rss > self.max_rss_mb:
                self.retiring = True
        self._top_up()
        return results

    def _top_up(self) -> None:
        while self.backlog and len(self.running) < self.workers:
            if self.executor is None or self.retiring or (self.per_executor and
                                                          self.started >= self.per_executor):
                if self.running:
                    return  # the retiring processes finish their tasks first
                if self.executor is not None:
                    self.executor.shutdown()
                self.retiring = False
                self.executor = cf.ProcessPoolExecutor(
                    self.workers, mp_context=mp.get_context("spawn"),
                    initializer=_init_worker,
                    initargs=(os.getpid(), self.initializer, self.initargs))
                self.started = 0
            self.running.add(self.executor.submit(_measured, self.fn, *self.backlog.popleft()))
            self.started += 1

    def map_unordered(self, tasks: Iterable[tuple]) -> Iterator:
        """``fn(*args)`` of every ``args`` in ``tasks``, in the order they finish; the pool is
        closed at the end, or when the first task raises (its exception is raised here)."""
        try:
            for args in tasks:
                self.submit(*args)
            while len(self):
                yield from self.wait()
        finally:
            self.close()

    def close(self) -> None:
        self.backlog.clear()
        for f in self.running:
            f.cancel()
        if self.executor is not None:
            self.executor.shutdown(cancel_futures=True)


def runs_in_process(workers: int, worker_tasks: int, tasks: int) -> bool:
    """Whether ``tasks`` tasks run in this process: one worker, and few enough tasks that
    the leak stays small (tests and short runs keep in-process tracebacks and monkeypatches)."""
    return workers == 1 and (worker_tasks == 0 or tasks <= worker_tasks)
