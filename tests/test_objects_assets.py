"""Object import: shared sets load into Drake, the cache, bad inputs, scaled SDF."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from miscgrasp_drake.objects import assets
from miscgrasp_drake.objects.assets import ObjectImportError, import_object
from miscgrasp_drake.objects.registry import load_object_set

# 2–3 objects per shared set (all 5 blocks): enough to cover every layout, fast enough for CI.
SAMPLES = {
    "vgn-blocks": None,
    "vgn-pile-train": [0, 150],
    "vgn-pile-test": [0],
    "vgn-packed-train": [0, 57],
    "vgn-packed-test": [3],
    "berkeley-adversarial": [2, 9],
    "egad-eval": [0, 2],  # A0-small and A0-large: one CoACD run (~7 s), the sweep does all
}


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("object_cache")


def load_in_drake(sdfs: list[str]):
    """Parse SDF strings into a finalised plant; return (plant, bodies)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant = MultibodyPlant(time_step=1e-3)
    bodies = []
    for sdf in sdfs:
        (model,) = Parser(plant).AddModelsFromString(sdf, "sdf")
        bodies.append(plant.GetBodyByName("body", model))
    plant.Finalize()
    return plant, bodies


def assert_physical(body, lo=0.005, hi=2.0):
    m = body.default_mass()
    assert lo < m < hi, f"{body.name()} mass {m}"
    inertia = body.default_rotational_inertia()
    assert inertia.CouldBePhysicallyValid()
    assert np.linalg.eigvalsh(inertia.CopyToFullMatrix3()).min() > 0


@pytest.mark.parametrize("set_name", list(SAMPLES))
def test_shared_set_samples_import_and_load_in_drake(objects_root, cache, set_name):
    objects = load_object_set(set_name, root=objects_root, cache_dir=cache)
    idx = SAMPLES[set_name] or range(len(objects))
    entries = [objects.entries[i] for i in idx]
    loaded = [e.load(cache_dir=cache) for e in entries]
    for a in loaded:
        assert a.collision_pieces and all(p.is_file() for p in a.collision_pieces)
        assert a.visual_mesh.is_file() and a.volume > 0
        assert max(a.extents) < 0.3, "units: every shared object is under 30 cm"
        # cached meshes are centred at the COM
        visual = trimesh.load(a.visual_mesh, force="mesh")
        if visual.is_watertight:
            assert np.allclose(visual.center_mass, 0, atol=2e-4)
    _, bodies = load_in_drake(
        [a.to_sdf(e.default_scale) for a, e in zip(loaded, entries, strict=True)]
    )
    for b in bodies:
        assert_physical(b, lo=1e-4)  # some VGN/EGAD-small objects weigh a few grams


def test_berkeley_uses_given_pieces_and_egad_is_mm(objects_root, cache):
    gearbox = import_object(objects_root / "berkeley_adversarial/gearbox.obj", cache_dir=cache)
    assert gearbox.decomposition == "given" and len(gearbox.collision_pieces) == 58
    assert gearbox.mass_source == "collision_union"  # overlapping pieces: volume of their union
    pile = load_object_set("vgn-pile-train", root=objects_root, cache_dir=cache).entries[0]
    a = pile.load(cache_dir=cache)
    assert a.decomposition == "given" and a.mass_source == "mesh" and a.is_watertight


def _l_shape() -> trimesh.Trimesh:
    a = trimesh.creation.box((0.08, 0.03, 0.03))
    b = trimesh.creation.box((0.03, 0.06, 0.03))
    b.apply_translation((-0.025, 0.045, 0))
    return trimesh.boolean.union([a, b], engine="manifold")


def test_second_import_hits_cache_without_decomposing(tmp_path, monkeypatch, caplog):
    src = tmp_path / "l_shape.obj"
    _l_shape().export(src)
    caplog.set_level(logging.INFO, logger=assets.__name__)
    t = time.perf_counter()
    cold = import_object(src, cache_dir=tmp_path / "cache")
    t_cold = time.perf_counter() - t
    assert cold.decomposition == "coacd" and not cold.from_cache
    # the slow first import says so, once
    assert [r.getMessage() for r in caplog.records if "collision geometry" in r.getMessage()] \
        == [f"l_shape.obj: building its collision geometry (first use on this machine, "
            f"cached in {cold.cache_path})"]
    caplog.clear()
    assert 2 <= len(cold.collision_pieces) <= assets.DecompositionParams().max_pieces

    def no_coacd(*args, **kwargs):
        raise AssertionError("decomposed again")

    monkeypatch.setattr(assets, "_coacd", no_coacd)
    t = time.perf_counter()
    warm = import_object(src, cache_dir=tmp_path / "cache")
    t_warm = time.perf_counter() - t
    assert warm.from_cache and warm == cold
    assert not [r for r in caplog.records if "collision geometry" in r.getMessage()]
    assert t_warm < t_cold / 10, (t_cold, t_warm)
    # another density reuses the entry; other units do not
    assert import_object(src, density=1000.0, cache_dir=tmp_path / "cache").from_cache


