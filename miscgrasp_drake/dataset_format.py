"""The on-disk grasp dataset format: the one definition its writers and its readers import.

Data generation (``datagen.storage``, ``datagen.compact``), the synthetic box writer
(``learning.synthetic``) and the trainer's reader (``learning.dataset``) all read and write
through this module, so a column, a file name or a metadata key exists once. Drake-free and
torch-free (numpy, yaml, ``geometry``, ``atomic``, ``errors``): any layer may import it.

Layouts
-------
**project** (written by ``datagen``; what training reads)::

    DIR/metadata.yaml        FORMAT, FORMAT_VERSION, workspace_size (m), resolution,
                             tsdf_convention, csv_columns (+ the generator's own keys); an
                             older ``workspace: {size, resolution}`` mapping is also read
    DIR/grasps.csv           VGN's CSV_COLUMNS first, then EXTRA_COLUMNS (readers of the
                             VGN columns ignore any columns after them)
    DIR/scenes/<id>.npz      the SCENE_ARRAYS (``tsdf`` at least)
    DIR/scenes/<id>.json     the ``sim.scene.SceneDescription``

**vgn** (VGN's raw generator output, read only): ``DIR/setup.json`` (``size``,
``intrinsic``), the same ``grasps.csv`` (VGN columns only) and ``scenes/<id>.npz`` with
``depth_imgs`` (n×H×W, m) and ``extrinsics`` (n×7); no grid is stored.

**compact** (``datagen.compact``; what git holds): ``metadata.yaml`` (the project metadata
plus ``compact_format_version``), ``scenes.jsonl.gz`` (one scene description and camera rig
a line) and ``grasps.csv.gz`` (every column of ``grasps.csv``).

Positions and widths are metres in the workspace frame T on disk; voxels exist only in the
loader. Rows are written with floats to 6 significant digits (:func:`rows_csv`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from miscgrasp_drake.atomic import atomic_write
from miscgrasp_drake.errors import UserError
from miscgrasp_drake.geometry.types import Workspace

# -- names ------------------------------------------------------------------------------------
FORMAT = "miscgrasp-datagen"
FORMAT_VERSION = 1

METADATA_FILE = "metadata.yaml"
GRASPS_FILE = "grasps.csv"
SCENES_DIR = "scenes"
VGN_SETUP_FILE = "setup.json"  # marks VGN's raw layout

COMPACT_FORMAT_VERSION = 1
COMPACT_SCENES_FILE = "scenes.jsonl.gz"
COMPACT_GRASPS_FILE = "grasps.csv.gz"

# -- grasps.csv -------------------------------------------------------------------------------
#: VGN's columns, first in every ``grasps.csv``: positions (m) in T, quaternion xyzw of R_TG,
#: the opening width (m) and the 0/1 label.
CSV_COLUMNS = ("scene_id", "qx", "qy", "qz", "qw", "x", "y", "z", "width", "label")
#: Single-letter codes of the per-yaw trial outcomes in the ``outcomes`` column.
OUTCOME_CODES = {"pruned": "X", "success": "S", "collision_pregrasp": "P",
                 "collision_approach": "A", "nothing_grasped": "N", "slipped": "L",
                 "unreachable": "U"}
#: Data generation's columns after VGN's ten, in order.
EXTRA_COLUMNS = ("grasp_type", "opening", "extent", "depth", "yaw_index", "outcome",
                 "outcomes", "pruned", "n_pruned", "n_trials", "proposal")
ALL_COLUMNS = CSV_COLUMNS + EXTRA_COLUMNS
#: Columns read as ints and as text by :func:`read_labels` (the others are floats).
INT_COLUMNS = frozenset({"label", "yaw_index", "pruned", "n_pruned", "n_trials"})
TEXT_COLUMNS = frozenset({"scene_id", "grasp_type", "outcome", "outcomes", "proposal"})

# -- scenes/<id>.npz --------------------------------------------------------------------------
#: Arrays of a project-layout scene file. Only ``tsdf`` is required by the reader.
SCENE_ARRAYS = {
    "tsdf": "N³ float32 grid, [i, j, k] = x, y, z of T (see TSDF_CONVENTIONS)",
    "X_TC": "(n, 4, 4) camera poses in T",
    "extrinsics": "(n, 7) VGN extrinsics: quaternion xyzw, translation of X_CT",
    "intrinsics": "(6,) width, height, fx, fy, cx, cy",
    "K": "(3, 3) camera matrix",
    "depth_images": "(n, H, W) float32 depth (m), 0 where nothing was hit",
    "occupancy_points": "(P, 3) query points (m) in T, for GIGA",
    "occupancy": "(P,) bool, inside an object",
}
TSDF_KEY = "tsdf"
OCCUPANCY_POINTS_KEY = "occupancy_points"
OCCUPANCY_KEY = "occupancy"
#: VGN's raw layout: depth images and extrinsics instead of a grid.
VGN_DEPTH_KEY = "depth_imgs"
VGN_EXTRINSICS_KEY = "extrinsics"

#: ``tsdf_convention`` values: the grid's value range, surface level and unobserved value.
TSDF_CONVENTIONS = {"unit": "[0, 1], 0.5 at the surface, 0 unobserved (VGN)",
                    "signed": "[-1, 1], 0 at the surface, -1 unobserved"}


class DatasetError(UserError, RuntimeError):
    """A dataset directory that cannot be read."""


def scene_path(root: str | Path, scene_id: str, suffix: str = ".npz") -> Path:
    """``root/scenes/<scene_id><suffix>`` (``.npz``, ``.json``, ``.stats.json``)."""
    return Path(root) / SCENES_DIR / f"{scene_id}{suffix}"


# -- metadata.yaml ----------------------------------------------------------------------------
def format_metadata(workspace_size: float, resolution: int, *, tsdf_convention: str = "unit",
                    columns: Sequence[str] = ALL_COLUMNS) -> dict:
    """The format's own keys of ``metadata.yaml`` (a writer adds its own after them)."""
    if tsdf_convention not in TSDF_CONVENTIONS:
        raise ValueError(f"tsdf_convention {tsdf_convention!r}: one of {sorted(TSDF_CONVENTIONS)}")
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "workspace_size": float(workspace_size), "resolution": int(resolution),
            "tsdf_convention": tsdf_convention, "csv_columns": list(columns)}


