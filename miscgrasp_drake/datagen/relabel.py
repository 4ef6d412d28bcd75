"""A generated dataset's labels under the benchmark's grasp rule.

    miscgrasp dataset relabel data/ap_pile data/benchmark_rule/ap_pile --workers 2

Data generation labels with VGN's generator rule: a grasp whose approach touches anything
fails (``GraspProtocol(allow_approach_contact=False)``). The benchmark runs VGN's clutter
removal, which closes the gripper where the contact stopped the approach and judges the lift
(``evaluation.experiments.benchmark_grasp_protocol``). A replayed sample says 42 % of the
generator's approach-collision negatives succeed that way
(``benchmarks/results/label_rule_probe.md``): labels that call those grasps failures teach a
network to score low what the benchmark would win. This module replays every trialled negative
of the chosen outcomes (default ``collision_approach``) from its settled scene under the
benchmark's rule and writes a dataset view whose labels and outcomes are the replay's.

Pruned negatives (never trialled: the TSDF predicts a collision of the gripper at the grasp
or along its approach) keep their label: replaying them would cost a trial each (≈ 0.45 s;
the shipped data holds 170 k), and most collide at the grasp pose itself, which fails under
either rule.

Each scene's replays go to ``OUT/relabels/<scene_id>.csv`` (atomically); a rerun skips the
scenes it finds, so a killed run resumes, and ``scenes`` bounds how many one call does, so the
work can be split in parts or over machines (copy ``relabels/`` and ``relabel.yaml`` between
them: the record names the source by its labels' SHA-256, so a rebuild of it qualifies). The
view — ``OUT/grasps.csv`` with the replayed rows changed, ``metadata.yaml`` with a
``relabelled`` record, ``scenes/`` linked to the source's files — is written once every scene
is done.
"""

from __future__ import annotations

import csv
import hashlib
import io
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import yaml

from miscgrasp_drake.atomic import atomic_write_text
from miscgrasp_drake.dataset_format import (
    ALL_COLUMNS,
    GRASPS_FILE,
    OUTCOME_CODES,
    DatasetError,
    parse_label_rows,
    read_metadata,
    scene_path,
    write_linked_view,
)

RELABELS_DIR = "relabels"
RELABEL_FILE = "relabel.yaml"
#: The columns of a scene's replay file: the row's index among its scene's rows in
#: ``grasps.csv``, its position (checked when the view is written), the labels before and after.
REPLAY_COLUMNS = ("row", "x", "y", "z", "outcome_before", "outcome", "label")
#: The replay outcome of a trial whose contact simulation diverged: the row keeps its label.
DIVERGED = "diverged"


def replay_grasps(world, scene, rows: Sequence[dict], protocol,
                  rebuild: Callable[[], object] | None = None) -> list:
    """Each row's grasp executed in ``world`` from the settled ``scene`` under ``protocol``;
    the ``TrialResult`` of each, or None where Drake's contact diverged (non-finite poses):
    then ``rebuild()`` makes the world the next rows use (the diverged one keeps NaN in its
    state), and without it the error is raised."""
    from scipy.spatial.transform import Rotation

    from miscgrasp_drake.geometry import Grasp
    from miscgrasp_drake.grasp_protocol import is_physics_failure
    from miscgrasp_drake.sim.trial import execute_grasp

    results = []
    for r in rows:
        R = Rotation.from_quat([float(r[k]) for k in ("qx", "qy", "qz", "qw")]).as_matrix()
        p = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        world.set_object_poses(scene)  # every trial from the settled scene
        try:
            results.append(execute_grasp(world, Grasp(R, p), protocol))
        except RuntimeError as e:
            if rebuild is None or not is_physics_failure(e):
                raise
            results.append(None)
            world = rebuild()
    return results


def _relabel_scene(root: Path, config_dict: dict, scene_id: str, items: list[tuple[int, dict]],
                   objects_root: str | None, target: Path) -> int:
    """Replays ``items`` (row index, row) of one scene under the benchmark's rule into
    ``target``; returns how many became positives."""
    from miscgrasp_drake.datagen.compact import _world_for
    from miscgrasp_drake.datagen.config import DataGenConfig
    from miscgrasp_drake.grasp_protocol import benchmark_grasp_protocol
    from miscgrasp_drake.sim.scene import SceneDescription

    config = DataGenConfig.from_dict(config_dict)
    scene = SceneDescription.load(scene_path(root, scene_id, ".json"))

    def world():
        return _world_for(scene, config, objects_root, renderer=False)[0]

    results = replay_grasps(world(), scene, [r for _, r in items],
                            benchmark_grasp_protocol(True), rebuild=world)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(REPLAY_COLUMNS)
    for (i, r), res in zip(items, results, strict=True):
        # A diverged replay keeps the stored label (its outcome written as "diverged").
        writer.writerow([i, r["x"], r["y"], r["z"], r["outcome"],
                         DIVERGED if res is None else res.outcome.value,
                         r["label"] if res is None else int(res.success)])
    atomic_write_text(target, buf.getvalue())
    return sum(res is not None and res.success for res in results)


