"""Runs a data-generation job: schedules scenes on local processes or Ray, writes, resumes.

Scheduling: scene indices are submitted in increasing order, never more than
``num_scenes − done`` at a time; a skipped scene frees its slot for the next index. The
finished dataset is therefore always the first ``num_scenes`` indices that did not fail,
whatever the worker count, and a rerun after a kill picks up exactly where it stopped.
"""

from __future__ import annotations

import dataclasses as dc
import logging
import time
from pathlib import Path

from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.pipeline import SceneResult, generate_scene
from miscgrasp_drake.datagen.storage import DatasetWriter
from miscgrasp_drake.errors import InputValueError, UserError
from miscgrasp_drake.worker_pool import RecyclingPool, runs_in_process

logger = logging.getLogger(__name__)

#: A run stops when this many scenes in a row fail: a scene fails for physics now and then
#: (none in 117 scenes of the shipped data), but a streak means no scene can be built (an
#: object set whose meshes are all rejected) and would otherwise never end.
MAX_CONSECUTIVE_FAILURES = 20


class DataGenStalledError(UserError, RuntimeError):
    """``MAX_CONSECUTIVE_FAILURES`` scenes in a row failed; the message says why."""


def check_object_sets(config: DataGenConfig) -> None:
    """Each of ``config.object_sets`` names a known set or a folder with objects (checked
    before any work; the objects themselves are imported by the scenes)."""
    from miscgrasp_drake.objects.registry import PROCEDURAL, load_object_set

    for name in config.object_sets:
        if name == PROCEDURAL:
            continue
        try:
            load_object_set(name, root=config.objects_root)
        except UserError as e:
            raise InputValueError(f"object_sets: {e}", field="object_sets") from e


@dc.dataclass
class RunSummary:
    """Totals of the whole dataset (``counts``) and of this invocation's throughput."""

    counts: dict
    new_scenes: int
    new_labels: int
    new_trials: int
    wall_s: float

    @property
    def scenes_per_s(self) -> float:
        return self.new_scenes / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def labels_per_s(self) -> float:
        return self.new_labels / self.wall_s if self.wall_s > 0 else 0.0

    def text(self) -> str:
        c = self.counts
        g = max(c.get("grasps", 0), 1)
        return (f"{c.get('scenes', 0)} scenes ({c.get('skipped', 0)} skipped), "
                f"{c.get('grasps', 0)} labels: {c.get('positives', 0)} positive / "
                f"{c.get('negatives', 0)} negative, {c.get('power', 0)} power / "
                f"{c.get('pinch', 0)} pinch; pruned {c.get('pruned', 0)} of "
                f"{c.get('candidates', 0)} candidates "
                f"({c.get('pruned', 0) / max(c.get('candidates', 0), 1):.0%}), "
                f"{c.get('trials', 0) / g:.2f} trials per label, "
                f"{c.get('trials', 0) / max(c.get('positives', 0), 1):.1f} per positive. "
                f"This run: {self.new_scenes} scenes in {self.wall_s:.0f} s "
                f"({self.scenes_per_s:.3f} scenes/s, {self.labels_per_s:.2f} labels/s)")


class _InProcess:
    """Runs scenes one at a time in this process (workers=1)."""

    def __init__(self, config):
        self.config, self.queue = config, []

    def submit(self, index: int) -> None:
        self.queue.append(index)

    def next_result(self) -> SceneResult:
        return generate_scene(self.config, self.queue.pop(0))

    def close(self) -> None:
        pass


class _ProcessPool:
    """Spawned worker processes (``RecyclingPool``); each builds its own worlds and is
    replaced after ``config.worker_scenes`` scenes."""

    def __init__(self, config, workers: int):
        self.config = config
        self.pool = RecyclingPool(generate_scene, workers, config.worker_scenes)
        self.ready: list = []

    def submit(self, index: int) -> None:
        self.pool.submit(self.config, index)

    def next_result(self) -> SceneResult:
        if not self.ready:
            self.ready.extend(self.pool.wait())
        result = min(self.ready, key=lambda r: r.index)  # deterministic among simultaneous
        self.ready.remove(result)
        return result

    def close(self) -> None:
        self.pool.close()