def write_metadata(root: str | Path, meta: Mapping) -> None:
    """Writes ``root/metadata.yaml`` atomically, keys in the given order."""
    atomic_write(Path(root) / METADATA_FILE,
                 lambda f: yaml.safe_dump(dict(meta), f, sort_keys=False))


def read_metadata(root: str | Path) -> dict:
    """``root/metadata.yaml`` as a mapping; a missing or unreadable file is a DatasetError."""
    path = Path(root) / METADATA_FILE
    if not path.is_file():
        raise DatasetError(f"{path}: not found")
    try:
        meta = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise DatasetError(f"{path}: not YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: expected a mapping, got {type(meta).__name__}")
    return meta


@dataclass(frozen=True)
class DatasetInfo:
    """What a reader needs to know of a dataset directory before reading its scenes."""

    root: Path
    layout: str  # "project" or "vgn"
    workspace: Workspace
    tsdf_convention: str
    intrinsic: dict | None = None  # VGN's setup.json camera (vgn layout only)


def read_dataset_info(root: str | Path, resolution: int | None = None) -> DatasetInfo:
    """The layout and workspace of a dataset directory.

    ``resolution`` is required for the VGN layout (its raw data has no grid; VGN's 40 when
    not given) and, for the project layout, must match ``metadata.yaml`` when given.
    """
    root = Path(root)
    if (root / METADATA_FILE).is_file():
        meta = read_metadata(root)
        version = meta.get("format_version")
        if meta.get("format", FORMAT) == FORMAT and version not in (None, FORMAT_VERSION):
            raise DatasetError(f"{root / METADATA_FILE}: format version {version!r}, this "
                               f"reader reads {FORMAT_VERSION}")
        ws = meta["workspace"] if isinstance(meta.get("workspace"), dict) else {}
        size = meta.get("workspace_size", ws.get("size"))
        res = meta.get("resolution", ws.get("resolution"))
        if size is None or res is None:
            raise DatasetError(f"{root / METADATA_FILE} needs workspace_size and resolution")
        if resolution is not None and int(res) != int(resolution):
            raise DatasetError(f"{root}: grid resolution {res} ≠ requested {resolution}")
        convention = str(meta.get("tsdf_convention", "unit"))
        if convention not in TSDF_CONVENTIONS:
            raise DatasetError(f"{root / METADATA_FILE}: tsdf_convention {convention!r}, "
                               f"expected one of {sorted(TSDF_CONVENTIONS)}")
        return DatasetInfo(root, "project", Workspace(size=float(size), resolution=int(res)),
                           convention)
    if (root / VGN_SETUP_FILE).is_file():
        setup = json.loads((root / VGN_SETUP_FILE).read_text())
        res = 40 if resolution is None else int(resolution)  # VGN's grid
        return DatasetInfo(root, "vgn", Workspace(size=float(setup["size"]), resolution=res),
                           "unit", setup.get("intrinsic"))
    raise DatasetError(f"{root}: neither {METADATA_FILE} (project layout) nor "
                       f"{VGN_SETUP_FILE} (VGN)")


