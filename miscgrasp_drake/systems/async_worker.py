"""A background worker for slow, pure computations whose results a Drake system applies as
state (``systems/async_perception.py``): the drivers' tick never waits for them.

Jobs run one at a time, in submission order, on one daemon thread. A job is a pure function
of its arguments, so the system that submits it can keep only the job's id in its Context
and still be deterministic: *when* a result enters the diagram is the system's decision
(a fixed simulated latency in simulation, "as soon as done" on hardware), never the thread's.
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

logger = logging.getLogger(__name__)


class AsyncWorker:
    """One worker thread; results fetched by job id.

    Args:
        name: the thread's name (shown by debuggers and ``threading.enumerate``).
        keep: finished results kept for fetching (the oldest are dropped first); a result
            can be fetched more than once (cloned Contexts holding the same job id).
    """

    def __init__(self, name: str = "async-worker", *, keep: int = 8):
        self._pool: ThreadPoolExecutor | None = None
        self._name = name
        self._keep = keep
        self._futures: OrderedDict[int, Future] = OrderedDict()
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def submit(self, fn: Callable, *args) -> int:
        """Queues ``fn(*args)``; returns its job id (a positive int)."""
        with self._lock:
            if self._pool is None:  # started lazily: building a diagram starts no thread
                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=self._name)
            job = next(self._ids)
            self._futures[job] = self._pool.submit(fn, *args)
            while len(self._futures) > self._keep:
                self._futures.popitem(last=False)
            return job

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
