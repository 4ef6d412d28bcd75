"""The compact dataset: scene descriptions + labels, from which every volume is rebuilt.

A generated dataset (``storage.DatasetWriter``) stores per scene a ``.npz`` with the TSDF,
depth images and occupancy samples — about 0.2–0.5 MB a scene, too much for git at paper
scale. What determines all of it is small: the objects (set, name, scale) with their settled
poses, the camera rig (poses and intrinsics) and the data-generation config. The compact
form keeps exactly that plus the labels (file names and versions: ``dataset_format``):

* ``COMPACT_DIR/metadata.yaml`` — the source dataset's metadata (config, counts, format)
  with ``compact_format_version``;
* ``COMPACT_DIR/scenes.jsonl.gz`` — one JSON line per scene: ``scene_id``, ``index``,
  ``seed``, the ``SceneDescription`` and the rig (``X_TC`` 4×4 per view, intrinsics);
* ``COMPACT_DIR/grasps.csv.gz`` — the labels, every column of ``grasps.csv``.

The metadata's ``skipped`` lists the scene indices the generator skipped (misbehaving
physics: index, scene id, seed, reason), so that a rebuilt folder grows after them instead
of retrying each one.

:func:`rebuild` turns it back into the full layout that training reads (``grasps.csv``,
``scenes/<id>.npz`` with the 40³ TSDF and occupancy): each scene is rendered again at its
rig poses with the same renderer and fused with the same fuser, so the TSDF agrees with the
generator's own (tested: same sign of ``tsdf − 0.5`` at ≥ 99.9 % of voxels). Rebuilt volumes
are a cache: keep them outside git.

:func:`merge` joins compact shards (separate runs, machines or Ray jobs) and refuses two
different scenes under one id; :func:`replay_labels` re-runs labels in a fresh world, the
check that label truth survives the generator's shortcuts.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import logging
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from miscgrasp_drake.atomic import atomic_write
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.observation import RIG, protocol_views
from miscgrasp_drake.dataset_format import (
    COMPACT_FORMAT_VERSION,
    COMPACT_GRASPS_FILE,
    COMPACT_SCENES_FILE,
    GRASPS_FILE,
    METADATA_FILE,
    SCENES_DIR,
    parse_label_rows,
    read_labels,
    read_metadata,
    rows_csv,
    scene_path,
    write_metadata,
)
from miscgrasp_drake.errors import UserError

log = logging.getLogger(__name__)


class CompactDatasetError(UserError, ValueError):
    """A compact dataset that cannot be written, merged or rebuilt as asked."""


def _scene_record(root: Path, scene_id: str) -> dict:
    path = scene_path(root, scene_id, ".npz")
    try:
        with np.load(path, allow_pickle=False) as z:
            X_TC = np.asarray(z["X_TC"], dtype=float)
            intrinsics = [float(v) for v in z["intrinsics"]]
    except KeyError as e:
        raise CompactDatasetError(f"{path}: no {e.args[0].split()[0]} array (not a scene of "
                                  f"generate-data or dataset rebuild)") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise CompactDatasetError(f"{path}: not a readable scene file ({e}); generate or "
                                  f"rebuild that scene again") from None
    if not (np.isfinite(X_TC).all() and np.isfinite(intrinsics).all()):
        raise CompactDatasetError(f"{path}: X_TC or intrinsics hold non-finite values")
    try:
        stats = json.loads(scene_path(root, scene_id, ".stats.json").read_text())
        scene = json.loads(scene_path(root, scene_id, ".json").read_text())
    except (OSError, ValueError) as e:
        raise CompactDatasetError(f"{root}: scene {scene_id}'s description is unreadable "
                                  f"({e})") from None
    return {"scene_id": scene_id, "index": int(stats["index"]), "seed": int(stats["seed"]),
            "scene": scene, "X_TC": np.round(X_TC, 9).tolist(), "intrinsics": intrinsics,
            "stats": {k: v for k, v in stats.items() if k not in ("index", "seed")}}


def _write_description(out: Path, rec: dict) -> None:
    """The scene's description and stats files, as the generator writes them (so that a
    rebuilt folder exports again: grow it, then ``export_compact``), where missing."""
    stats = {"index": rec["index"], "seed": rec["seed"], **rec["stats"]}
    for suffix, value in ((".json", rec["scene"]), (".stats.json", stats)):
        path = scene_path(out, rec["scene_id"], suffix)
        if not path.is_file():
            atomic_write(path, lambda f, v=value: f.write(json.dumps(v)))


def _check_same_scenes(out: Path, records: list[dict], source: Path, *,
                       grown_ok: bool) -> None:
    """Every scene description in ``out`` (``scenes/<id>.json``, with the seed of its
    ``.stats.json``) is the scene ``records`` holds under that id; a scene ``records`` lacks
    is refused unless ``grown_ok`` (the folder's metadata says it is the same dataset, grown
    by generation after an earlier rebuild)."""
    from miscgrasp_drake.datagen.storage import ConfigMismatchError

    by_id = {r["scene_id"]: r for r in records}
    folder = out / SCENES_DIR
    if not folder.is_dir():
        return
    for path in sorted(folder.glob("*.json")):
        if path.name.endswith(".stats.json"):
            continue
        sid = path.name.removesuffix(".json")
        rec = by_id.get(sid)
        if rec is None:
            if grown_ok:
                continue
            raise ConfigMismatchError(f"{out} holds scene {sid}, which {source} lacks: "
                                      f"dataset rebuild writes only into an empty folder or one "
                                      f"holding the same dataset: use another folder")
        try:
            scene = json.loads(path.read_text())
            stats = scene_path(out, sid, ".stats.json")
            seed = json.loads(stats.read_text()).get("seed") if stats.is_file() else None
        except (OSError, ValueError) as e:
            raise ConfigMismatchError(f"{path}: unreadable ({e}): use another folder") from None
        if seed is not None and int(seed) != int(rec["seed"]):
            what = f"seed {seed} → {rec['seed']}"
        elif scene != rec["scene"]:
            what = "other objects or poses"
        else:
            continue
        raise ConfigMismatchError(
            f"{out} holds another scene under the id {sid} than {source} ({what}): dataset "
            f"rebuild writes only into an empty folder or one holding the same dataset: use "
            f"another folder")


def _write_gz(path: Path, text: str) -> None:
    # mtime=0: the same content gives the same bytes (clean git diffs, reproducible files).
    atomic_write(path, lambda f: f.write(gzip.compress(text.encode(), 9, mtime=0)), mode="wb")


def _check_rows(rows: list[dict], where: Path) -> None:
    """Refuses label rows training would refuse (``dataset_format``'s checks of
    ``grasps.csv``: finite values, labels 0 or 1, a non-zero quaternion, a width ≥ 0) and
    duplicates, naming ``where`` and the line, so a compact set never carries them."""
    from miscgrasp_drake.dataset_format import CSV_COLUMNS, _check_label_row

    seen: dict[tuple, int] = {}
    for line, r in enumerate(rows, 2):  # line 1 is the header
        try:
            values = [float(r[c]) for c in CSV_COLUMNS[1:10]]
        except (KeyError, TypeError, ValueError):
            raise CompactDatasetError(f"{where}:{line}: malformed row") from None
        _check_label_row(values, where, line)
        key = (r["scene_id"], *values)
        if key in seen:
            raise CompactDatasetError(f"{where}:{line}: duplicate of row {seen[key]} (scene "
                                      f"{r['scene_id']})")
        seen[key] = line


def export_compact(root: str | Path, out: str | Path) -> dict:
    """Writes the compact form of the generated dataset ``root`` into ``out``; returns counts."""
    root, out = Path(root), Path(out)
    if not (root / METADATA_FILE).is_file():
        raise CompactDatasetError(f"{root}: no {METADATA_FILE} (not a generated dataset)")
    meta = read_metadata(root)
    rows = read_labels(root)
    _check_rows(rows, root / GRASPS_FILE)
    ids = sorted({r["scene_id"] for r in rows})
    records = [_scene_record(root, sid) for sid in ids]
    from miscgrasp_drake.datagen.storage import skipped_scenes

    return _write_compact(out, meta, records, rows, skipped_scenes(root), "dataset export")


#: A skipped scene's reason is kept to this many characters (Drake's messages run long).
_REASON_CHARS = 200


def _check_compact_out(out: Path, meta: dict, records: list[dict], what: str) -> None:
    """``out`` is empty or a compact set of the same config whose every scene is among
    ``records``, the same scene under the same id (writing it loses nothing and mixes
    nothing); else a ``ConfigMismatchError`` naming ``out`` and what differs."""
    from miscgrasp_drake.datagen.storage import ConfigMismatchError, check_dataset_folder

    identity = DataGenConfig.from_dict(meta.get("config", {})).identity()
    if check_dataset_folder(out, identity, what=what, compact=True) is None:
        return
    _, held, _ = read_compact(out)
    by_id = {r["scene_id"]: r for r in records}
    lost = [r["scene_id"] for r in held if r["scene_id"] not in by_id]
    if lost:
        raise ConfigMismatchError(
            f"{out} holds {len(lost)} scenes that the {what} input lacks ({lost[0]}"
            f"{', …' if len(lost) > 1 else ''}): writing would drop them"
            f"{' (name it among the shards to keep them)' if what == 'dataset merge' else ''}"
            f"; use another folder")
    for r in held:
        new = by_id[r["scene_id"]]
        if (r["seed"], r["scene"]) != (new["seed"], new["scene"]):
            raise ConfigMismatchError(f"{out} holds another scene under the id "
                                      f"{r['scene_id']} than the {what} input: use another "
                                      f"folder")


def _write_compact(out: Path, meta: dict, records: list[dict], rows: list[dict],
                   skipped: list[dict], what: str) -> dict:
    _check_compact_out(out, meta, records, what)
    out.mkdir(parents=True, exist_ok=True)
    labelled = {r["scene_id"] for r in records}
    skipped = sorted(({"index": int(s["index"]), "scene_id": s["scene_id"],
                       "seed": int(s["seed"]), "reason": str(s.get("reason", ""))[:_REASON_CHARS]}
                      for s in skipped if s["scene_id"] not in labelled),
                     key=lambda s: s["index"])
    records = sorted(records, key=lambda r: r["scene_id"])
    _write_gz(out / COMPACT_SCENES_FILE, "".join(json.dumps(r, separators=(",", ":")) + "\n"
                                         for r in records))
    rows = sorted(rows, key=lambda r: r["scene_id"])  # stable: keeps each scene's order
    _write_gz(out / COMPACT_GRASPS_FILE, rows_csv(rows, header=True))
    counts = {"scenes": len(records), "grasps": len(rows),
              "positives": sum(int(r["label"]) for r in rows),
              "power": sum(r["grasp_type"] == "power" for r in rows),
              # Rows read back from a compact set hold strings: compare numbers, not text.
              "pruned": sum(int(r["pruned"] or 0) for r in rows
                            if int(float(r.get("n_trials") or 0)) == 0),
              "trials": sum(int(r["n_trials"] or 0) for r in rows)}
    counts["negatives"] = counts["grasps"] - counts["positives"]
    counts["pinch"] = counts["grasps"] - counts["power"]
    counts["skipped"] = len(skipped)
    meta = {**meta, "compact_format_version": COMPACT_FORMAT_VERSION, "counts": counts,
            "skipped": skipped}
    write_metadata(out, meta)
    return counts


def read_compact(path: str | Path) -> tuple[dict, list[dict], list[dict]]:
    """(metadata, scene records, label rows as strings) of a compact dataset."""
    path = Path(path)
    meta = read_metadata(path)
    version = meta.get("compact_format_version")
    if version != COMPACT_FORMAT_VERSION:
        raise CompactDatasetError(f"{path}: compact format version {version!r}, expected "
                                  f"{COMPACT_FORMAT_VERSION}")
    records = [json.loads(line) for line in
               gzip.decompress((path / COMPACT_SCENES_FILE).read_bytes()).decode().splitlines() if line]
    rows = parse_label_rows(gzip.decompress((path / COMPACT_GRASPS_FILE).read_bytes()).decode(),
                            path / COMPACT_GRASPS_FILE)
    return meta, records, rows


def merge(shards: Sequence[str | Path], out: str | Path) -> dict:
    """Joins compact shards of one config into ``out``.

    A scene id present in several shards must be the same scene (same seed and objects):
    then it is kept once; two different scenes under one id are refused, as are shards
    generated with different configs.
    """
    if not shards:
        raise CompactDatasetError("merge needs at least one shard")
    base_meta, by_id, rows_by_id, skipped = None, {}, {}, {}
    for shard in shards:
        meta, records, rows = read_compact(shard)
        _check_rows(rows, Path(shard) / COMPACT_GRASPS_FILE)
        identity = DataGenConfig.from_dict(meta.get("config", {})).identity()
        if base_meta is None:
            base_meta, base_identity = meta, identity
        elif identity != base_identity:
            raise CompactDatasetError(f"{shard}: generated with another config than "
                                      f"{shards[0]}")
        for s in meta.get("skipped") or []:
            skipped.setdefault(s["scene_id"], s)
        shard_rows: dict[str, list[dict]] = {}
        for r in rows:
            shard_rows.setdefault(r["scene_id"], []).append(r)
        for rec in records:
            sid = rec["scene_id"]
            if sid in by_id:
                if (by_id[sid]["seed"], by_id[sid]["scene"]) != (rec["seed"], rec["scene"]):
                    raise CompactDatasetError(f"scene id {sid} names different scenes in "
                                              f"{shard} and an earlier shard")
                continue
            by_id[sid] = rec
            rows_by_id[sid] = shard_rows.get(sid, [])
    rows = [r for sid in sorted(rows_by_id) for r in rows_by_id[sid]]
    return _write_compact(Path(out), base_meta, list(by_id.values()), rows,
                          list(skipped.values()), "dataset merge")


def _world_for(scene, config: DataGenConfig, objects_root: str | None, renderer: bool):
    from miscgrasp_drake.datagen.pipeline import _object_set, scene_config
    from miscgrasp_drake.sim.world import GraspWorld

    assets = [_object_set(o.set_name, objects_root)[o.name].load() for o in scene.objects]
    world = GraspWorld(scene, assets, scene_config(config).world, renderer=renderer)
    world.set_object_poses(scene)
    return world, assets


def _rebuild_scene(config: DataGenConfig, rec: dict, objects_root: str | None,
                   target: Path) -> None:
    """Renders, fuses and samples one scene of a compact set into ``target`` (``.npz``)."""
    from miscgrasp_drake.datagen.occupancy import sample_occupancy
    from miscgrasp_drake.datagen.pipeline import (
        _camera_arrays,
        _intrinsics,
        _vgn_extrinsics,
        scene_streams,
    )
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.perception.tsdf import fuse_views
    from miscgrasp_drake.sim.scene import SceneDescription

    K = _intrinsics(config.rig.intrinsics)
    ws = Workspace(size=config.workspace_size, resolution=config.resolution)
    scene = SceneDescription.from_json(json.dumps(rec["scene"]))
    world, assets = _world_for(scene, config, objects_root, renderer=True)
    if config.observation == RIG:  # the generator's views, stored with the scene
        X_TC = np.asarray(rec["X_TC"], dtype=float)
        depths = [world.render_depth(X, K) for X in X_TC]
        cameras = {"X_TC": X_TC, "extrinsics": _vgn_extrinsics(X_TC),
                   "intrinsics": np.asarray(rec["intrinsics"], dtype=np.float64), "K": K.K}
    else:  # a protocol's cameras and noise, drawn from the scene's seed
        depths, X_TC, K = protocol_views(config.observation, world, ws, rec["seed"])
        cameras = _camera_arrays(X_TC, K)
    fuser = fuse_views(depths, K, X_TC, backend=config.tsdf_backend, workspace=ws,
                       truncation_voxels=config.truncation_voxels)
    arrays = {"tsdf": fuser.grid().astype(np.float32), **cameras}
    if config.occupancy_points > 0:
        occ_rng = scene_streams(rec["seed"])[3]  # the generator's occupancy stream
        arrays["occupancy_points"], arrays["occupancy"] = sample_occupancy(
            scene, assets, config.occupancy_points, ws.size, occ_rng)
    atomic_write(target, lambda f, a=arrays: np.savez_compressed(f, **a), mode="wb")


def rebuild(compact: str | Path, out: str | Path, *, objects_root: str | None = None,
            progress: bool = True, workers: int = 1,
            worker_scenes: int | None = None, resolution: int | None = None,
            scenes: int | None = None, observation: str | None = None) -> dict:
    """Rebuilds the training layout (``grasps.csv``, ``scenes/<id>.npz``) from a compact set.

    ``out`` must be empty or hold the same dataset: the compact set's config (with
    ``resolution``) and, under every scene id both have, the same scene (seed and
    description); anything else is a ``ConfigMismatchError`` naming the folder and what
    differs. Scenes already rebuilt in ``out`` are skipped (so an interrupted rebuild resumes).
    ``workers`` processes render in parallel; like data generation's, each is replaced after
    ``worker_scenes`` scenes (default ``DataGenConfig.worker_scenes``; see
    ``worker_pool.RecyclingPool``), and a short one-worker rebuild stays in this process.
    ``resolution`` fuses the volumes on another grid than the generator's (80 for the
    paper's 5 mm voxels over 0.4 m) with the same physical truncation distance; the labels
    are in metres and do not change. ``scenes`` rebuilds only the first that many scenes
    (the set's index order) with their labels: a smaller view of the same data.
    ``observation`` fuses the volumes from other views than the generator's
    (``datagen.observation``: ``giga``, GIGA's one side view with dex noise); the labels
    stay, as in GIGA's own dataset construction.
    Returns ``{"scenes": n, "rebuilt": k, "skipped_existing": s}``.
    """
    from tqdm.auto import tqdm

    from miscgrasp_drake.datagen.storage import (
        check_dataset_folder,
        mark_skipped,
        skipped_scenes,
    )
    from miscgrasp_drake.worker_pool import RecyclingPool, runs_in_process

    meta, records, rows = read_compact(compact)
    config = DataGenConfig.from_dict(meta["config"])
    if resolution is not None and resolution != config.resolution:
        config = dataclasses.replace(
            config, resolution=resolution,
            truncation_voxels=config.truncation_voxels * resolution / config.resolution)
        meta = {**meta, "resolution": resolution, "config": config.to_dict()}
    if observation is not None and observation != config.observation:
        if config.observation != RIG:
            raise CompactDatasetError(
                f"{compact} stores the views of observation {config.observation!r}, not the "
                f"rig's: it rebuilds only as {config.observation!r}")
        config = dataclasses.replace(config, observation=observation)  # validates the name
        meta = {**meta, "config": config.to_dict()}
    out = Path(out)
    # One dataset per folder: OUT empty, or the same config (resolution included) with the
    # same scene under every id it shares with the compact set.
    held = check_dataset_folder(out, config.identity(), what="dataset rebuild",
                                bare_scenes=True)
    if config.observation != RIG:
        from miscgrasp_drake.perception.rigs import PROTOCOL_CAMERAS

        cameras = PROTOCOL_CAMERAS[config.observation].record()
        meta = {**meta, "observation_cameras": cameras}
        if held is not None and held.get("observation_cameras") != cameras:
            raise CompactDatasetError(
                f"{out} holds volumes of observation {config.observation!r} fused by other "
                f"cameras ({held.get('observation_cameras') or 'not recorded'}; now "
                f"{cameras}): rebuild into an empty folder")
    _check_same_scenes(out, records, Path(compact), grown_ok=held is not None)
    if scenes is not None:
        records = records[:scenes]
        kept = {r["scene_id"] for r in records}
        rows = [r for r in rows if r["scene_id"] in kept]
    if worker_scenes is None:
        worker_scenes = DataGenConfig.worker_scenes
    m = {k: v for k, v in meta.items() if k not in ("compact_format_version", "skipped")}
    m["rebuilt_from"] = str(compact)
    (out / SCENES_DIR).mkdir(parents=True, exist_ok=True)
    if held is None:  # first: an interrupted rebuild's folder says which dataset it holds
        write_metadata(out, m)
    todo = []
    for rec in records:
        _write_description(out, rec)
        target = scene_path(out, rec["scene_id"], ".npz")
        if not target.is_file():
            todo.append((rec, target))
    existing = len(records) - len(todo)
    bar = tqdm(total=len(records), initial=existing, desc=f"rebuild {Path(compact).name}",
               disable=not progress, unit="scene")
    with bar:
        if runs_in_process(workers, worker_scenes, len(todo)):
            for rec, target in todo:
                _rebuild_scene(config, rec, objects_root, target)
                bar.update(1)
        else:
            pool = RecyclingPool(_rebuild_scene, workers, worker_scenes)
            for _ in pool.map_unordered((config, rec, objects_root, target)
                                        for rec, target in todo):
                bar.update(1)
    rebuilt = len(todo)
    # The generator's skip markers, so that growing the folder does not retry those scenes.
    known = {s["scene_id"] for s in skipped_scenes(out)} | \
        {p.stem for p in (out / "labels").glob("*.csv")}
    for s in meta.get("skipped") or []:
        if s["scene_id"] not in known:
            mark_skipped(out, s)
    # A folder grown by generation after an earlier rebuild holds labels of scenes the
    # compact set lacks: they stay (rewriting grasps.csv from the compact rows alone lost them).
    ids = {r["scene_id"] for r in records}
    grown = [r for r in read_labels(out) if r["scene_id"] not in ids] \
        if (out / GRASPS_FILE).is_file() else []
    atomic_write(out / GRASPS_FILE, lambda f: f.write(rows_csv(rows + grown, header=True)))
    write_metadata(out, m)
    return {"scenes": len(records), "rebuilt": rebuilt, "skipped_existing": existing}


def replay_labels(root: str | Path, rows: Sequence[dict], *,
                  objects_root: str | None = None) -> list[bool]:
    """Re-runs each label's grasp in a fresh world of its scene; True where the outcome
    (success or not) matches the stored label. Pruned free negatives are replayed too (their
    label says the grasp fails)."""
    from scipy.spatial.transform import Rotation

    from miscgrasp_drake.datagen.pipeline import _trial
    from miscgrasp_drake.sim.scene import SceneDescription

    root = Path(root)
    config = DataGenConfig.from_dict(read_metadata(root)["config"])
    by_scene: dict[str, list[tuple[int, dict]]] = {}
    for k, r in enumerate(rows):
        by_scene.setdefault(r["scene_id"], []).append((k, r))
    out: dict[int, bool] = {}
    for sid, items in sorted(by_scene.items()):
        scene = SceneDescription.load(scene_path(root, sid, ".json"))
        world, _ = _world_for(scene, config, objects_root, renderer=False)
        for k, r in items:
            R = Rotation.from_quat([float(r["qx"]), float(r["qy"]), float(r["qz"]),
                                    float(r["qw"])]).as_matrix()
            p = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
            res = _trial(world, scene, R, p)
            out[k] = bool(res.success) == bool(int(r["label"]))
    return [out[k] for k in range(len(rows))]
