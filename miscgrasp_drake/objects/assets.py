"""Import one object (URDF or bare mesh) into a cached, simulation-ready asset.

An imported object is a directory in the cache holding

* ``visual.obj``: the render/TSDF mesh, in metres, translated so that the origin is the centre
  of mass (COM) at uniform density;
* ``collision_NNN.obj``: convex pieces in the same frame (each is its own convex hull);
* ``asset.json``: mass properties per unit density at scale 1 and import metadata.

Collision pieces come from an existing convex decomposition when the input has one (VGN
``*_collision.obj`` files and the Berkeley adversarial meshes hold several ``o convex_N`` groups
in one OBJ), from URDF primitives, or else from CoACD. Mass properties come from a watertight
mesh: the visual mesh as given, a repaired copy, the union of the convex pieces, or (last
resort, with a warning) the convex hull.

The cache key is a SHA-256 over the input file bytes, the ``units`` argument and the
decomposition parameters (computed without parsing any mesh, so a cache hit is cheap); density is *not* part of the key because the cache stores quantities per unit
density. Entries are written into a temporary directory and renamed into place, so a reader sees
either a complete entry or none.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import re
import shutil
import socket
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from miscgrasp_drake.atomic import atomic_write_path
from miscgrasp_drake.errors import UserError

log = logging.getLogger(__name__)

#: Default density (kg/m³). VGN's own URDF masses imply 200–700 kg/m³ for its meshes (closed
#: surfaces of hollow boxes, bottles and toys); 500 gives 0.05–0.5 kg for typical 5–12 cm
#: household objects, about what a 2F-85 lifts in practice.
DEFAULT_DENSITY = 500.0
#: Static and dynamic Coulomb friction for object surfaces (rubber pads on plastic/cardboard).
DEFAULT_FRICTION = 0.8
#: Bump when the cache layout or the import algorithm changes; it is part of the cache key.
CACHE_VERSION = 1
#: Meshes whose largest extent exceeds this (in file units) are taken as millimetres by
#: ``units="auto"``: no graspable object is 5 m long, and none of the mm meshes is under 5 mm.
_AUTO_MM_THRESHOLD = 5.0
#: ``units="auto"`` refuses meshes larger than this (file units): 1 m even as millimetres.
_AUTO_MAX_MM = 1000.0
#: A given piece counts as convex when its volume is within this fraction of its hull's.
_CONVEX_TOLERANCE = 0.05
_MIN_VOLUME = 1e-9  # m³ (1 mm³): anything smaller is a degenerate mesh, not an object

_MESH_SUFFIXES = {".obj", ".stl", ".ply", ".off", ".glb", ".gltf"}

#: A mesh with more vertices is refused before it is parsed or decomposed (``max_vertices``;
#: ``objects import --max-vertices N`` or ``$MISCGRASP_MAX_VERTICES`` raise it): CoACD and
#: the repairs run for hours on a 1,000,000-vertex scan. The shipped sets' largest mesh has
#: 8,428 vertices (EGAD), YCB's ``google_16k`` about 16,000.
DEFAULT_MAX_VERTICES = 200_000
MAX_VERTICES_ENV = "MISCGRASP_MAX_VERTICES"


class ObjectImportError(UserError, RuntimeError):
    """An object could not be imported; the message names the offending file."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")

    def __reduce__(self):
        # An import fails in a benchmark's worker processes; the parent must unpickle it to
        # print its one line (the default reduce would call __init__ with the message alone).
        return type(self), (self.path, self.reason)


@dataclass(frozen=True)
class DecompositionParams:
    """CoACD settings, used only for meshes without a given convex decomposition.

    The reduced search (fewer MCTS iterations, coarser voxelisation than CoACD's defaults) is
    about 3× faster on EGAD meshes (≈7 s instead of ≈20 s) at the same piece count.
    """

    threshold: float = 0.05  # concavity threshold (fraction of the bounding-box diagonal)
    max_pieces: int = 16
    seed: int = 0
    resolution: int = 1000
    preprocess_resolution: int = 40
    mcts_iterations: int = 60
    mcts_max_depth: int = 2