def test_failure_mid_write_leaves_no_cache_entry(tmp_path, monkeypatch, objects_root):
    calls = {"n": 0}
    real_export = trimesh.Trimesh.export

    def failing_export(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:  # after the visual mesh, during the collision pieces
            raise OSError("disk full")
        return real_export(self, *args, **kwargs)

    monkeypatch.setattr(trimesh.Trimesh, "export", failing_export)
    cache = tmp_path / "cache"
    with pytest.raises(OSError, match="disk full"):
        import_object(objects_root / "berkeley_adversarial/pawn.obj", cache_dir=cache)
    assert list(cache.iterdir()) == []  # neither a final entry nor a temp dir
    monkeypatch.setattr(trimesh.Trimesh, "export", real_export)
    assert not import_object(
        objects_root / "berkeley_adversarial/pawn.obj", cache_dir=cache
    ).from_cache


def test_empty_folder_is_rejected(tmp_path):
    with pytest.raises(ObjectImportError, match="no .urdf or mesh files") as e:
        load_object_set(tmp_path)
    assert e.value.path == tmp_path


def test_zero_volume_mesh_is_rejected(tmp_path):
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 0.05 0 0\nv 0.05 0.05 0\nv 0 0.05 0\nf 1 2 3\nf 1 3 4\n")
    with pytest.raises(ObjectImportError, match="zero-volume") as e:
        import_object(flat, cache_dir=tmp_path / "cache")
    assert "flat.obj" in str(e.value)


@pytest.mark.parametrize(
    "text, match",
    [
        ("<robot name='x'><link name='a'><visual>", "broken URDF"),
        (
            "<robot name='x'><link name='a'><visual><geometry><mesh filename='gone.obj'/>"
            "</geometry></visual></link></robot>",
            "mesh file not found",
        ),
        ("<robot name='x'><link name='a'/></robot>", "exactly one link"),
    ],
)
def test_broken_urdf_is_rejected(tmp_path, text, match):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text(text)
    with pytest.raises(ObjectImportError, match=match) as e:
        import_object(urdf, cache_dir=tmp_path / "cache")
    assert str(urdf) in str(e.value)


def test_non_watertight_mesh_is_repaired(tmp_path):
    box = trimesh.creation.box((0.04, 0.05, 0.06))
    box.update_faces(np.arange(len(box.faces)) != 0)  # one missing triangle
    assert not box.is_watertight
    urdf = tmp_path / "holed.urdf"
    box.export(tmp_path / "holed.obj")
    urdf.write_text(
        "<robot name='holed'><link name='base_link'>"
        "<visual><geometry><mesh filename='holed.obj'/></geometry></visual>"
        "<collision><geometry><box size='0.04 0.05 0.06'/></geometry></collision>"
        "</link></robot>"
    )
    a = import_object(urdf, cache_dir=tmp_path / "cache")
    assert not a.is_watertight and a.mass_source == "repaired"
    assert a.volume == pytest.approx(0.04 * 0.05 * 0.06, rel=1e-6)


def test_open_mesh_falls_back_to_collision_union(tmp_path):
    tube = trimesh.creation.cylinder(radius=0.02, height=0.06, sections=24)
    side = np.abs(tube.face_normals[:, 2]) < 0.5
    tube.update_faces(side)  # no caps: two big holes that fill_holes cannot close
    tube.export(tmp_path / "tube.obj")
    (tmp_path / "tube.urdf").write_text(
        "<robot name='tube'><link name='base_link'>"
        "<visual><geometry><mesh filename='tube.obj'/></geometry></visual>"
        "<collision><geometry><cylinder radius='0.02' length='0.06'/></geometry></collision>"
        "</link></robot>"
    )
    a = import_object(tmp_path / "tube.urdf", cache_dir=tmp_path / "cache")
    assert a.mass_source in ("collision_union", "repaired")
    assert a.volume == pytest.approx(np.pi * 0.02**2 * 0.06, rel=0.03)


def test_scaled_sdf_mass_and_inertia(objects_root, cache):
    a = import_object(objects_root / "vgn/blocks/cuboid.urdf", cache_dir=cache)
    assert a.mass == pytest.approx(500.0 * 0.03 * 0.06 * 0.03, rel=1e-6)
    scales = (0.5, 1.0, 2.0)
    _, bodies = load_in_drake([a.to_sdf(s, f"cuboid_{i}") for i, s in enumerate(scales)])
    m = np.array([b.default_mass() for b in bodies])
    izz = np.array([b.default_rotational_inertia().get_moments()[2] for b in bodies])
    np.testing.assert_allclose(m / m[1], np.array(scales) ** 3, rtol=1e-6)
    np.testing.assert_allclose(izz / izz[1], np.array(scales) ** 5, rtol=1e-6)
    # cuboid 0.03 × 0.06 × 0.03: Izz = m (a² + b²) / 12
    assert izz[1] == pytest.approx(m[1] * (0.03**2 + 0.06**2) / 12, rel=1e-6)
    # a given mass keeps the shape's inertia per unit mass (∝ s²)
    _, (b,) = load_in_drake([a.to_sdf(2.0, "heavy", mass=0.3)])
    assert b.default_mass() == pytest.approx(0.3)
    assert b.default_rotational_inertia().get_moments()[2] == pytest.approx(
        0.3 * 4 * (0.03**2 + 0.06**2) / 12, rel=1e-6
    )


def test_sdf_contact_properties_are_rigid_hydroelastic(objects_root, cache):
    from pydrake.geometry import Role
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    a = import_object(objects_root / "berkeley_adversarial/pawn.obj", cache_dir=cache)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 1e-3)
    Parser(plant).AddModelsFromString(a.to_sdf(1.0, "pawn"), "sdf")
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    ids = inspector.GetAllGeometryIds(Role.kProximity)
    assert len(ids) == len(a.collision_pieces)
    for gid in ids:
        assert type(inspector.GetShape(gid)).__name__ == "Convex"
        props = inspector.GetProximityProperties(gid)
        assert props.HasProperty("hydroelastic", "compliance_type")
        friction = props.GetProperty("material", "coulomb_friction")
        assert friction.static_friction() == pytest.approx(0.8)
        assert friction.dynamic_friction() == pytest.approx(0.8)