# -- grasps.csv -------------------------------------------------------------------------------
def check_header(header: Sequence[str] | None, where: str | Path) -> None:
    """Refuses a ``grasps.csv`` header whose first columns are not VGN's (one line)."""
    if header is None or tuple(h.strip() for h in header[: len(CSV_COLUMNS)]) != CSV_COLUMNS:
        got = "nothing" if not header else ",".join(header)
        raise DatasetError(f"{where}: the first columns must be {','.join(CSV_COLUMNS)}, "
                           f"got {got}")


def rows_csv(rows: Iterable[Mapping], header: bool,
             columns: Sequence[str] = ALL_COLUMNS) -> str:
    """Label rows (mappings) as CSV text in ``columns`` order, floats to 6 significant
    digits; a missing column is left empty, keys outside ``columns`` are dropped."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    if header:
        w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float | np.floating) else v)
                    for k, v in r.items()})
    return buf.getvalue()


def write_grasps_csv(root: str | Path, rows: Iterable[Mapping],
                     columns: Sequence[str] = ALL_COLUMNS) -> None:
    """Writes ``root/grasps.csv`` atomically (see :func:`rows_csv`)."""
    text = rows_csv(rows, header=True, columns=columns)
    atomic_write(Path(root) / GRASPS_FILE, lambda f: f.write(text))


def parse_label_rows(text: str, where: str | Path = GRASPS_FILE) -> list[dict]:
    """The rows of ``grasps.csv`` text as dicts of strings (the header checked)."""
    reader = csv.DictReader(io.StringIO(text))
    check_header(reader.fieldnames, where)
    return list(reader)


def typed_row(row: Mapping[str, str]) -> dict:
    """A row of strings with numbers as ints (INT_COLUMNS) or floats; empty stays ``""``."""
    return {k: (v if v in ("", None) or k in TEXT_COLUMNS
                else int(v) if k in INT_COLUMNS else float(v)) for k, v in row.items()}


def read_labels(root: str | Path) -> list[dict]:
    """All rows of ``root/grasps.csv`` with every column (numbers as ints / floats)."""
    path = Path(root) / GRASPS_FILE
    rows = parse_label_rows(path.read_text(), path)
    try:
        return [typed_row(r) for r in rows]
    except ValueError as e:
        raise DatasetError(f"{path}: malformed row ({e})") from None


def read_grasps_csv(path: str | Path) -> dict[str, np.ndarray]:
    """VGN's columns grouped by scene: ``{scene_id: (M, 9) [qx..qw, x, y, z, width, label]}``."""
    path = Path(path)
    rows: dict[str, list[list[float]]] = {}
    seen: dict[tuple, int] = {}
    with open(path, newline="") as f:
        reader = csv.reader(f)
        check_header(next(reader, None), path)
        for n, row in enumerate(reader, start=2):
            try:
                if len(row) < len(CSV_COLUMNS):
                    raise ValueError("too few columns")
                values = [float(v) for v in row[1:10]]
            except ValueError:
                raise DatasetError(f"{path}:{n}: malformed row {row!r}") from None
            _check_label_row(values, path, n)
            key = (row[0], *values)
            if key in seen:
                raise DatasetError(f"{path}:{n}: duplicate of row {seen[key]} "
                                   f"(scene {row[0]})")
            seen[key] = n
            rows.setdefault(row[0], []).append(values)
    return {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}


def _check_label_row(values: list[float], path: Path, line: int) -> None:
    """Refuses a label row a network cannot train on: a non-finite number, a label other
    than 0 or 1, a zero quaternion or a negative width."""
    for name, v in zip(CSV_COLUMNS[1:10], values, strict=True):
        if not math.isfinite(v):
            raise DatasetError(f"{path}:{line}: {name} is {v} (every value must be finite)")
    if values[8] not in (0.0, 1.0):
        raise DatasetError(f"{path}:{line}: label is {values[8]:g} (must be 0 or 1)")
    if sum(q * q for q in values[:4]) < 1e-12:
        raise DatasetError(f"{path}:{line}: the quaternion (qx, qy, qz, qw) is zero")
    if values[7] < 0:
        raise DatasetError(f"{path}:{line}: width is {values[7]:g} (must be ≥ 0)")