@dataclass(frozen=True)
class ObjectAsset:
    """A cached, imported object. Geometry is in metres with the origin at the COM.

    Args:
        name: object name (file stem, or a registry entry name).
        set_name: name of the object set it came from ("" when imported directly).
        source_path: the URDF or mesh file that was imported.
        visual_mesh: cached OBJ for rendering (watertight unless ``mass_source`` says otherwise).
        collision_pieces: cached convex OBJ pieces.
        volume: m³ at scale 1 (= mass per unit density).
        com_source: COM in the source file's frame, in metres; the cached meshes are the source
            translated by ``-com_source``.
        inertia_unit: 3×3 inertia about the COM per unit density at scale 1 (m⁵).
        extents: axis-aligned bounding-box extents of the visual mesh (m).
        is_watertight: whether the source mass mesh was watertight as given (before repair).
        mass_source: how the volume was obtained: "mesh", "repaired", "collision_union",
            "convex_hull".
        decomposition: where the pieces came from: "given", "primitive", "coacd".
        density: kg/m³ used by :attr:`mass` and as the default of :meth:`to_sdf`.
        content_hash: the cache key.
        cache_path: the cache directory of this asset.
        from_cache: whether this import was served from the cache.
        repairs: what the import changed in the input beyond the documented processing
            (vertices dropped with ``accept_repairs``); empty for a file taken as it is.
    """

    name: str
    set_name: str
    source_path: Path
    visual_mesh: Path
    collision_pieces: tuple[Path, ...]
    volume: float
    com_source: tuple[float, float, float]
    inertia_unit: tuple[tuple[float, float, float], ...]
    extents: tuple[float, float, float]
    is_watertight: bool
    mass_source: str
    decomposition: str
    density: float
    content_hash: str
    cache_path: Path
    from_cache: bool = field(default=False, compare=False)
    repairs: tuple[str, ...] = ()

    @property
    def mass(self) -> float:
        """Mass (kg) at scale 1 and :attr:`density`."""
        return self.density * self.volume

    def mass_properties(
        self, scale: float = 1.0, *, mass: float | None = None, density: float | None = None
    ) -> tuple[float, np.ndarray]:
        """Mass (kg) and inertia about the COM (kg·m²) at a uniform ``scale``.

        At fixed density mass grows as s³ and inertia as s⁵; when ``mass`` is given the inertia
        is that of a uniform body of that mass (∝ mass·s²).
        """
        if not scale > 0:
            raise ValueError(f"scale must be positive, got {scale}")
        rho = self.density if density is None else density
        if mass is None:
            mass = rho * self.volume * scale**3
        inertia = np.asarray(self.inertia_unit) * (mass / self.volume) * scale**2
        return float(mass), inertia

    def to_sdf(
        self,
        scale: float = 1.0,
        model_name: str | None = None,
        *,
        mass: float | None = None,
        density: float | None = None,
        friction: float = DEFAULT_FRICTION,
        hydroelastic: bool = True,
    ) -> str:
        """SDFormat text for one free body, loadable with ``Parser.AddModelsFromString(s, "sdf")``.

        The body frame is the COM. Each convex piece is a ``<mesh>`` with
        ``<drake:declare_convex/>``; with ``hydroelastic`` the pieces are
        ``drake:rigid_hydroelastic``, so they touch the compliant gripper pads hydroelastically,
        while object–object and object–table pairs (rigid–rigid) fall back to point contact under
        the plant's ``hydroelastic_with_fallback`` model. Mesh URIs are absolute ``file://``
        URIs (Drake rejects plain paths in string-parsed SDFormat).

        Args:
            scale: uniform scale of the geometry.
            model_name: SDF model name (default: the asset name).
            mass: override the mass (kg); otherwise density·volume·scale³.
            density: override :attr:`density` (kg/m³).
            friction: static = dynamic Coulomb friction.
            hydroelastic: declare the pieces rigid hydroelastic.
        """
        m, inertia = self.mass_properties(scale, mass=mass, density=density)
        name = model_name or self.name
        s = f"{scale:.9g}"
        scale_xml = f"<scale>{s} {s} {s}</scale>"
        hydro = "\n          <drake:rigid_hydroelastic/>" if hydroelastic else ""
        collisions = "".join(
            f"""
      <collision name="collision_{i:03d}">
        <geometry><mesh><uri>file://{p}</uri>{scale_xml}<drake:declare_convex/></mesh></geometry>
        <drake:proximity_properties>{hydro}
          <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>
          <drake:mu_static>{friction:.6g}</drake:mu_static>
          <drake:mu_dynamic>{friction:.6g}</drake:mu_dynamic>
        </drake:proximity_properties>
      </collision>"""
            for i, p in enumerate(self.collision_pieces)
        )
        ix = {k: f"{inertia[a, b]:.9g}" for k, (a, b) in _INERTIA_KEYS.items()}
        return f"""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="{_xml_escape(name)}">
    <link name="body">
      <inertial>
        <mass>{m:.9g}</mass>
        <inertia>
          <ixx>{ix["ixx"]}</ixx><iyy>{ix["iyy"]}</iyy><izz>{ix["izz"]}</izz>
          <ixy>{ix["ixy"]}</ixy><ixz>{ix["ixz"]}</ixz><iyz>{ix["iyz"]}</iyz>
        </inertia>
      </inertial>
      <visual name="visual">
        <geometry><mesh><uri>file://{self.visual_mesh}</uri>{scale_xml}</mesh></geometry>
      </visual>{collisions}
    </link>
  </model>
</sdf>
"""