def relabel(src: str | Path, out: str | Path, *, outcomes: Sequence[str] = ("collision_approach",),
            objects_root: str | None = None, workers: int = 1, worker_scenes: int | None = None,
            scenes: int | None = None, progress: bool = True) -> dict:
    """Replays ``src``'s trialled negatives of ``outcomes`` under the benchmark's rule into
    ``out`` (see the module's docstring); ``scenes`` replays at most that many scenes not
    done yet. Returns ``{"scenes", "replayed_scenes", "skipped_existing", "remaining",
    "rows", "now_positive", "diverged", "view"}`` (``view``: whether ``out`` holds the
    finished view; ``diverged``: rows whose replay diverged, which keep their label)."""
    from tqdm.auto import tqdm

    from miscgrasp_drake.datagen.config import DataGenConfig
    from miscgrasp_drake.worker_pool import RecyclingPool, runs_in_process

    src, out = Path(src), Path(out)
    if out.resolve() == src.resolve():
        raise DatasetError(f"a relabelled view cannot be written over its dataset ({src})")
    unknown = sorted(set(outcomes) - set(OUTCOME_CODES))
    if unknown or not outcomes or "pruned" in outcomes or "success" in outcomes:
        raise DatasetError("outcomes to replay must be trial failures ("
                           + ", ".join(o for o in OUTCOME_CODES if o not in ("pruned", "success"))
                           + f"); got {', '.join(unknown or outcomes) or 'none'}")
    meta = read_metadata(src)
    if "config" not in meta or "outcome" not in (meta.get("csv_columns") or ALL_COLUMNS):
        raise DatasetError(f"{src} is not a dataset of this package's generator (no config or "
                           f"outcome column in its metadata.yaml)")
    # The source by its labels' bytes, not its path: replays copied to another machine
    # continue there on a rebuild of the same dataset.
    grasps_text = (src / GRASPS_FILE).read_bytes()
    record = {"source_grasps_sha256": hashlib.sha256(grasps_text).hexdigest(),
              "outcomes": sorted(outcomes),
              "rule": "benchmark (VGN's clutter removal: a touched approach closes the gripper)"}
    held = out / RELABEL_FILE
    if held.is_file():
        before = yaml.safe_load(held.read_text()) or {}
        if {k: before.get(k) for k in record} != record:
            raise DatasetError(f"{out} holds a relabelling of another dataset or outcomes "
                               f"({before}); use another folder")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(held, yaml.safe_dump(record, sort_keys=False))
    rows = parse_label_rows(grasps_text.decode(), src / GRASPS_FILE)
    by_scene: dict[str, list[tuple[int, dict]]] = {}
    index: dict[str, int] = {}
    for r in rows:
        i = index[r["scene_id"]] = index.get(r["scene_id"], -1) + 1
        if int(r["label"]) == 0 and r["outcome"] in outcomes:
            by_scene.setdefault(r["scene_id"], []).append((i, r))
    (out / RELABELS_DIR).mkdir(exist_ok=True)
    todo = [(sid, items) for sid, items in sorted(by_scene.items())
            if not (out / RELABELS_DIR / f"{sid}.csv").is_file()]
    existing = len(by_scene) - len(todo)
    if scenes is not None:
        todo = todo[:scenes]
    if worker_scenes is None:
        worker_scenes = DataGenConfig.worker_scenes
    tasks = [(src, meta["config"], sid, items, objects_root, out / RELABELS_DIR / f"{sid}.csv")
             for sid, items in todo]
    bar = tqdm(total=len(by_scene), initial=existing, desc=f"relabel {src.name}",
               disable=not progress, unit="scene")
    with bar:
        if runs_in_process(workers, worker_scenes, len(tasks)):
            for t in tasks:
                _relabel_scene(*t)
                bar.update(1)
        else:
            for _ in RecyclingPool(_relabel_scene, workers, worker_scenes).map_unordered(tasks):
                bar.update(1)
    remaining = len(by_scene) - existing - len(tasks)
    result = {"scenes": len(by_scene), "replayed_scenes": len(tasks),
              "skipped_existing": existing, "remaining": remaining,
              "rows": sum(len(v) for v in by_scene.values()), "now_positive": None,
              "diverged": None, "view": False}
    if remaining == 0:
        result["now_positive"], result["diverged"] = _write_relabelled_view(
            src, out, meta, rows, by_scene, record)
        result["view"] = True
    return result


def _write_relabelled_view(src: Path, out: Path, meta: dict, rows: list[dict],
                           by_scene: dict[str, list[tuple[int, dict]]], record: dict
                           ) -> tuple[int, int]:
    """``out``'s ``grasps.csv`` and ``metadata.yaml`` from the replay files; returns the rows
    that became positives and those whose replay diverged (they keep their label)."""
    replaced: dict[tuple[str, int], dict] = {}
    diverged = 0
    for sid, items in by_scene.items():
        path = out / RELABELS_DIR / f"{sid}.csv"
        with open(path, newline="") as f:
            replays = {int(r["row"]): r for r in csv.DictReader(f)}
        for i, row in items:
            rep = replays.get(i)
            if rep is None or not np.allclose([float(rep[k]) for k in "xyz"],
                                              [float(row[k]) for k in "xyz"], atol=1e-6):
                raise DatasetError(f"{path} does not match {src}/{GRASPS_FILE} (row {i} of "
                                   f"{sid}): the source changed since; delete {out}")
            if rep["outcome"] == DIVERGED:
                diverged += 1
            else:
                replaced[(sid, i)] = {**row, "label": int(rep["label"]),
                                      "outcome": rep["outcome"]}
    index: dict[str, int] = {}
    new_rows = []
    for r in rows:
        i = index[r["scene_id"]] = index.get(r["scene_id"], -1) + 1
        new_rows.append(replaced.get((r["scene_id"], i), r))
    now_positive = sum(int(r["label"]) for r in replaced.values())
    write_linked_view(src, out, new_rows, set(index),
                      meta={**meta, "relabelled": {**record, "rows": len(replaced) + diverged,
                                                   "now_positive": now_positive,
                                                   "diverged_kept": diverged}})
    return now_positive, diverged