class _RayPool:
    """The same scenes as Ray tasks (``address="local"`` starts a local cluster)."""

    def __init__(self, config, address: str, workers: int):
        import ray

        self.ray, self.config = ray, config
        if not ray.is_initialized():
            if address == "local":
                ray.init(num_cpus=max(1, workers), include_dashboard=False,
                         log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        # max_calls: a Ray worker is recycled like a local one (see RecyclingPool).
        self.remote = ray.remote(max_calls=config.worker_scenes)(generate_scene)
        self.pending: list = []

    def submit(self, index: int) -> None:
        self.pending.append(self.remote.remote(self.config, index))

    def next_result(self) -> SceneResult:
        (ready,), self.pending = self.ray.wait(self.pending, num_returns=1)
        return self.ray.get(ready)

    def close(self) -> None:
        for ref in self.pending:
            self.ray.cancel(ref, force=True)


def _make_pool(config: DataGenConfig, scenes: int):
    """The pool that runs ``scenes`` more scenes of ``config``."""
    if config.ray_address:
        return _RayPool(config, config.ray_address, config.workers)
    if runs_in_process(config.workers, config.worker_scenes, scenes):
        return _InProcess(config)
    return _ProcessPool(config, config.workers)


def run(config: DataGenConfig, out_dir: str | Path) -> RunSummary:
    """Generates (or completes) the dataset of ``config`` in ``out_dir``."""
    from tqdm.auto import tqdm

    check_object_sets(config)
    writer = DatasetWriter(out_dir, config)
    done = writer.done()
    n_ok = sum(done.values())
    target = config.num_scenes
    t0 = time.perf_counter()
    new_scenes = new_labels = new_trials = 0
    pool = _make_pool(config, max(target - n_ok, 0))
    in_flight = 0
    next_index = 0
    last_merge = time.monotonic()
    bar = tqdm(total=target, initial=min(n_ok, target), unit="scene", desc=Path(out_dir).name,
               disable=not config.progress, dynamic_ncols=True)
    # Failed scenes are written when a later scene succeeds (or the run ends): a run stopped
    # by a streak of failures leaves no marker of them, so a rerun after the fix retries them.
    streak: list[SceneResult] = []
    # Indices below the highest finished one that hold no marker are gaps: scenes skipped
    # by an earlier run whose markers a compact set did not carry. Retrying one that fails
    # again confirms the old skip; it is not a sign that no scene can be built, so it is
    # recorded at once and never joins the streak (20 such gaps stopped a resumed run).
    frontier = max(done, default=-1)
    stalled = False
    try:
        while True:
            while n_ok + in_flight < target:
                while next_index in done:
                    next_index += 1
                pool.submit(next_index)
                next_index += 1
                in_flight += 1
            if in_flight == 0:
                break
            result = pool.next_result()
            in_flight -= 1
            done[result.index] = result.ok
            if not result.ok and result.index < frontier:
                writer.write(result)
                continue
            if not result.ok:
                streak.append(result)
                if len(streak) >= MAX_CONSECUTIVE_FAILURES:
                    stalled = True
                    break
                continue
            for r in streak:
                writer.write(r)
            streak.clear()
            writer.write(result)
            n_ok += 1
            new_scenes += 1
            new_labels += len(result.rows)
            new_trials += result.stats.get("trials", 0)
            bar.update(1)
            dt = time.perf_counter() - t0
            bar.set_postfix_str(f"{new_scenes / dt:.3f} scenes/s, {new_labels / dt:.2f} labels/s")
            if time.monotonic() - last_merge > config.merge_every_s:
                writer.merge()
                last_merge = time.monotonic()
    finally:
        bar.close()
        pool.close()
        if not stalled:
            for r in streak:
                writer.write(r)
        counts = writer.merge()
    summary = RunSummary(counts, new_scenes, new_labels, new_trials, time.perf_counter() - t0)
    if stalled:
        reasons = sorted({r.reason[:200] for r in streak})
        raise DataGenStalledError(
            f"{out_dir}: stopped after {len(streak)} scenes in a row failed ({counts['scenes']} "
            f"of {target} done); {'reason' if len(reasons) == 1 else 'reasons'}: "
            f"{'; '.join(reasons[:3])}")
    logger.info("%s: %s", out_dir, summary.text())
    return summary
