"""A background worker for slow, pure computations whose results a Drake system applies as
state (``systems/async_perception.py``): the drivers' tick never waits for them.

Jobs run one at a time, in submission order, on one daemon thread or in one child process.
A job is a pure function of its arguments, so the system that submits it can keep only the
job's id in its Context and still be deterministic: *when* a result enters the diagram is
the system's decision (a fixed simulated latency in simulation, "as soon as done" on
hardware), never the worker's.

Thread or process: a thread shares the interpreter lock with the diagram, and Open3D's
TSDF integration and PyTorch's inference hold it for 100–300 ms at a time (measured here:
a thread that wakes every 2 ms waited up to 122 ms while Open3D fused six views, 289 ms
with the torch backend), so the drivers' tick waits too. A child process (``spawn``) has its
own interpreter: the tick never waits for it. Its job function and arguments must be
picklable; ``setup(*setup_args)`` runs once in the child first (e.g. to unpickle a network
once, not with every job).

Scheduling: a worker's jobs run at the normal policy (SCHED_OTHER) even when the diagram's
thread runs at real-time priority (``miscgrasp_drake.realtime``): the worker thread and the
child drop it before anything else (``drop_realtime_priority``), so a long job can neither
starve the OS nor, in a thread, outrank the drivers' ticks it runs beside.
"""

from __future__ import annotations

import itertools
import logging
import multiprocessing
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor

from miscgrasp_drake.realtime import drop_realtime_priority

logger = logging.getLogger(__name__)


def _process_initializer(setup: Callable | None, args: tuple) -> None:
    # The child of a real-time parent: SCHED_RESET_ON_FORK already gave it SCHED_OTHER;
    # this also covers a parent that set its policy without that flag.
    drop_realtime_priority()
    if setup is not None:
        setup(*args)


class AsyncWorker:
    """One worker thread (or child process); results fetched by job id.

    Args:
        name: the thread's name (shown by debuggers and ``threading.enumerate``).
        keep: finished results kept for fetching (the oldest are dropped first); a result
            can be fetched more than once (cloned Contexts holding the same job id).
        process: run the jobs in one child process instead of a thread.
        setup, setup_args: with ``process``, called once in the child before its first job.
    """

    def __init__(self, name: str = "async-worker", *, keep: int = 8, process: bool = False,
                 setup: Callable | None = None, setup_args: tuple = ()):
        self._pool: Executor | None = None
        self._name = name
        self._keep = keep
        self._process = process
        self._setup = (setup, tuple(setup_args))
        self._futures: OrderedDict[int, Future] = OrderedDict()
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def submit(self, fn: Callable, *args) -> int:
        """Queues ``fn(*args)``; returns its job id (a positive int)."""
        with self._lock:
            if self._pool is None:  # started lazily: building a diagram starts no worker
                self._pool = self._start()
            job = next(self._ids)
            self._futures[job] = self._pool.submit(fn, *args)
            while len(self._futures) > self._keep:
                self._futures.popitem(last=False)
            return job

    @property
    def process(self) -> bool:
        """Whether the jobs run in a child process."""
        return self._process

    def _start(self) -> Executor:
        if not self._process:
            return ThreadPoolExecutor(max_workers=1, thread_name_prefix=self._name,
                                      initializer=drop_realtime_priority)
        # spawn, not fork: the parent runs threads (drivers' pollers, Meshcat) that a fork
        # would copy mid-state.
        return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_process_initializer, initargs=self._setup)

    def warm_up(self) -> None:
        """Starts the worker now (a child process takes seconds to import its libraries):
        call it where waiting is harmless, e.g. at the start of a scan."""
        with self._lock:
            if self._pool is None:
                self._pool = self._start()
                if self._process:
                    self._pool.submit(int)  # makes the pool spawn its child now

    def _future(self, job: int) -> Future:
        with self._lock:
            future = self._futures.get(job)
        if future is None:
            raise KeyError(f"AsyncWorker {self._name}: no job {job} (dropped or never "
                           f"submitted to this worker)")
        return future

    def done(self, job: int) -> bool:
        """Whether job ``job`` has finished (successfully or not)."""
        return self._future(job).done()

    def result(self, job: int, timeout: float | None = None):
        """The job's result, waiting up to ``timeout`` s (None: as long as it takes); the
        job's own exception is raised here."""
        return self._future(job).result(timeout)

    def close(self) -> None:
        """Lets queued jobs finish and stops the thread."""
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True)