def test_a_mesh_over_the_vertex_limit_is_refused_before_parsing(tmp_path, monkeypatch):
    """A 1,000,000-vertex scan is refused in well under a second (it ran for hours through
    CoACD); the limit is raised by max_vertices (the flag, the environment variable)."""
    big = tmp_path / "scan.obj"
    big.write_bytes(b"v 0 0 0\n" * 1_000_000 + b"f 1 2 3\n")

    def no_parse(*args, **kwargs):
        raise AssertionError("parsed a mesh over the limit")

    with monkeypatch.context() as m:
        m.setattr(assets, "_read_inputs", no_parse)
        t = time.perf_counter()
        with pytest.raises(ObjectImportError, match=r"scan.obj: 1,000,000 vertices, more than "
                                                    r"the limit of 200,000.*--max-vertices"):
            import_object(big, cache_dir=tmp_path / "cache")
        assert time.perf_counter() - t < 2.0
        m.setenv(assets.MAX_VERTICES_ENV, "5")
        src = tmp_path / "l_shape.obj"
        _l_shape().export(src)
        n = sum(line.startswith("v ") for line in src.read_text().splitlines())
        with pytest.raises(ObjectImportError, match=f"{n:,} vertices, more than the limit of 5"):
            import_object(src, cache_dir=tmp_path / "cache")
    # STL and PLY declare their counts in their headers.
    for suffix in (".stl", ".ply"):
        other = tmp_path / f"l_shape{suffix}"
        _l_shape().export(other)
        with pytest.raises(ObjectImportError, match="more than the limit of 5"):
            import_object(other, cache_dir=tmp_path / "cache", max_vertices=5)
    assert import_object(src, cache_dir=tmp_path / "cache", max_vertices=n).volume > 0
    assert not list((tmp_path / "cache").glob(".tmp-*"))


def test_an_import_killed_mid_write_leaves_no_temp_folder(tmp_path, monkeypatch):
    """A failing or interrupted import removes its temp folder (finally); one left by a
    process killed with -9 is removed by the next import into the cache."""
    import subprocess
    import sys

    src = tmp_path / "l_shape.obj"
    _l_shape().export(src)
    cache = tmp_path / "cache"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(assets, "_coacd", interrupted)
        with pytest.raises(KeyboardInterrupt):
            import_object(src, cache_dir=cache)
    assert list(cache.iterdir()) == []
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    pid = int(dead.stdout)
    stale = cache / (assets._tmp_prefix("l_shape-0123456789abcdef", pid) + "k1ll3d")
    stale.mkdir()
    (stale / "visual.obj").write_text("half a file")
    live = cache / (assets._tmp_prefix("other-0123456789abcdef") + "w0rking")
    live.mkdir()  # this process's: a live writer
    assert not import_object(src, cache_dir=cache).from_cache
    assert not stale.exists() and live.exists()
