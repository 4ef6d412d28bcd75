"""The dataset directory: atomic per-scene files, a merged ``grasps.csv``, resume, a reader.

The format (columns, file names, metadata keys, scene arrays) is
:mod:`miscgrasp_drake.dataset_format`, which ``learning.dataset.GraspDataset`` reads too
(the "project" layout). Layout::

    DIR/metadata.yaml          format keys, then config, seed, package versions, counts
    DIR/grasps.csv             VGN columns, then the format's EXTRA_COLUMNS (merged, see below)
    DIR/skipped.csv            scenes skipped for misbehaving physics (index, scene_id, reason)
    DIR/scenes/<id>.npz        tsdf, X_TC, extrinsics (VGN n×7), intrinsics, K, depth_images,
                               occupancy_points, occupancy
    DIR/scenes/<id>.json       the SceneDescription
    DIR/labels/<id>.csv        the scene's label rows: written last, the completion marker
    DIR/skipped/<id>.json      a skipped scene's reason: its completion marker

Every file is written with :func:`miscgrasp_drake.atomic.atomic_write`, so a kill (even
``kill -9``) leaves whole files or none. A scene counts as done only once its marker exists;
files of unfinished scenes are simply rewritten (identically: same seed) on resume.
``grasps.csv`` is re-merged from the markers, atomically, every ``merge_every_s`` and at the
end, so it always holds whole scenes, each once (it may lag a running job by that interval).
"""

from __future__ import annotations

import csv
import datetime
import json
import logging
from pathlib import Path

import numpy as np

from miscgrasp_drake.atomic import atomic_write
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.pipeline import SceneResult
from miscgrasp_drake.dataset_format import (
    ALL_COLUMNS,
    CSV_COLUMNS,  # noqa: F401  (re-exported: older importers read it here)
    FORMAT,  # noqa: F401
    FORMAT_VERSION,  # noqa: F401
    GRASPS_FILE,
    METADATA_FILE,
    SCENES_DIR,
    format_metadata,
    parse_label_rows,
    read_labels,  # noqa: F401  (re-exported: tests, benchmarks and compact read it here)
    read_metadata,
    rows_csv,
    scene_path,
    write_metadata,
)
from miscgrasp_drake.errors import UserError

logger = logging.getLogger(__name__)


