"""Object-set registry, the procedural set and the ``objects`` CLI."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from miscgrasp_drake.objects.assets import ObjectImportError
from miscgrasp_drake.objects.cli import register_cli
from miscgrasp_drake.objects.procedural import SHAPES
from miscgrasp_drake.objects.registry import EGAD_SIZES, ENV_ROOT, load_object_set

EXPECTED = {
    "vgn-blocks": 5,
    "vgn-pile-train": 303,
    "vgn-pile-test": 40,
    "vgn-packed-train": 114,
    "vgn-packed-test": 16,
    "egad-eval": 147,
    "berkeley-adversarial": 13,
}


@pytest.mark.parametrize("name, count", list(EXPECTED.items()))
def test_named_sets_resolve(objects_root, name, count):
    objects = load_object_set(name, root=objects_root)
    assert len(objects) == count and len({e.name for e in objects}) == count


def test_root_from_env_and_clear_error_when_unset(objects_root, monkeypatch):
    monkeypatch.setenv(ENV_ROOT, str(objects_root))
    assert len(load_object_set("vgn-blocks")) == 5
    monkeypatch.delenv(ENV_ROOT)
    with pytest.raises(ObjectImportError, match=ENV_ROOT):
        load_object_set("vgn-blocks")
    monkeypatch.setenv(ENV_ROOT, "/nonexistent/objects")
    with pytest.raises(ObjectImportError, match="/nonexistent/objects"):
        load_object_set("vgn-blocks")


def test_unknown_name_is_rejected():
    with pytest.raises(ObjectImportError, match="neither a known object set"):
        load_object_set("no-such-set")


def test_egad_size_variants(objects_root):
    objects = load_object_set("egad-eval", root=objects_root)
    a0 = [e for e in objects if e.source_path.stem == "A0"]
    assert [e.size_variant for e in a0] == list(EGAD_SIZES)
    assert [e.default_scale for e in a0] == pytest.approx([0.4, 0.6, 0.8])
    assert objects["G6-large"].source_path.name == "G6.obj"


def test_user_folder_of_vgn_layout(objects_root, tmp_path):
    objects = load_object_set(objects_root / "vgn/pile/test", cache_dir=tmp_path)
    assert objects.name == "test" and len(objects) == 40
    assert all(e.source_path.suffix == ".urdf" for e in objects)


def test_procedural_set_imports_fully_and_loads_in_drake(tmp_path):
    from test_objects_assets import assert_physical, load_in_drake

    objects = load_object_set("procedural", cache_dir=tmp_path)
    assert len(objects) == len(SHAPES) >= 24
    assets, rejected = objects.import_all(progress=False)
    assert rejected == [] and len(assets) == len(SHAPES)
    for a in assets:
        assert a.is_watertight and a.mass_source == "mesh" and a.decomposition == "given"
        assert min(a.extents) < 0.085, f"{a.name} cannot be grasped across any side"
    # a few are wider than the opening in two directions: graspable across one side only
    wide = [a.name for a in assets if sorted(a.extents)[1] > 0.085]
    assert 2 <= len(wide) <= 8, wide
    assert len({a.name for a in assets if len(a.collision_pieces) > 1}) >= 6
    _, bodies = load_in_drake([a.to_sdf(1.0, a.name) for a in assets])
    for b in bodies:
        assert_physical(b, lo=0.005, hi=1.0)
    # deterministic: regenerating reuses the same files and cache entries
    again = load_object_set("procedural", cache_dir=tmp_path).entries[0].load(cache_dir=tmp_path)
    assert again.from_cache and again.content_hash == assets[0].content_hash


def test_cli_list_and_import(objects_root, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    register_cli(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["objects", "list", "--root", str(objects_root)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "egad-eval" in out and "147" in out and "procedural" in out
    report = tmp_path / "report.csv"
    args = parser.parse_args(
        ["objects", "import", "vgn-blocks", "--root", str(objects_root), "--report", str(report),
         "--cache-dir", str(tmp_path / "cache")]
    )  # fmt: skip
    assert args.func(args) == 0
    rows = report.read_text().splitlines()
    assert len(rows) == 6 and all(",ok," in r for r in rows[1:])
    masses = np.array([float(r.split(",")[2]) for r in rows[1:]])
    assert ((masses > 0.005) & (masses < 0.05)).all()
