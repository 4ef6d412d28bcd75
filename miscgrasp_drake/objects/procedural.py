"""The embedded procedural object set: 24 shapes generated in code, shipped with the package.

Every shape is a union of convex pieces (each the convex hull of a point set), so its convex
decomposition is exact by construction: an L is two boxes, a ring twelve tube segments. The
generator writes each shape in the VGN layout (``NAME.urdf``, ``NAME_visual.obj`` = the watertight
manifold3d union of the pieces, ``NAME_collision.obj`` = one ``o piece_N`` group per piece) into
the cache, and the registry imports those files through :func:`~.assets.import_object` like any
other URDF, so the procedural set exercises the same code path as the VGN sets.

Sizes are chosen for the Robotiq 2F-85 (0.085 m opening): most shapes fit between the fingers
in several orientations, and a few (long box, plate, disk, wide cone, square ring, T) are wider
than the opening on some sides and graspable only across their narrow side.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from miscgrasp_drake.atomic import atomic_write_text

log = logging.getLogger(__name__)

#: Bump when any shape changes (it names the generated folder, hence the cache entries).
PROCEDURAL_VERSION = 1
_N = 32  # polygon sides for round shapes


def _hull(points) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def _box(size, center=(0, 0, 0)) -> trimesh.Trimesh:
    c = np.array(center, dtype=float)
    h = np.array(size, dtype=float) / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    return _hull(c + corners * h)


def _circle(r, z, n=_N, phase=0.0):
    a = phase + np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, z)], axis=1)


def _prism(n_sides, r, h, phase=0.0) -> trimesh.Trimesh:
    return _hull(np.vstack([_circle(r, -h / 2, n_sides, phase), _circle(r, h / 2, n_sides, phase)]))


def _cylinder(r, h) -> trimesh.Trimesh:
    return _prism(_N, r, h)


def _cone(r, h) -> trimesh.Trimesh:
    return _hull(np.vstack([_circle(r, -h / 2), [[0, 0, h / 2]]]))


def _sphere(r, scale=(1, 1, 1)) -> trimesh.Trimesh:
    return _hull(trimesh.creation.icosphere(subdivisions=3, radius=r).vertices * np.array(scale))


def _capsule(r, length) -> trimesh.Trimesh:
    s = trimesh.creation.icosphere(subdivisions=3, radius=r).vertices
    return _hull(np.vstack([s + [0, 0, length / 2], s - [0, 0, length / 2]]))


def _wedge(a, b, depth) -> trimesh.Trimesh:
    tri = np.array([[0, 0], [a, 0], [0, b]]) - [a / 3, b / 3]
    return _hull([[x, y, z] for x, y in tri for z in (-depth / 2, depth / 2)])


def _ring_grid(major, minor, n_seg, n_tube=16) -> np.ndarray:
    """(n_seg, n_tube, 3) vertices of a polyhedral torus."""
    t = 2 * np.pi * np.arange(n_tube) / n_tube
    phi = 2 * np.pi * np.arange(n_seg) / n_seg
    rr = major + minor * np.cos(t)
    return np.stack(
        [
            np.outer(np.cos(phi), rr),
            np.outer(np.sin(phi), rr),
            np.tile(minor * np.sin(t), (n_seg, 1)),
        ],
        axis=-1,
    )


def _ring(major, minor, n_seg=12) -> list[trimesh.Trimesh]:
    """A torus as ``n_seg`` convex tube segments (hulls of consecutive cross-section polygons;
    mirror-symmetric, so their side faces are planar and they tile the polyhedral torus)."""
    g = _ring_grid(major, minor, n_seg)
    return [_hull(np.vstack([g[k], g[(k + 1) % n_seg]])) for k in range(n_seg)]


def _ring_surface(major, minor, n_seg=12) -> trimesh.Trimesh:
    """The polyhedral torus that the pieces of :func:`_ring` tile exactly.

    A boolean union of pieces that share whole faces leaves near-coincident vertices, hence
    this direct construction.
    """
    g = _ring_grid(major, minor, n_seg)
    n_tube = g.shape[1]
    idx = np.arange(n_seg * n_tube).reshape(n_seg, n_tube)
    a, b = idx, np.roll(idx, -1, axis=0)
    c, d = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
    faces = np.concatenate(
        [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
    )
    m = trimesh.Trimesh(g.reshape(-1, 3), faces, process=True)
    if m.volume < 0:
        m.invert()
    return m


#: name -> builder of its convex pieces (metres). Order is the set's order.
SHAPES: dict[str, Callable[[], list[trimesh.Trimesh]]] = {
    "box_small": lambda: [_box((0.03, 0.03, 0.03))],
    "box_medium": lambda: [_box((0.05, 0.04, 0.03))],
    "box_long": lambda: [_box((0.12, 0.04, 0.03))],
    "plate": lambda: [_box((0.10, 0.10, 0.015))],
    "cylinder_thin": lambda: [_cylinder(0.01, 0.10)],
    "cylinder_can": lambda: [_cylinder(0.033, 0.10)],
    "disk": lambda: [_cylinder(0.05, 0.02)],
    "capsule_small": lambda: [_capsule(0.015, 0.04)],
    "capsule_long": lambda: [_capsule(0.018, 0.09)],
    "sphere_small": lambda: [_sphere(0.02)],
    "sphere_large": lambda: [_sphere(0.037)],
    "ellipsoid": lambda: [_sphere(0.03, (1.3, 1.0, 0.6))],
    "cone": lambda: [_cone(0.03, 0.07)],
    "cone_wide": lambda: [_cone(0.05, 0.04)],
    "wedge": lambda: [_wedge(0.06, 0.04, 0.04)],
    "prism_triangular": lambda: [_prism(3, 0.03, 0.06)],
    "prism_hexagonal": lambda: [_prism(6, 0.025, 0.06)],
    "l_shape": lambda: [_box((0.08, 0.03, 0.03), (0.025, 0, 0)), _box((0.03, 0.06, 0.03), (0, 0.045, 0))],
    "t_shape": lambda: [_box((0.10, 0.03, 0.03)), _box((0.03, 0.07, 0.03), (0, -0.05, 0))],
    "u_shape": lambda: [
        _box((0.08, 0.025, 0.03)),
        _box((0.025, 0.05, 0.03), (-0.0275, 0.0375, 0)),
        _box((0.025, 0.05, 0.03), (0.0275, 0.0375, 0)),
    ],
    "ring": lambda: _ring(0.03, 0.01),
    "square_frame": lambda: [
        _box((0.10, 0.02, 0.02), (0, 0.04, 0)),
        _box((0.10, 0.02, 0.02), (0, -0.04, 0)),
        _box((0.02, 0.10, 0.02), (0.04, 0, 0)),
        _box((0.02, 0.10, 0.02), (-0.04, 0, 0)),
    ],
    "dumbbell": lambda: [
        _sphere(0.022, (1, 1, 1)).apply_translation((0, 0, 0.04)),
        _sphere(0.022, (1, 1, 1)).apply_translation((0, 0, -0.04)),
        _cylinder(0.01, 0.08),
    ],
    "hammer": lambda: [_box((0.025, 0.025, 0.12)), _box((0.08, 0.03, 0.03), (0.015, 0, 0.06))],
}  # fmt: skip

#: shapes whose surface is built directly rather than as the boolean union of the pieces
_SURFACES: dict[str, Callable[[], trimesh.Trimesh]] = {"ring": lambda: _ring_surface(0.03, 0.01)}

_URDF = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="base_link">
    <visual><geometry><mesh filename="{name}_visual.obj"/></geometry></visual>
    <collision><geometry><mesh filename="{name}_collision.obj"/></geometry></collision>
  </link>
</robot>
"""


