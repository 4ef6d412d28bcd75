"""The dataset directory: atomic per-scene files, a merged ``grasps.csv``, resume, a reader.

Layout (read by ``learning.dataset.GraspDataset``, the "project" layout)::

    DIR/metadata.yaml          config, seed, package versions, counts, workspace_size, resolution
    DIR/grasps.csv             VGN columns, then pipeline.EXTRA_COLUMNS (merged, see below)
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
import io
import json
import logging
from pathlib import Path

import numpy as np
import yaml

from miscgrasp_drake.atomic import atomic_write  # re-exported: datagen.compact imports it here
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.pipeline import EXTRA_COLUMNS, SceneResult
from miscgrasp_drake.errors import UserError

logger = logging.getLogger(__name__)

CSV_COLUMNS = ("scene_id", "qx", "qy", "qz", "qw", "x", "y", "z", "width", "label")
ALL_COLUMNS = CSV_COLUMNS + EXTRA_COLUMNS
FORMAT = "miscgrasp-datagen"
FORMAT_VERSION = 1


class ConfigMismatchError(UserError, RuntimeError):
    """The directory holds a dataset generated with another config."""


def rows_csv(rows: list[dict], header: bool) -> str:
    """Label rows as CSV text in ``ALL_COLUMNS`` order (floats to 6 significant digits)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=ALL_COLUMNS, extrasaction="ignore", lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float | np.floating) else v)
                    for k, v in r.items()})
    return buf.getvalue()


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("miscgrasp_drake", "drake", "numpy", "open3d", "torch", "trimesh", "scipy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


class DatasetWriter:
    """Writes scenes into ``root`` and knows which are done (see module doc).

    Raises ``ConfigMismatchError`` when ``root`` holds a dataset of another config
    (``DataGenConfig.identity``; the execution fields may differ).
    """

    def __init__(self, root: str | Path, config: DataGenConfig):
        self.root = Path(root)
        self.config = config
        for sub in ("scenes", "labels", "skipped"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self._check_metadata()
        for sub in ("scenes", "labels", "skipped", "."):  # temp files of a killed run
            for tmp in (self.root / sub).glob(".*.tmp"):
                tmp.unlink(missing_ok=True)

    # -- metadata --------------------------------------------------------------------------
    def _check_metadata(self) -> None:
        path = self.root / "metadata.yaml"
        if path.is_file():
            meta = yaml.safe_load(path.read_text()) or {}
            old = DataGenConfig.from_dict(meta.get("config", {})).identity()
            new = self.config.identity()
            if old != new:
                diff = {k: (old.get(k), new.get(k)) for k in sorted(set(old) | set(new))
                        if old.get(k) != new.get(k)}
                raise ConfigMismatchError(
                    f"{self.root} holds a dataset with another config; differing keys "
                    f"(existing, requested): {diff}. Use another directory or the same config.")
            self._created = meta.get("created")
        else:
            if any((self.root / "labels").iterdir()):
                raise ConfigMismatchError(f"{self.root} has scenes but no metadata.yaml")
            self._created = datetime.datetime.now().isoformat(timespec="seconds")
            self.write_metadata({})

    def write_metadata(self, counts: dict) -> None:
        c = self.config
        meta = {"format": FORMAT, "format_version": FORMAT_VERSION,
                "workspace_size": c.workspace_size, "resolution": c.resolution,
                "tsdf_convention": "unit", "scene_type": c.scene_type, "seed": c.seed,
                "csv_columns": list(ALL_COLUMNS), "created": self._created,
                "updated": datetime.datetime.now().isoformat(timespec="seconds"),
                "versions": package_versions(), "counts": counts, "config": c.to_dict()}
        atomic_write(self.root / "metadata.yaml",
                     lambda f: yaml.safe_dump(meta, f, sort_keys=False))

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
            atomic_write(self.root / "skipped" / f"{sid}.json", lambda f: json.dump(info, f))
            return
        atomic_write(self.root / "scenes" / f"{sid}.npz",
                     lambda f: np.savez_compressed(f, **result.arrays), mode="wb")
        atomic_write(self.root / "scenes" / f"{sid}.json", lambda f: f.write(result.scene_json))
        stats = json.dumps({"index": result.index, "seed": result.seed, **result.stats})
        # Stats (trials, pruned counts) sit beside the scene; the marker is written last.
        atomic_write(self.root / "scenes" / f"{sid}.stats.json", lambda f: f.write(stats))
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
            rows = list(csv.DictReader(io.StringIO(text)))
            if text.split("\n", 1)[0] == ",".join(ALL_COLUMNS):
                parts.append(text.split("\n", 1)[1])
            else:  # written before a column was added: re-emit under today's header
                parts.append(rows_csv(rows, header=False))
            counts["scenes"] += 1
            counts["grasps"] += len(rows)
            counts["positives"] += sum(r["label"] == "1" for r in rows)
            counts["power"] += sum(r["grasp_type"] == "power" for r in rows)
            stats = self.root / "scenes" / f"{p.stem}.stats.json"
            if stats.is_file():
                s = json.loads(stats.read_text())
                for k in ("trials", "candidates", "pruned"):
                    counts[k] += int(s.get(k, 0))
        counts["negatives"] = counts["grasps"] - counts["positives"]
        counts["pinch"] = counts["grasps"] - counts["power"]
        header = ",".join(ALL_COLUMNS) + "\n"
        atomic_write(self.root / "grasps.csv", lambda f: f.write(header + "".join(parts)))
        skipped = [json.loads(p.read_text())
                   for p in sorted((self.root / "skipped").glob("*.json"))]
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


# -- reading ---------------------------------------------------------------------------------
def read_labels(root: str | Path) -> list[dict]:
    """All rows of ``grasps.csv`` with every column (numbers as floats / ints)."""
    ints = {"label", "yaw_index", "pruned", "n_pruned", "n_trials"}
    out = []
    with open(Path(root) / "grasps.csv", newline="") as f:
        for r in csv.DictReader(f):
            out.append({k: (v if v in ("", None) or k in (
                "scene_id", "grasp_type", "outcome", "outcomes", "proposal")
                else int(v) if k in ints else float(v)) for k, v in r.items()})
    return out


def load_scene(root: str | Path, scene_id: str) -> tuple[dict, object]:
    """A scene's arrays (the .npz as a dict) and its ``SceneDescription``."""
    from miscgrasp_drake.sim.scene import SceneDescription

    base = Path(root) / "scenes" / scene_id
    with np.load(f"{base}.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, SceneDescription.load(f"{base}.json")


def open_dataset(roots, **kwargs):
    """Training access: ``learning.dataset.GraspDataset`` reads this layout directly."""
    from miscgrasp_drake.learning.dataset import GraspDataset

    roots = [roots] if isinstance(roots, str | Path) else list(roots)
    return GraspDataset(roots, **kwargs)
