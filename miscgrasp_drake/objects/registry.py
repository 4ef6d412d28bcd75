"""Object sets by name, under a data root, plus user folders and the embedded procedural set.

Named sets (folders relative to the data root, which comes from the ``root`` argument or the
``MISCGRASP_OBJECTS_ROOT`` environment variable):

====================== ============================ ==========================================
name                   folder                       entries
====================== ============================ ==========================================
vgn-blocks             vgn/blocks                   5 URDFs (primitives and meshes)
vgn-pile-train/-test   vgn/pile/train, …/test       303 / 40 VGN URDFs
vgn-packed-train/-test vgn/packed/train, …/test     114 / 16 VGN URDFs
egad-eval              egad_eval                    49 mm meshes × 3 sizes = 147 entries
berkeley-adversarial   berkeley_adversarial         13 meshes (given convex pieces)
procedural             (generated into the cache)   24 shapes, see :mod:`.procedural`
====================== ============================ ==========================================

EGAD sizes. EGAD normalises every mesh so that its largest extent is 0.1 m; the EGAD-Single
benchmark uses small / medium / large variants of each. We set the largest extent to 0.04,
0.06 and 0.08 m (≈ 0.47, 0.71 and 0.94 of the 2F-85's 0.085 m opening). EGAD shapes are
blobby: their narrowest width is a median 0.93 (10 % of them under 0.45) of their largest extent,
so a largest extent above the opening would make many of them ungraspable in every direction.
At 0.08 m every EGAD object still fits across its narrowest width (≤ 0.081 m); at 0.04 m small
objects are a fingertip pinch yet still about 4 voxels across in a 0.4 m / 40³ TSDF.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from .assets import _MESH_SUFFIXES, DEFAULT_DENSITY, ObjectAsset, ObjectImportError, import_object

log = logging.getLogger(__name__)

ENV_ROOT = "MISCGRASP_OBJECTS_ROOT"

#: set name -> folder under the data root
SET_FOLDERS: dict[str, str] = {
    "vgn-blocks": "vgn/blocks",
    "vgn-pile-train": "vgn/pile/train",
    "vgn-pile-test": "vgn/pile/test",
    "vgn-packed-train": "vgn/packed/train",
    "vgn-packed-test": "vgn/packed/test",
    "egad-eval": "egad_eval",
    "berkeley-adversarial": "berkeley_adversarial",
}
PROCEDURAL = "procedural"

#: EGAD-Single size variants: largest bounding-box extent (m); see the module docstring.
EGAD_SIZES: dict[str, float] = {"small": 0.04, "medium": 0.06, "large": 0.08}
EGAD_NORMALISED_EXTENT = 0.1  # m: EGAD meshes' largest extent after mm → m


@dataclass(frozen=True)
class ObjectEntry:
    """One object of a set; :meth:`load` imports it (lazily, through the cache).

    Args:
        name: unique within the set (EGAD: ``A0-small``).
        set_name: the set's name.
        source_path: URDF or mesh file.
        default_scale: scale to simulate the object at (EGAD: from its size variant).
        size_variant: "small" / "medium" / "large" for EGAD, else None.
        units: passed to :func:`import_object`.
    """

    name: str
    set_name: str
    source_path: Path
    default_scale: float = 1.0
    size_variant: str | None = None
    units: str = "auto"

    def load(self, *, density: float = DEFAULT_DENSITY, cache_dir=None, **kwargs) -> ObjectAsset:
        return import_object(
            self.source_path,
            units=self.units,
            density=density,
            cache_dir=cache_dir,
            name=self.name,
            set_name=self.set_name,
            **kwargs,
        )


@dataclass(frozen=True)
class ObjectSet:
    """A named list of lazily imported objects."""

    name: str
    entries: tuple[ObjectEntry, ...]
    root: Path | None = None
    cache_dir: Path | None = field(default=None, compare=False)

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[ObjectEntry]:
        return iter(self.entries)

    def __getitem__(self, name: str) -> ObjectEntry:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(f"{name!r} not in object set {self.name!r}")

    def import_all(
        self, *, progress: bool = True, density: float = DEFAULT_DENSITY, **kwargs
    ) -> tuple[list[ObjectAsset], list[tuple[Path, str]]]:
        """Import every entry; return (assets, [(file, reason) for each rejected entry]).

        Size variants of one file share one cache entry, so EGAD's 147 cost 49 imports.
        """
        from tqdm.auto import tqdm

        assets, rejected = [], []
        for e in tqdm(self.entries, desc=self.name, disable=not progress, unit="obj"):
            try:
                assets.append(e.load(density=density, cache_dir=self.cache_dir, **kwargs))
            except ObjectImportError as err:
                log.warning("rejected %s", err)
                rejected.append((err.path, err.reason))
        return assets, rejected


def list_object_sets() -> list[str]:
    """Names accepted by :func:`load_object_set` (besides folder paths)."""
    return [*SET_FOLDERS, PROCEDURAL]


def objects_root(root: str | Path | None = None) -> Path:
    """The data root: ``root`` or ``$MISCGRASP_OBJECTS_ROOT``; raises if unset or missing."""
    if root is None:
        env = os.environ.get(ENV_ROOT)
        if not env:
            raise ObjectImportError(
                "<objects root>", f"no data root: pass root= or set the {ENV_ROOT} env variable"
            )
        root = env
    path = Path(root).expanduser()
    if not path.is_dir():
        raise ObjectImportError(path, f"object data root not found (from root= or {ENV_ROOT})")
    return path


def _object_files(folder: Path) -> list[Path]:
    """URDFs if the folder has any (VGN layout), else every bare mesh file (not recursive)."""
    urdfs = sorted(folder.glob("*.urdf"))
    return urdfs or sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.lower() in _MESH_SUFFIXES
        and not p.stem.endswith(("_visual", "_collision"))
    )


#: Preference among several mesh files of one object folder (after URDFs and depth).
_SUFFIX_ORDER = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def _subfolder_object(sub: Path) -> Path | None:
    """The one file that stands for the object in ``sub`` (searched recursively): a URDF
    first, then the shallowest mesh, ``.obj`` before other formats, then by path (YCB's
    ``google_16k/textured.obj`` before ``poisson/`` and ``tsdf/``; GraspNet's
    ``textured.obj`` before ``nontextured.ply``)."""
    candidates = [
        p for p in sub.rglob("*")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(sub).parts)
        and (p.suffix.lower() == ".urdf" or (p.suffix.lower() in _MESH_SUFFIXES
                                              and not p.stem.endswith(("_visual", "_collision"))))
    ]
    if not candidates:
        return None

    def rank(p: Path):
        suffix = p.suffix.lower()
        return (suffix != ".urdf", len(p.relative_to(sub).parts),
                _SUFFIX_ORDER.index(suffix) if suffix in _SUFFIX_ORDER else 99, str(p))

    best = min(candidates, key=rank)
    if len(candidates) > 1:
        log.debug("%s: %d mesh files, using %s", sub, len(candidates), best.relative_to(sub))
    return best


def _folder_entries(folder: Path, set_name: str, units: str = "auto") -> list[ObjectEntry]:
    """URDFs if the folder has any (VGN layout), else every bare mesh file; a folder with
    neither but with subfolders holds one object per subfolder (YCB, GraspNet-1Billion:
    ``NAME/…/mesh.obj``), each named by its subfolder. Two files of one name (``cube.obj``
    and ``cube.stl``) are refused: an object's name is its file's stem."""
    if not folder.is_dir():
        raise ObjectImportError(folder, "object folder not found")
    files = _object_files(folder)
    if files:
        by_name: dict[str, Path] = {}
        for p in files:  # cube.obj and cube.stl would both be the object "cube"
            if p.stem in by_name:
                raise ObjectImportError(by_name[p.stem], f"and {p} both make an object named "
                                                         f"{p.stem!r}: rename or remove one")
            by_name[p.stem] = p
        return [ObjectEntry(p.stem, set_name, p, units=units) for p in files]
    subs = sorted(d for d in folder.iterdir() if d.is_dir() and not d.name.startswith("."))
    entries = [ObjectEntry(d.name, set_name, f, units=units)
               for d in subs if (f := _subfolder_object(d)) is not None]
    if not entries:
        raise ObjectImportError(folder, "no .urdf or mesh files in the folder or its subfolders")
    return entries


def _egad_entries(folder: Path, set_name: str) -> list[ObjectEntry]:
    return [
        ObjectEntry(
            f"{e.name}-{size}",
            set_name,
            e.source_path,
            default_scale=extent / EGAD_NORMALISED_EXTENT,
            size_variant=size,
            units="mm",
        )
        for e in _folder_entries(folder, set_name)
        for size, extent in EGAD_SIZES.items()
    ]


def load_object_set(
    name_or_path: str | Path,
    *,
    root: str | Path | None = None,
    cache_dir: str | Path | None = None,
    units: str | None = None,
) -> ObjectSet:
    """An object set by name (see :func:`list_object_sets`) or from a folder path.

    Args:
        name_or_path: a set name, or a folder in the VGN layout (``*.urdf``) or of bare meshes.
        root: data root for named sets (default ``$MISCGRASP_OBJECTS_ROOT``).
        cache_dir: import cache (default :func:`~.assets.default_cache_dir`).
        units: the units of a folder's meshes ("m", "mm"; default "auto", see
            :func:`~.assets.import_object`). Named sets know their own.
    """
    cache = Path(cache_dir).expanduser() if cache_dir is not None else None
    name = str(name_or_path)
    if name == PROCEDURAL:
        from .procedural import write_procedural_set

        urdfs = write_procedural_set(cache)
        entries = [ObjectEntry(p.stem, PROCEDURAL, p, units="m") for p in urdfs]
        return ObjectSet(PROCEDURAL, tuple(entries), None, cache)
    if name in SET_FOLDERS:
        base = objects_root(root)
        folder = base / SET_FOLDERS[name]
        make = _egad_entries if name == "egad-eval" else _folder_entries
        return ObjectSet(name, tuple(make(folder, name)), base, cache)
    folder = Path(name_or_path).expanduser()
    if not folder.is_dir():
        raise ObjectImportError(
            folder, f"neither a known object set ({', '.join(list_object_sets())}) nor a folder"
        )
    entries = _folder_entries(folder, folder.name, units or "auto")
    return ObjectSet(folder.name, tuple(entries), folder, cache)