def build_shape(name: str) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """(watertight visual mesh, convex pieces) of one procedural shape."""
    pieces = SHAPES[name]()
    if name in _SURFACES:
        visual = _SURFACES[name]()
    elif len(pieces) == 1:
        visual = pieces[0]
    else:
        visual = trimesh.boolean.union(pieces, engine="manifold")
    if not visual.is_watertight:
        raise RuntimeError(f"procedural shape {name} is not watertight")
    return visual, pieces


def _pieces_obj(pieces: list[trimesh.Trimesh]) -> str:
    lines, offset = [], 1
    for i, p in enumerate(pieces):
        lines.append(f"o piece_{i}")
        lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in p.vertices]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in p.faces]
        offset += len(p.vertices)
    return "\n".join(lines) + "\n"


def _write_if_changed(path: Path, text: str) -> None:
    if path.is_file() and path.read_text() == text:
        return
    atomic_write_text(path, text)  # readers never see a partial file


def write_procedural_set(cache_dir: str | Path | None = None) -> list[Path]:
    """Generate (deterministically) the URDFs of the procedural set; return their paths.

    Files are only rewritten when their content changes, so the import cache keeps hitting.
    """
    from .assets import default_cache_dir

    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    out = root / f"procedural-src-v{PROCEDURAL_VERSION}"
    out.mkdir(parents=True, exist_ok=True)
    urdfs = []
    for name in SHAPES:
        urdf = out / f"{name}.urdf"
        if not urdf.is_file():  # the URDF is written last: its presence means all three exist
            visual, pieces = build_shape(name)
            _write_if_changed(out / f"{name}_visual.obj", _pieces_obj([visual]))
            _write_if_changed(out / f"{name}_collision.obj", _pieces_obj(pieces))
            _write_if_changed(urdf, _URDF.format(name=name))
        urdfs.append(urdf)
    log.debug("procedural set in %s", out)
    return urdfs
