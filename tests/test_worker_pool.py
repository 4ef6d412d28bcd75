"""``worker_pool.RecyclingPool``: processes replaced after a number of tasks, each set
initialised as the benchmark's workers are (their torch threads)."""

import os

from miscgrasp_drake.worker_pool import RecyclingPool

_SETTING = {"threads": None}


def _set(threads: int) -> None:
    _SETTING["threads"] = threads


def _task(i: int) -> tuple[int, int, int | None]:
    return i, os.getpid(), _SETTING["threads"]


def _run(pool: RecyclingPool, tasks: int) -> list[tuple]:
    return sorted(pool.map_unordered((i,) for i in range(tasks)))


def test_every_process_set_runs_the_initializer_and_no_more_tasks_than_allowed():
    results = _run(RecyclingPool(_task, 2, 2, initializer=_set, initargs=(3,)), 7)
    assert [i for i, _, _ in results] == list(range(7))  # every task once
    assert {t for _, _, t in results} == {3}  # each fresh process was initialised
    per_process: dict[int, int] = {}
    for _, pid, _ in results:
        per_process[pid] = per_process.get(pid, 0) + 1
    # 2 workers × 2 tasks: a process set runs at most 4 tasks (the executor may hand them all
    # to one of its processes), so 7 tasks need a second set; the parent runs none.
    assert os.getpid() not in per_process and len(per_process) >= 2
    assert max(per_process.values()) <= 4


def test_one_worker_is_replaced_after_its_budget_and_zero_means_never():
    pids = [pid for _, pid, _ in _run(RecyclingPool(_task, 1, 2), 4)]
    assert len(set(pids)) == 2 and pids.count(pids[0]) == 2  # 4 tasks, 2 a process
    assert len({pid for _, pid, _ in _run(RecyclingPool(_task, 1, 0), 5)}) == 1


_PARENT = """
import sys, time
sys.path.insert(0, {tests!r})
from test_worker_pool import _sleep_and_report
from miscgrasp_drake.worker_pool import RecyclingPool
for _ in RecyclingPool(_sleep_and_report, 2, 0).map_unordered([({d!r},), ({d!r},)]):
    pass
"""


def _sleep_and_report(folder: str) -> None:
    import pathlib
    import time

    pathlib.Path(folder, str(os.getpid())).write_text("")
    time.sleep(120)


def test_workers_die_when_their_parent_is_killed(tmp_path):
    """kill -9 of a run with --workers 2 leaves no worker alive (they would go on writing)."""
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    code = _PARENT.format(tests=str(Path(__file__).parent), d=str(tmp_path))
    parent = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.time() + 60
    while len(list(tmp_path.iterdir())) < 2 and time.time() < deadline:
        time.sleep(0.2)
    workers = [int(p.name) for p in tmp_path.iterdir()]
    assert len(workers) == 2, "the workers did not start"
    parent.send_signal(signal.SIGKILL)
    parent.wait()

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as f:  # a zombie waiting for its reaper is dead
            return f.read().split()[2] != "Z"

    deadline = time.time() + 10
    while any(alive(p) for p in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in workers)


_HELD: list = []


def _footprint() -> float:
    from miscgrasp_drake.worker_pool import resident_mb

    return resident_mb()


def _grow(i: int, mb: int) -> tuple[int, int]:
    _HELD.append(bytearray(mb * 2**20))  # kept, as pydrake keeps each round's world
    return i, os.getpid()


def test_a_worker_past_the_memory_limit_is_replaced_before_its_task_budget():
    from miscgrasp_drake.worker_pool import resident_mb

    assert resident_mb() is not None  # Linux: the limit is live where CI runs
    base = max(RecyclingPool(_footprint, 1, 0).map_unordered([()]))  # a fresh worker's
    # Each task keeps 64 MB; with the limit at 100 MB above a fresh worker's footprint no
    # process may run more than 2 tasks, though the task budget would allow 6.
    pool = RecyclingPool(_grow, 1, 6, max_rss_mb=base + 100)
    results = sorted(pool.map_unordered((i, 64) for i in range(6)))
    per_process: dict[int, int] = {}
    for _, pid in results:
        per_process[pid] = per_process.get(pid, 0) + 1
    assert [i for i, _ in results] == list(range(6))
    assert max(per_process.values()) <= 2 and len(per_process) >= 3, per_process
    # without the limit one process runs them all
    assert len({pid for _, pid in RecyclingPool(_grow, 1, 6).map_unordered(
        (i, 1) for i in range(3))}) == 1