_INERTIA_KEYS = {
    "ixx": (0, 0), "iyy": (1, 1), "izz": (2, 2), "ixy": (0, 1), "ixz": (0, 2), "iyz": (1, 2),
}  # fmt: skip


def _xml_escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def default_cache_dir() -> Path:
    """``$MISCGRASP_CACHE_DIR/objects`` or ``~/.cache/miscgrasp_drake/objects``."""
    env = os.environ.get("MISCGRASP_CACHE_DIR")
    base = Path(env).expanduser() if env else Path.home() / ".cache" / "miscgrasp_drake"
    return base / "objects"


# ----------------------------------------------------------------------------- reading inputs


def _drop_nonfinite(path: Path, v: np.ndarray, faces: list[np.ndarray],
                    repairs: list[str] | None) -> list[np.ndarray]:
    """``faces`` without those that use a vertex with a NaN/inf coordinate. Such a vertex
    cannot be trusted, so it is refused unless ``repairs`` is a list (the caller accepted
    repairs), which then names what was dropped."""
    bad = ~np.isfinite(v).all(axis=1)
    if not bad.any():
        return faces
    kept = [f[~bad[f].any(axis=1)] for f in faces]
    n_faces = sum(len(f) for f in faces) - sum(len(f) for f in kept)
    what = (f"{int(bad.sum())} of {len(v)} vertices with NaN/inf coordinates (used by "
            f"{n_faces} faces)")
    if repairs is None:
        raise ObjectImportError(path, f"{what}: fix the file, or drop them with `miscgrasp "
                                      f"objects import --accept-repairs` (accept_repairs=True)")
    repairs.append(f"dropped {what}")
    log.warning("%s: dropped %s", path, what)
    return kept


def read_obj_groups(path: Path, repairs: list[str] | None = None) -> list[trimesh.Trimesh]:
    """Meshes of the ``o``/``g`` groups of an OBJ file (the whole file if it has no groups).

    Only ``v`` and ``f`` records are used; polygons are fan-triangulated, face indices may be
    ``v/vt/vn`` and negative. Duplicate vertices are merged, so texture seams do not break
    watertightness. Vertices with NaN/inf coordinates are refused (``ObjectImportError``)
    unless ``repairs`` is a list: then their faces are dropped and the list says so.
    """
    verts: list[list[float]] = []
    groups: list[list[list[int]]] = [[]]
    try:
        text = path.read_text(errors="replace")
    except OSError as e:
        raise ObjectImportError(path, f"cannot read ({e})") from e
    for number, line in enumerate(text.splitlines(), 1):
        try:
            if line.startswith("v "):
                xyz = [float(x) for x in line.split()[1:4]]
                if len(xyz) != 3:
                    raise ValueError("a vertex needs 3 coordinates")
                verts.append(xyz)
            elif line.startswith(("o ", "g ")):
                if groups[-1]:
                    groups.append([])
            elif line.startswith("f "):
                idx = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                groups[-1].extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
        except ValueError as e:
            raise ObjectImportError(path, f"line {number}: cannot read {line[:40]!r} ({e})") from e
    if not verts or not any(groups):
        raise ObjectImportError(path, "no vertices or faces")
    v = np.asarray(verts, dtype=float)
    faces = [np.asarray(f, dtype=np.int64).reshape(-1, 3) for f in groups if f]
    for f in faces:
        if f.min() < 0 or f.max() >= len(v):
            raise ObjectImportError(path, "face index out of range")
    meshes = []
    for f in _drop_nonfinite(path, v, faces, repairs):
        if len(f) == 0:
            continue
        used, inv = np.unique(f, return_inverse=True)
        meshes.append(trimesh.Trimesh(v[used], inv.reshape(-1, 3), process=True))
    if not meshes:
        raise ObjectImportError(path, "no faces left")
    return meshes