class ConfigMismatchError(UserError, RuntimeError):
    """The directory holds a dataset generated with another config."""


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("miscgrasp_drake", "drake", "numpy", "open3d", "torch", "trimesh", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


# -- one dataset per folder -------------------------------------------------------------------
#: The layout's folders: a folder holding only these, empty, is still an empty folder.
_LAYOUT_DIRS = (SCENES_DIR, "labels", "skipped")


def _entries(folder: Path) -> list[str]:
    """Names in ``folder`` except the run lock and temp files of a killed writer."""
    return sorted(n for n in (p.name for p in folder.iterdir())
                  if n != ".lock" and not (n.startswith(".") and n.endswith(".tmp")))


def _differences(old: dict, new: dict, limit: int = 4) -> str:
    keys = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    text = ", ".join(f"{k} {old.get(k)!r} → {new.get(k)!r}" for k in keys[:limit])
    return text + (f" and {len(keys) - limit} more" if len(keys) > limit else "")


def check_dataset_folder(root: str | Path, identity: dict, *, what: str,
                         compact: bool = False, bare_scenes: bool = False) -> dict | None:
    """Refuses to write the dataset of config ``identity`` (``DataGenConfig.identity()``)
    into ``root`` unless it is empty (missing, or only the layout's empty folders and a run
    lock) or holds a dataset of the same identity; returns that dataset's metadata (None if
    empty). ``compact``: the folder is to hold a compact set (``dataset merge | export``),
    else the full layout (``generate-data``, ``dataset rebuild``); ``bare_scenes``: a
    ``scenes/`` folder without metadata may stay (an interrupted rebuild: the caller checks
    each scene in it).

    Raises:
        ConfigMismatchError: one line naming ``root`` and what differs.
    """
    root = Path(root)
    if not root.is_dir():
        return None
    names = _entries(root)
    kind = "a compact dataset" if compact else "a generated dataset"
    refuse = (f"{what} writes only into an empty folder or one holding the same dataset: use "
              f"another folder")
    if METADATA_FILE not in names:
        layout = () if compact else _LAYOUT_DIRS
        foreign = [n for n in names if n not in layout]
        filled = [n for n in names if n in layout and _entries(root / n)]
        if bare_scenes and filled == [SCENES_DIR]:
            filled = []
        if foreign or filled:
            shown = ", ".join((foreign + filled)[:3]) + (", …" if len(foreign + filled) > 3
                                                         else "")
            raise ConfigMismatchError(f"{root} is not empty ({shown}) and holds no "
                                      f"{METADATA_FILE}: {refuse}")
        return None
    meta = read_metadata(root)
    is_compact = "compact_format_version" in meta
    if is_compact != compact:
        held = "a compact dataset" if is_compact else "a generated dataset"
        raise ConfigMismatchError(f"{root} holds {held}, not {kind}: {refuse}")
    if not isinstance(meta.get("config"), dict):
        raise ConfigMismatchError(f"{root} holds a dataset without a data-generation config "
                                  f"in its {METADATA_FILE}: {refuse}")
    old = DataGenConfig.from_dict(meta["config"]).identity()
    if old != identity:
        raise ConfigMismatchError(f"{root} holds {kind} of another config ({_differences(old, identity)}"
                                  f"; existing → requested): {refuse}")
    return meta


def skipped_scenes(root: str | Path) -> list[dict]:
    """The skip markers of ``root`` (index, scene_id, seed, reason), by scene id."""
    return [json.loads(p.read_text()) for p in sorted((Path(root) / "skipped").glob("*.json"))]


def mark_skipped(root: str | Path, info: dict) -> None:
    """Writes a skipped scene's completion marker (``info``: index, scene_id, seed, reason)."""
    path = Path(root) / "skipped" / f"{info['scene_id']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda f: json.dump(info, f))


class DatasetWriter:
    """Writes scenes into ``root`` and knows which are done (see module doc).

    Raises ``ConfigMismatchError`` when ``root`` holds a dataset of another config
    (``DataGenConfig.identity``; the execution fields may differ), a compact set, or files
    of no dataset (``check_dataset_folder``).
    """

    def __init__(self, root: str | Path, config: DataGenConfig):
        self.root = Path(root)
        self.config = config
        check_dataset_folder(self.root, config.identity(), what="generate-data")
        for sub in (SCENES_DIR, "labels", "skipped"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self._check_metadata()
        for sub in (SCENES_DIR, "labels", "skipped", "."):  # temp files of a killed run
            for tmp in (self.root / sub).glob(".*.tmp"):
                tmp.unlink(missing_ok=True)
        self._adopt_merged_scenes()

    def _adopt_merged_scenes(self) -> None:
        """Gives every scene of ``grasps.csv`` that has its volume but no completion marker a
        marker (its label rows): a folder rebuilt from the compact form (``miscgrasp dataset
        rebuild``) holds merged labels only, and without markers a resumed run would start at
        scene 0 again and its merge would drop every rebuilt label."""
        path = self.root / GRASPS_FILE
        if not path.is_file():
            return
        have = {p.stem for p in (self.root / "labels").glob("*.csv")}
        with open(path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if not header or "scene_id" not in header:
                return
            col = header.index("scene_id")
            groups: dict[str, list[list[str]]] = {}
            for row in reader:
                if row and row[col] not in have:
                    groups.setdefault(row[col], []).append(row)
        adopted = 0
        for sid, rows in groups.items():
            if not scene_path(self.root, sid, ".npz").is_file():
                continue  # labels without a volume: not a finished scene of this folder

            def write(f, rows=rows):
                w = csv.writer(f, lineterminator="\n")
                w.writerow(header)
                w.writerows(rows)

            atomic_write(self.root / "labels" / f"{sid}.csv", write)
            adopted += 1
        if adopted:
            logger.info("%s: %d scenes of %s had no completion marker (a rebuilt dataset): "
                        "adopted, a resumed run continues after them", self.root, adopted,
                        GRASPS_FILE)

    # -- metadata --------------------------------------------------------------------------
    def _check_metadata(self) -> None:
        # check_dataset_folder (in __init__) refused another config, a foreign or bare folder.
        if (self.root / METADATA_FILE).is_file():
            self._created = read_metadata(self.root).get("created")
        else:
            self._created = datetime.datetime.now().isoformat(timespec="seconds")
            self.write_metadata({})

    def write_metadata(self, counts: dict) -> None:
        c = self.config
        meta = {**format_metadata(c.workspace_size, c.resolution),
                "scene_type": c.scene_type, "seed": c.seed, "created": self._created,
                "updated": datetime.datetime.now().isoformat(timespec="seconds"),
                "versions": package_versions(), "counts": counts, "config": c.to_dict()}
        write_metadata(self.root, meta)

    # -- scenes ----------------------------------------------------------------------------
    def done(self) -> dict[int, bool]:
        """Finished scene indices → True (labelled) / False (skipped)."""
        out = {}
        for p in (self.root / "labels").glob("*.csv"):
            out[_index(p.stem)] = True
        for p in (self.root / "skipped").glob("*.json"):
            out[_index(p.stem)] = False
        return out

    def write(self, result: SceneResult) -> None:
        """Writes one scene's files, its completion marker last."""
        sid = result.scene_id
        if not result.ok:
            info = {"index": result.index, "scene_id": sid, "seed": result.seed,
                    "reason": result.reason}
            mark_skipped(self.root, info)
            return
        atomic_write(scene_path(self.root, sid, ".npz"),
                     lambda f: np.savez_compressed(f, **result.arrays), mode="wb")
        atomic_write(scene_path(self.root, sid, ".json"), lambda f: f.write(result.scene_json))
        stats = json.dumps({"index": result.index, "seed": result.seed, **result.stats})
        # Stats (trials, pruned counts) sit beside the scene; the marker is written last.
        atomic_write(scene_path(self.root, sid, ".stats.json"), lambda f: f.write(stats))
        atomic_write(self.root / "labels" / f"{sid}.csv",
                     lambda f: f.write(rows_csv(result.rows, header=True)))

    def merge(self) -> dict:
        """Re-merges ``grasps.csv`` and ``skipped.csv`` from the markers; returns counts."""
        labels = sorted((self.root / "labels").glob("*.csv"))
        parts, counts = [], {"scenes": 0, "skipped": 0, "grasps": 0, "positives": 0,
                             "negatives": 0, "power": 0, "pinch": 0, "trials": 0,
                             "candidates": 0, "pruned": 0}
        for p in labels:
            text = p.read_text()
            rows = parse_label_rows(text, p)
            if text.split("\n", 1)[0] == ",".join(ALL_COLUMNS):
                parts.append(text.split("\n", 1)[1])
            else:  # written before a column was added: re-emit under today's header
                parts.append(rows_csv(rows, header=False))
            counts["scenes"] += 1
            counts["grasps"] += len(rows)
            counts["positives"] += sum(r["label"] == "1" for r in rows)
            counts["power"] += sum(r["grasp_type"] == "power" for r in rows)
            stats = scene_path(self.root, p.stem, ".stats.json")
            if stats.is_file():
                s = json.loads(stats.read_text())
                for k in ("trials", "candidates", "pruned"):
                    counts[k] += int(s.get(k, 0))
        counts["negatives"] = counts["grasps"] - counts["positives"]
        counts["pinch"] = counts["grasps"] - counts["power"]
        header = ",".join(ALL_COLUMNS) + "\n"
        atomic_write(self.root / GRASPS_FILE, lambda f: f.write(header + "".join(parts)))
        skipped = skipped_scenes(self.root)
        counts["skipped"] = len(skipped)

        def write_skipped(f):
            w = csv.DictWriter(f, fieldnames=("index", "scene_id", "seed", "reason"),
                               lineterminator="\n")
            w.writeheader()
            w.writerows(skipped)

        atomic_write(self.root / "skipped.csv", write_skipped)
        self.write_metadata(counts)
        return counts


def _index(scene_id: str) -> int:
    return int(scene_id.rsplit("_", 1)[1])


# -- reading (rows: dataset_format.read_labels, re-exported above) -------------------------
def load_scene(root: str | Path, scene_id: str) -> tuple[dict, object]:
    """A scene's arrays (the .npz as a dict) and its ``SceneDescription``."""
    from miscgrasp_drake.sim.scene import SceneDescription

    with np.load(scene_path(root, scene_id, ".npz"), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, SceneDescription.load(scene_path(root, scene_id, ".json"))