# -- views ------------------------------------------------------------------------------------
def write_head_view(src: str | Path, dst: str | Path, scenes: int, *,
                    exact: bool = False) -> int:
    """``dst``: the first ``scenes`` scenes (by id) of the dataset ``src``, for learning
    curves on nested subsets and for retraining a release on the scenes it saw. ``metadata.yaml``
    is copied, ``grasps.csv`` holds those scenes' rows, and ``scenes/`` links to ``src``'s
    files (a view: nothing is copied, so ``src`` must stay). Returns the number of scenes in
    the view; with ``exact``, fewer than ``scenes`` is an error."""
    src = Path(src)
    if scenes < 1:
        raise DatasetError(f"a view needs at least one scene, got {scenes}")
    rows = parse_label_rows((src / GRASPS_FILE).read_text(), src / GRASPS_FILE)
    keep = set(sorted({r["scene_id"] for r in rows})[:scenes])
    if exact and len(keep) < scenes:
        raise DatasetError(f"{src} has {len(keep)} scenes, fewer than the {scenes} asked for")
    write_linked_view(src, dst, [r for r in rows if r["scene_id"] in keep], keep)
    return len(keep)


def write_outcome_view(src: str | Path, dst: str | Path, drop_outcomes: Sequence[str]
                       ) -> tuple[int, int]:
    """``dst``: every scene of the dataset ``src`` without its negatives whose ``outcome`` is
    one of ``drop_outcomes`` (a view as :func:`write_head_view`'s: ``scenes/`` links to
    ``src``). A label rule is a choice of the generator (e.g. VGN's, which fails every grasp
    whose approach touches anything, where the benchmark closes the gripper); the view lets a
    network train without the labels one rule would call otherwise. Positives stay whatever
    their outcome. Returns (rows kept, rows dropped)."""
    src = Path(src)
    unknown = sorted(set(drop_outcomes) - set(OUTCOME_CODES))
    if unknown or not drop_outcomes:
        raise DatasetError(f"outcomes to drop must be some of {', '.join(OUTCOME_CODES)}; "
                           f"got {', '.join(unknown) or 'none'}")
    meta = read_metadata(src)
    if "outcome" not in (meta.get("csv_columns") or ALL_COLUMNS):
        raise DatasetError(f"{src}/{GRASPS_FILE} has no outcome column (a VGN-layout dataset?)")
    rows = parse_label_rows((src / GRASPS_FILE).read_text(), src / GRASPS_FILE)
    kept = [r for r in rows if not (int(r["label"]) == 0 and r["outcome"] in drop_outcomes)]
    dropped = len(rows) - len(kept)
    write_linked_view(src, dst, kept, {r["scene_id"] for r in rows}, meta={
        **meta, "dropped_negatives": {"source": str(Path(src).resolve()),
                                      "outcomes": sorted(drop_outcomes), "rows": dropped}})
    return len(kept), dropped


def write_linked_view(src: str | Path, dst: str | Path, rows: list[dict], scene_ids: set[str],
                      *, meta: Mapping | None = None) -> None:
    """``dst``: ``src``'s metadata (or ``meta``), ``rows`` as its ``grasps.csv`` and links to
    the files of ``scene_ids`` in ``src`` (a view: nothing is copied, so ``src`` must stay)."""
    src, dst = Path(src), Path(dst)
    if dst.resolve() == src.resolve():
        raise DatasetError(f"a view cannot be written over its dataset ({src})")
    meta = read_metadata(src) if meta is None else meta
    (dst / SCENES_DIR).mkdir(parents=True, exist_ok=True)
    write_metadata(dst, meta)
    write_grasps_csv(dst, rows, columns=meta.get("csv_columns") or ALL_COLUMNS)
    for scene_id in sorted(scene_ids):
        for suffix in (".npz", ".json", ".stats.json"):
            target, link = scene_path(src, scene_id, suffix), scene_path(dst, scene_id, suffix)
            if target.exists() and not link.exists():
                link.symlink_to(target.resolve())