def _load_mesh_pieces(path: Path, repairs: list[str] | None = None) -> list[trimesh.Trimesh]:
    if not path.is_file():
        raise ObjectImportError(path, "file not found")
    if path.suffix.lower() == ".obj":
        return read_obj_groups(path, repairs)
    try:
        m = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise ObjectImportError(path, f"cannot load mesh ({e})") from e
    if len(m.faces) == 0:
        raise ObjectImportError(path, "no faces")
    (f,) = _drop_nonfinite(path, np.asarray(m.vertices), [np.asarray(m.faces)], repairs)
    if len(f) == 0:
        raise ObjectImportError(path, "no faces left")
    if len(f) < len(m.faces):
        m = trimesh.Trimesh(np.asarray(m.vertices), f, process=False)
        m.remove_unreferenced_vertices()
    return [m.process()]  # what trimesh.load(process=True) does


@dataclass
class _Inputs:
    """What an input file resolves to, before any processing."""

    files: list[Path]  # every file whose bytes define the object (for the cache key)
    visual: list[trimesh.Trimesh]  # pieces whose concatenation is the visual surface
    pieces: list[trimesh.Trimesh] | None  # given convex decomposition, if any
    decomposition: str
    visual_is_pieces: bool  # the visual *is* the decomposition (overlapping pieces)


def _origin_matrix(elem: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if elem is None:
        return T
    xyz = [float(x) for x in elem.get("xyz", "0 0 0").split()]
    rpy = [float(x) for x in elem.get("rpy", "0 0 0").split()]
    T = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
    T[:3, 3] = xyz
    return T


def _urdf_geometry(
    urdf: Path, elem: ET.Element, files: list[Path], repairs: list[str] | None = None
) -> tuple[list[trimesh.Trimesh], str]:
    """Meshes of one ``<visual>`` or ``<collision>`` element and their kind."""
    geom = elem.find("geometry")
    if geom is None or len(geom) == 0:
        raise ObjectImportError(urdf, f"<{elem.tag}> without <geometry>")
    g = geom[0]
    T = _origin_matrix(elem.find("origin"))
    try:
        if g.tag == "mesh":
            fn = g.get("filename", "")
            if fn.startswith("package://") or not fn:
                raise ObjectImportError(urdf, f"unsupported mesh filename {fn!r}")
            p = (urdf.parent / fn.removeprefix("file://")).resolve()
            files.append(p)
            meshes = _load_mesh_pieces(p, repairs)
            if g.get("scale"):
                S = np.diag([*(float(x) for x in g.get("scale").split()), 1.0])
                meshes = [m.copy().apply_transform(S) for m in meshes]
            kind = "mesh"
        elif g.tag == "box":
            meshes = [trimesh.creation.box([float(x) for x in g.get("size").split()])]
            kind = "primitive"
        elif g.tag == "cylinder":
            r, h = float(g.get("radius")), float(g.get("length"))
            meshes = [trimesh.creation.cylinder(radius=r, height=h, sections=48)]
            kind = "primitive"
        elif g.tag == "sphere":
            meshes = [trimesh.creation.icosphere(subdivisions=3, radius=float(g.get("radius")))]
            kind = "primitive"
        else:
            raise ObjectImportError(urdf, f"unsupported geometry <{g.tag}>")
    except (TypeError, ValueError, AttributeError) as e:
        raise ObjectImportError(urdf, f"bad <{g.tag}> attributes ({e})") from e
    return [m.copy().apply_transform(T) for m in meshes], kind


def _read_urdf(path: Path, repairs: list[str] | None = None) -> _Inputs:
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise ObjectImportError(path, f"broken URDF ({e})") from e
    links = [ln for ln in root.iter("link") if ln.find("visual") is not None]
    if root.tag != "robot" or len(links) != 1:
        raise ObjectImportError(path, "expected a <robot> with exactly one link with <visual>")
    files = [path]
    visual: list[trimesh.Trimesh] = []
    for v in links[0].findall("visual"):
        visual += _urdf_geometry(path, v, files, repairs)[0]
    pieces: list[trimesh.Trimesh] = []
    kinds = set()
    for c in links[0].findall("collision"):
        ms, kind = _urdf_geometry(path, c, files, repairs)
        pieces += ms
        kinds.add(kind)
    decomposition = "primitive" if kinds == {"primitive"} else "given"
    return _Inputs(files, visual, pieces or None, decomposition, visual_is_pieces=False)


def _read_inputs(path: Path, repairs: list[str] | None = None) -> _Inputs:
    suffix = path.suffix.lower()
    if suffix == ".urdf":
        if not path.is_file():
            raise ObjectImportError(path, "file not found")
        return _read_urdf(path, repairs)
    if suffix not in _MESH_SUFFIXES:
        raise ObjectImportError(path, f"unsupported file type {suffix!r}")
    groups = _load_mesh_pieces(path, repairs)
    # Several groups that are each convex = a given decomposition (Berkeley adversarial set).
    given = len(groups) > 1 and all(_convexity_excess(g) <= _CONVEX_TOLERANCE for g in groups)
    return _Inputs([path], groups, groups if given else None, "given" if given else "coacd", given)


# ----------------------------------------------------------------------------- processing


def _convexity_excess(m: trimesh.Trimesh) -> float:
    """1 − V(mesh)/V(hull) for a closed piece (0 = convex); ∞ for open or degenerate pieces."""
    try:
        hv = m.convex_hull.volume
    except Exception:  # qhull fails on flat point sets
        return float("inf")
    if not m.is_watertight or hv <= 0:
        return float("inf")
    return 1.0 - abs(m.volume) / hv


def _hull(m: trimesh.Trimesh) -> trimesh.Trimesh | None:
    try:
        h = m.convex_hull
    except Exception:
        return None
    return h if h.volume > _MIN_VOLUME * 1e-3 else None


def _union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh | None:
    """Watertight boolean union (manifold3d), or None if it fails."""
    try:
        u = meshes[0] if len(meshes) == 1 else trimesh.boolean.union(meshes, engine="manifold")
    except Exception as e:
        log.debug("union failed: %s", e)
        return None
    return u if u.is_watertight and u.volume > 0 else None


def _drop_face_pairs(m: trimesh.Trimesh) -> None:
    """Remove every face that appears twice (with either winding): zero-volume fins such as
    the face + reversed face pairs in EGAD B4/B5/C5/D4, which make the surface non-manifold."""
    _, inv, counts = np.unique(np.sort(m.faces, axis=1), axis=0, return_inverse=True,
                               return_counts=True)  # fmt: skip
    keep = counts[inv.ravel()] == 1
    if not keep.all():
        m.update_faces(keep)
        m.remove_unreferenced_vertices()


def _repair(m: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """A watertight copy of ``m`` (drop fins, degenerate faces, fix normals, fill holes), or
    None if it stays open."""
    m = m.copy()
    m.merge_vertices(merge_tex=True, merge_norm=True)
    _drop_face_pairs(m)
    m.update_faces(m.nondegenerate_faces())
    m.remove_unreferenced_vertices()
    trimesh.repair.fix_normals(m)
    trimesh.repair.fill_holes(m)
    if len(m.faces) and m.is_watertight and abs(m.volume) > 0:
        if m.volume < 0:
            m.invert()
        return m
    return None


def _coacd(mesh: trimesh.Trimesh, params: DecompositionParams, path: Path) -> list[trimesh.Trimesh]:
    import coacd  # heavy; only needed for meshes without a decomposition

    coacd.set_log_level("error")
    t = time.perf_counter()
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=params.threshold,
        max_convex_hull=params.max_pieces,
        seed=params.seed,
        resolution=params.resolution,
        preprocess_resolution=params.preprocess_resolution,
        mcts_iterations=params.mcts_iterations,
        mcts_max_depth=params.mcts_max_depth,
    )
    pieces = [h for v, f in parts if (h := _hull(trimesh.Trimesh(v, f))) is not None]
    log.info("CoACD %s: %d pieces in %.1f s", path.name, len(pieces), time.perf_counter() - t)
    if not pieces:
        raise ObjectImportError(path, "CoACD produced no pieces")
    return pieces


def _vertex_count(path: Path) -> int | None:
    """The vertices a mesh file declares, read without parsing it (None: not known cheaply,
    e.g. glTF): OBJ ``v`` lines, a PLY or OFF header, 3 per binary STL triangle, ASCII
    STL ``vertex`` lines."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".obj":
            data = path.read_bytes()
            return data.count(b"\nv ") + data.startswith(b"v ")
        if suffix == ".ply":
            with open(path, "rb") as f:
                for _ in range(64):
                    line = f.readline()
                    if line.startswith(b"element vertex"):
                        return int(line.split()[2])
                    if not line or line.startswith(b"end_header"):
                        return None
        if suffix == ".off":
            with open(path, "rb") as f:
                lines = [ln for ln in (f.readline() for _ in range(8)) if ln.strip()
                         and not ln.startswith(b"#")]
            head = lines[0].split()
            counts = head[1:] if head[0].upper().endswith(b"OFF") and len(head) > 1 else \
                lines[1].split()
            return int(counts[0])
        if suffix == ".stl":
            data = path.read_bytes()
            if data[:5].lower() == b"solid" and b"facet" in data[:1000]:
                return data.count(b"vertex")
            if len(data) >= 84:
                return 3 * int.from_bytes(data[80:84], "little")
    except (OSError, ValueError, IndexError):
        return None  # the parser says what is wrong with the file
    return None


def max_vertices_default() -> int:
    """``$MISCGRASP_MAX_VERTICES`` if set, else ``DEFAULT_MAX_VERTICES``."""
    text = os.environ.get(MAX_VERTICES_ENV, "").strip()
    if not text:
        return DEFAULT_MAX_VERTICES
    try:
        value = int(text)
    except ValueError:
        raise UserError(f"${MAX_VERTICES_ENV}: expected an integer, got {text!r}") from None
    if value < 1:
        raise UserError(f"${MAX_VERTICES_ENV} must be ≥ 1, got {value}")
    return value


def _check_vertices(path: Path, files: list[Path], count: int | None, limit: int) -> None:
    """Refuses an input of more than ``limit`` vertices (``count``: known after parsing;
    else each mesh file's declared count)."""
    counts = [(count, path)] if count is not None else \
        [(_vertex_count(f), f) for f in files if f.suffix.lower() in _MESH_SUFFIXES]
    total = sum(c for c, _ in counts if c is not None)
    if total > limit:
        big = max((c or 0, f) for c, f in counts)[1]
        raise ObjectImportError(big, f"{total:,} vertices, more than the limit of {limit:,} "
                                     f"(decomposing it would take hours): simplify the mesh, or "
                                     f"raise the limit (`miscgrasp objects import --max-vertices "
                                     f"N`, ${MAX_VERTICES_ENV}, import_object(max_vertices=N))")


def _input_files(path: Path) -> list[Path]:
    """Every file whose bytes define the object, found without parsing any mesh (cheap)."""
    if not path.is_file():
        raise ObjectImportError(path, "file not found")
    if path.suffix.lower() != ".urdf":
        return [path]
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise ObjectImportError(path, f"broken URDF ({e})") from e
    files = [path]
    for m in root.iter("mesh"):
        p = (path.parent / m.get("filename", "").removeprefix("file://")).resolve()
        if not p.is_file():
            raise ObjectImportError(path, f"mesh file not found: {p}")
        files.append(p)
    return files


def _content_hash(files: list[Path], units: str, params: DecompositionParams) -> str:
    h = hashlib.sha256(f"miscgrasp-object-v{CACHE_VERSION}|units={units}".encode())
    h.update(repr(dataclasses.astuple(params)).encode())
    for f in files:
        h.update(f.name.encode() + b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def _unit_factor(path: Path, units: str, inputs: _Inputs) -> float:
    """Metres per file unit. ``auto``: URDF is SI; a mesh whose largest extent is at most
    ``_AUTO_MM_THRESHOLD`` is metres, one up to ``_AUTO_MAX_MM`` millimetres (said at WARNING
    level, so the guess is never silent); anything larger is no graspable object in either
    unit and is refused: pass ``units`` explicitly."""
    if units == "m":
        return 1.0
    if units == "mm":
        return 1e-3
    if units != "auto":
        raise ValueError(f"units must be 'auto', 'm' or 'mm', got {units!r}")
    if path.suffix.lower() == ".urdf":
        return 1.0  # URDF is SI by definition
    extent = float(np.ptp(np.vstack([m.vertices for m in inputs.visual]), axis=0).max())
    if extent > _AUTO_MAX_MM:
        raise ObjectImportError(
            path, f"largest extent {extent:.4g} file units: {extent:.4g} m or "
                  f"{extent / 1000:.4g} m if millimetres, neither a graspable object; check the "
                  f"file's units and pass them (`--units m|mm`, import_object(units=...))")
    if extent > _AUTO_MM_THRESHOLD:
        log.warning("%s: largest extent %.4g > %g, read as millimetres (%.4g m); pass "
                    "units='m' (--units m) if it is metres", path, extent, _AUTO_MM_THRESHOLD,
                    extent / 1000)
        return 1e-3
    return 1.0


def _build(path: Path, inputs: _Inputs, unit: float, params: DecompositionParams, out: Path):
    """Process the inputs and write the cache files into ``out``; return the metadata dict."""
    S = np.diag([unit, unit, unit, 1.0])
    visual = trimesh.util.concatenate([m.copy().apply_transform(S) for m in inputs.visual])
    pieces = [m.copy().apply_transform(S) for m in inputs.pieces] if inputs.pieces else None
    if pieces is not None:
        hulls = []
        for i, p in enumerate(pieces):
            excess = _convexity_excess(p)
            if excess > _CONVEX_TOLERANCE:
                log.warning("%s: given collision piece %d is not convex (%.0f%% below its hull "
                            "volume); using its hull", path, i, 100 * min(excess, 1.0))  # fmt: skip
            if (h := _hull(p)) is not None:
                hulls.append(h)
        if not hulls:
            raise ObjectImportError(path, "all collision pieces are degenerate (zero volume)")
        pieces = hulls

    # Mass mesh: the watertight visual, a repaired one, the union of pieces, or the hull.
    watertight = bool(visual.is_watertight) and not inputs.visual_is_pieces
    mass_mesh, mass_source = None, "mesh"
    if inputs.visual_is_pieces:
        mass_mesh, mass_source = _union(pieces), "collision_union"
    elif watertight:
        mass_mesh = visual
        if mass_mesh.volume < 0:
            mass_mesh.invert()
    else:
        mass_mesh, mass_source = _repair(visual), "repaired"
    if mass_mesh is None or abs(mass_mesh.volume) < _MIN_VOLUME:
        if float(visual.extents.min()) < 1e-6 or _hull(visual) is None:
            raise ObjectImportError(path, "zero-volume mesh (flat or degenerate)")
    if pieces is None:
        # CoACD wants a closed manifold: the mass mesh when we have one.
        pieces = _coacd(mass_mesh if mass_mesh is not None else visual, params, path)
    if mass_mesh is None:
        mass_mesh, mass_source = _union(pieces), "collision_union"
    if mass_mesh is None:
        mass_mesh, mass_source = _hull(visual), "convex_hull"
        log.warning("%s: not watertight and not repairable; mass from its convex hull", path)
    if mass_mesh is None or mass_mesh.volume < _MIN_VOLUME:
        raise ObjectImportError(path, "zero-volume mesh")
    if mass_source != "mesh":
        log.info("%s: mass properties from %s", path, mass_source)
    if inputs.visual_is_pieces or mass_source == "repaired":
        visual = mass_mesh  # a closed surface renders (and fuses into a TSDF) better

    mass_mesh.density = 1.0
    com = np.asarray(mass_mesh.center_mass, dtype=float)
    inertia = np.asarray(mass_mesh.moment_inertia, dtype=float)  # about the COM
    T = trimesh.transformations.translation_matrix(-com)
    visual = visual.copy().apply_transform(T)
    # Normals are required: Drake's VTK renderer refuses an OBJ without ``vn`` lines
    # ("OBJ has no normals"), which broke GraspWorld(renderer=True) (fix by the benchmark issue).
    visual.export(out / "visual.obj", include_normals=True, include_texture=False)
    names = []
    for i, p in enumerate(pieces):
        names.append(f"collision_{i:03d}.obj")
        p.copy().apply_transform(T).export(out / names[-1], include_normals=False)
    return {
        "cache_version": CACHE_VERSION,
        "source_path": str(path),
        "unit": unit,
        "volume": float(mass_mesh.volume),
        "com_source": com.tolist(),
        "inertia_unit": inertia.tolist(),
        "extents": [float(x) for x in visual.extents],
        "is_watertight": watertight,
        "mass_source": mass_source,
        "decomposition": inputs.decomposition,
        "collision_pieces": names,
    }


def _tmp_prefix(name: str, pid: int | None = None) -> str:
    """Temp folders name their host and process, so that a later import can tell the
    leftovers of a killed one (``_remove_stale_tmp``) from a live writer's."""
    return f".tmp-{name}.pid{os.getpid() if pid is None else pid}@{socket.gethostname()}."


#: ``_tmp_prefix`` and mkdtemp's random letters (which hold no dot).
_TMP_OWNER = re.compile(r"^\.tmp-.+\.pid(?P<pid>\d+)@(?P<host>.+)\.[a-z0-9_]+$")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _remove_stale_tmp(cache: Path) -> None:
    """Removes the temp folders of imports on this host whose process is gone (killed with
    -9 or SIGTERM, which no ``finally`` outlives)."""
    host = socket.gethostname()
    for tmp in cache.glob(".tmp-*"):
        m = _TMP_OWNER.match(tmp.name)
        if m and m["host"] == host and int(m["pid"]) != os.getpid() \
                and not _pid_alive(int(m["pid"])):
            shutil.rmtree(tmp, ignore_errors=True)
            log.info("removed %s, left by a killed import", tmp)


def _write_atomically(final: Path, write) -> None:
    """Call ``write(tmp_dir)`` then rename ``tmp_dir`` to ``final``; the temp folder is
    removed whatever happens (a failure, Ctrl-C); one left by a killed process is removed by
    the next import into the cache."""
    final.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_tmp(final.parent)
    tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(final.name), dir=final.parent))
    try:
        write(tmp)
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / "asset.json").is_file():  # not a concurrent writer's finished entry
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)  # gone after a rename; else the partial entry


def _ensure_visual_normals(visual: Path) -> None:
    """Adds vertex normals to a cached ``visual.obj`` written before they were exported.

    Cache entries written without ``vn`` lines are rejected by Drake's VTK renderer;
    rewriting the one file (atomically) avoids recomputing the convex decomposition.
    """
    with open(visual) as f:
        if any(line.startswith("vn ") for line in f):
            return
    mesh = trimesh.load(visual, force="mesh", process=False)
    atomic_write_path(visual, lambda tmp: mesh.export(tmp, file_type="obj", include_normals=True,
                                                      include_texture=False))


def import_object(
    source_path: str | Path,
    *,
    units: str = "auto",
    density: float = DEFAULT_DENSITY,
    cache_dir: str | Path | None = None,
    name: str | None = None,
    set_name: str = "",
    decomposition: DecompositionParams | None = None,
    accept_repairs: bool = False,
    max_vertices: int | None = None,
) -> ObjectAsset:
    """Import a URDF (VGN layout or primitives) or a bare mesh, using the cache when possible.

    Args:
        source_path: ``NAME.urdf`` or a mesh file (``.obj``, ``.stl``, ``.ply``, ...).
        units: "m", "mm", or "auto" (URDF: m; mesh: mm when its largest extent exceeds 5).
        density: kg/m³ (not part of the cache key).
        cache_dir: cache root (default :func:`default_cache_dir`).
        name: asset name (default: the file stem).
        set_name: name of the set the object belongs to.
        decomposition: CoACD settings for meshes without a convex decomposition.
        accept_repairs: drop vertices with NaN/inf coordinates (and their faces) instead of
            refusing the file; ``ObjectAsset.repairs`` says what was dropped. A cache entry
            made with it serves later imports of the same bytes.
        max_vertices: refuse an input of more vertices, checked before it is parsed (default
            ``$MISCGRASP_MAX_VERTICES`` or ``DEFAULT_MAX_VERTICES``); cached entries are
            served whatever their size.

    Raises:
        ObjectImportError: unreadable/broken input, degenerate or zero-volume mesh.
    """
    path = Path(source_path).expanduser().resolve()
    if not density > 0:
        raise ValueError(f"density must be positive, got {density}")
    params = decomposition or DecompositionParams()
    if units not in ("auto", "m", "mm"):
        raise ValueError(f"units must be 'auto', 'm' or 'mm', got {units!r}")
    files = _input_files(path)
    key = _content_hash(files, units, params)
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    entry = root / f"{path.stem}-{key[:16]}"
    meta_file = entry / "asset.json"
    from_cache = meta_file.is_file()
    if not from_cache:
        limit = max_vertices_default() if max_vertices is None else int(max_vertices)
        if limit < 1:
            raise ValueError(f"max_vertices must be ≥ 1, got {limit}")
        _check_vertices(path, files, None, limit)  # before parsing: declared counts
        # A CoACD decomposition takes up to a core-minute a mesh: say why the first run of
        # an object set on a machine is slow, and where its result goes.
        log.info("%s: building its collision geometry (first use on this machine, cached "
                 "in %s)", path.name, entry)

        def write(tmp: Path) -> None:
            t0 = time.perf_counter()
            repairs: list[str] | None = [] if accept_repairs else None
            inputs = _read_inputs(path, repairs)
            _check_vertices(path, files, sum(len(m.vertices) for m in inputs.visual), limit)
            unit = _unit_factor(path, units, inputs)
            meta = _build(path, inputs, unit, params, tmp)
            meta["repairs"] = repairs or []
            meta["content_hash"] = key
            meta["build_s"] = round(time.perf_counter() - t0, 4)  # for reports of cold imports
            (tmp / "asset.json").write_text(json.dumps(meta, indent=1))  # written last

        _write_atomically(entry, write)
    meta = json.loads(meta_file.read_text())
    _ensure_visual_normals(entry / "visual.obj")
    return ObjectAsset(
        name=name or path.stem,
        set_name=set_name,
        source_path=path,
        visual_mesh=entry / "visual.obj",
        collision_pieces=tuple(entry / n for n in meta["collision_pieces"]),
        volume=meta["volume"],
        com_source=tuple(meta["com_source"]),
        inertia_unit=tuple(tuple(r) for r in meta["inertia_unit"]),
        extents=tuple(meta["extents"]),
        is_watertight=meta["is_watertight"],
        mass_source=meta["mass_source"],
        decomposition=meta["decomposition"],
        density=density,
        content_hash=key,
        cache_path=entry,
        from_cache=from_cache,
        repairs=tuple(meta.get("repairs", ())),
    )
