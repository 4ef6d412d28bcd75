"""Antipodal proposals, free negatives, and the compact dataset (export, rebuild, merge)."""

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from miscgrasp_drake.datagen import candidates as cand
from miscgrasp_drake.datagen.compact import (
    CompactDatasetError,
    export_compact,
    merge,
    read_compact,
    rebuild,
)
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.runner import run
from miscgrasp_drake.datagen.storage import DatasetWriter, read_labels
from miscgrasp_drake.geometry import GripperSpec
from miscgrasp_drake.learning.dataset import GraspDataset


def _sphere_cloud(n=4000, radius=0.025, centre=(0.2, 0.2, 0.03), seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return np.asarray(centre) + radius * v, v


def test_antipodal_proposals_close_across_the_object_above_the_table():
    pts, nrm = _sphere_cloud()
    spec = GripperSpec()
    pos, rot, depth, width = cand.sample_antipodal_grasps(pts, nrm, 50,
                                                          np.random.default_rng(1), spec)
    assert len(pos) == 50
    for p, R, w in zip(pos, rot, width, strict=True):
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1)
        assert w <= spec.max_opening - 0.02 + 1e-9  # room for the pads
        y, z = R[:, 1], R[:, 2]
        # The closing axis runs through the sphere's centre (antipodal on a sphere) ...
        c = np.array([0.2, 0.2, 0.03]) - p
        assert np.linalg.norm(c - (c @ y) * y - (c @ z) * z) < 0.01
        # ... the approach comes from above and the pads stay above the table (z = 0).
        assert z[2] < 0
        tips = p + spec.finger_depth * z + np.outer([-1, 1], y) * (spec.max_opening / 2)
        assert tips[:, 2].min() > 0.0


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    config = DataGenConfig(scene_type="pile", num_scenes=2, seed=5, grasp_points=3,
                           antipodal_grasps=10, keep_all=True, prune_sweep_samples=3,
                           occupancy_points=300, progress=False)
    out = tmp_path_factory.mktemp("ap")
    run(config, out)
    return config, out


def test_every_candidate_is_a_label_and_free_negatives_are_not_trials(small):
    config, out = small
    rows = read_labels(out)
    stats = [json.loads(p.read_text()) for p in sorted((out / "scenes").glob("*.stats.json"))]
    assert len(rows) == sum(config.grasp_points + s["antipodal"] for s in stats)
    assert sum(r["n_trials"] for r in rows) == sum(s["trials"] for s in stats)
    free = [r for r in rows if r["n_trials"] == 0]
    assert free and all(r["pruned"] == 1 and r["label"] == 0 for r in free)
    ap = [r for r in rows if r["proposal"] == "antipodal"]
    assert len(ap) == sum(s["antipodal"] for s in stats)
    assert all(r["n_trials"] <= 1 for r in ap)


def test_compact_rebuild_reproduces_the_volumes_and_merge_keeps_ids_once(small, tmp_path):
    _, out = small
    counts = export_compact(out, tmp_path / "c")
    size = sum(f.stat().st_size for f in (tmp_path / "c").iterdir())
    assert counts["scenes"] == 2 and size / 2 < 10_000  # ≤ 10 KB a scene, labels included
    rebuild(tmp_path / "c", tmp_path / "full", progress=False)
    for sid in ("pile_000000", "pile_000001"):
        a, b = (np.load(d / "scenes" / f"{sid}.npz") for d in (out, tmp_path / "full"))
        same_sign = np.mean(np.sign(a["tsdf"] - 0.5) == np.sign(b["tsdf"] - 0.5))
        assert same_sign >= 0.999, (sid, same_sign)
        assert np.array_equal(a["occupancy"], b["occupancy"])
    # The rebuilt layout is what training reads, with the same labels.
    g0, g1 = GraspDataset([out], split="all"), GraspDataset([tmp_path / "full"], split="all")
    assert np.array_equal(g0.grasps(0).labels, g1.grasps(0).labels)

    merged = merge([tmp_path / "c", tmp_path / "c"], tmp_path / "m")
    assert merged["scenes"] == 2 and merged["grasps"] == counts["grasps"]
    # A shard whose scene of the same id is another scene is refused.
    meta, records, rows = read_compact(tmp_path / "c")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "metadata.yaml").write_text((tmp_path / "c" / "metadata.yaml").read_text())
    (bad / "grasps.csv.gz").write_bytes((tmp_path / "c" / "grasps.csv.gz").read_bytes())
    records[0]["seed"] += 1
    (bad / "scenes.jsonl.gz").write_bytes(gzip.compress(
        "".join(json.dumps(r) + "\n" for r in records).encode()))
    with pytest.raises(CompactDatasetError, match="different scenes"):
        merge([tmp_path / "c", bad], tmp_path / "m2")


def test_generating_more_into_a_rebuilt_dataset_resumes_after_its_scenes(small, tmp_path):
    """The README's workflow: rebuild the volumes from the compact form, then grow the set
    with the same command. The rebuilt scenes must be kept, not generated again from 0 and
    dropped by the merge (they have labels but no completion markers)."""
    import dataclasses

    config, out = small
    export_compact(out, tmp_path / "c")
    full = tmp_path / "full"
    rebuild(tmp_path / "c", full, progress=False)
    before = read_labels(full)
    mtime = (full / "scenes" / "pile_000000.npz").stat().st_mtime_ns
    run(dataclasses.replace(config, num_scenes=3), full)
    after = read_labels(full)
    ids = sorted({r["scene_id"] for r in after})
    assert ids == ["pile_000000", "pile_000001", "pile_000002"]
    kept = [r for r in after if r["scene_id"] != "pile_000002"]
    assert len(kept) == len(before)  # every rebuilt label survived the merge
    assert (full / "scenes" / "pile_000000.npz").stat().st_mtime_ns == mtime  # not redone
    # The grown folder exports again: the rebuilt scenes' records as they were, plus the new.
    grown = export_compact(full, tmp_path / "c2")
    _, records, _ = read_compact(tmp_path / "c")
    _, records2, rows2 = read_compact(tmp_path / "c2")
    assert grown["scenes"] == 3 and records2[:2] == records and len(rows2) == len(after)
    # A second rebuild into the grown folder keeps the labels of the scene it does not know.
    rebuild(tmp_path / "c", full, progress=False)
    assert len(read_labels(full)) == len(after)


def test_skipped_scenes_travel_with_the_compact_form_and_gaps_never_stall_a_run(
        small, tmp_path, monkeypatch):
    """A rebuilt folder must grow after the generator's skipped scenes, not retry them; and
    where a compact set lacks its skips (shipped before it carried them), retrying the gaps
    that fail again must not read as a streak of failures (20 such gaps stopped a run)."""
    import dataclasses
    import shutil

    from miscgrasp_drake.datagen import runner
    from miscgrasp_drake.datagen.pipeline import SceneResult

    config, out = small
    src = tmp_path / "src"
    shutil.copytree(out, src)
    # Index 1 becomes a scene the generator skipped; index 0 stays labelled.
    for f in list((src / "scenes").glob("pile_000001*")) + [src / "labels" / "pile_000001.csv"]:
        f.unlink()
    (src / "skipped" / "pile_000001.json").write_text(json.dumps(
        {"index": 1, "scene_id": "pile_000001", "seed": 7, "reason": "physics failed " * 40}))
    DatasetWriter(src, config).merge()
    counts = export_compact(src, tmp_path / "c")
    meta, records, _ = read_compact(tmp_path / "c")
    assert counts["scenes"] == 1 and counts["skipped"] == 1
    assert [s["index"] for s in meta["skipped"]] == [1]
    assert len(meta["skipped"][0]["reason"]) <= 200
    full = tmp_path / "full"
    rebuild(tmp_path / "c", full, progress=False)
    assert (full / "skipped" / "pile_000001.json").is_file()
    assert merge([tmp_path / "c", tmp_path / "c"], tmp_path / "m")["skipped"] == 1

    calls = []

    def fake_scene(cfg, index):  # a gap fails again; a new index is a real scene
        calls.append(index)
        if index < 3:
            return SceneResult(index, f"pile_{index:06d}", 0, False, reason="settle failed")
        return real(cfg, index)

    real = runner.generate_scene
    monkeypatch.setattr(runner, "generate_scene", fake_scene)
    run(dataclasses.replace(config, num_scenes=2), full)
    assert calls == [2, 3]  # index 1 is a known skip: not tried again; 2 fails, 3 is made
    # The same folder without its skip markers (an older compact set): indices 1 and 2 are
    # gaps below index 3; with a streak limit of 1 the run would stop at the first gap if
    # gaps counted.
    for d in (full / "skipped").glob("*.json"):
        d.unlink()
    monkeypatch.setattr(runner, "MAX_CONSECUTIVE_FAILURES", 1)
    calls.clear()
    summary = run(dataclasses.replace(config, num_scenes=3), full)
    assert calls == [1, 2, 4] and summary.counts["scenes"] == 3
    assert (full / "skipped" / "pile_000001.json").is_file()


def test_recycled_worker_processes_give_the_same_scenes_and_volumes(small, tmp_path):
    """pydrake keeps every world built with a Python LeafSystem in memory (≈ 5 MB a scene), so
    long runs replace their worker processes (``worker_scenes``). A scene must not depend on
    the process it ran in: a run and a rebuild whose workers last one scene each give what the
    in-process ones gave."""
    import dataclasses

    config, out = small  # the recycling itself: tests/test_worker_pool.py
    recycled = tmp_path / "recycled"
    run(dataclasses.replace(config, worker_scenes=1), recycled)  # 2 scenes > 1: a pool
    assert (recycled / "grasps.csv").read_text() == (out / "grasps.csv").read_text()
    export_compact(out, tmp_path / "c")
    rebuild(tmp_path / "c", tmp_path / "full", progress=False, workers=2, worker_scenes=1)
    for sid in ("pile_000000", "pile_000001"):
        a, b = (np.load(d / "scenes" / f"{sid}.npz") for d in (out, tmp_path / "full"))
        assert np.mean(np.sign(a["tsdf"] - 0.5) == np.sign(b["tsdf"] - 0.5)) >= 0.999, sid


def test_merging_a_shipped_shard_with_itself_keeps_its_counts(tmp_path):
    from miscgrasp_drake.datagen.compact import merge
    from miscgrasp_drake.dataset_format import read_metadata

    shipped = Path(__file__).resolve().parents[1] / "datasets" / "train_pile"
    counts = merge([shipped, shipped], tmp_path / "merged")
    before = read_metadata(shipped)["counts"]
    assert counts["pruned"] == before["pruned"] > 0
    assert counts["scenes"] == before["scenes"] and counts["grasps"] == before["grasps"]


def _compact_with(src: Path, dst: Path, *, seed_shift: int = 0, config: dict | None = None):
    """A copy of the compact set ``src`` whose first scene's seed is shifted and whose
    config has ``config``'s values."""
    import yaml

    meta, records, _ = read_compact(src)
    dst.mkdir()
    meta["config"] = {**meta["config"], **(config or {})}
    (dst / "metadata.yaml").write_text(yaml.safe_dump(meta))
    (dst / "grasps.csv.gz").write_bytes((src / "grasps.csv.gz").read_bytes())
    records[0]["seed"] += seed_shift
    (dst / "scenes.jsonl.gz").write_bytes(gzip.compress(
        "".join(json.dumps(r) + "\n" for r in records).encode()))
    return dst


def test_no_folder_is_mixed(small, tmp_path):
    """rebuild, generate-data, merge and export write only into an empty folder or one
    holding the same dataset (issue 36): every other folder is one line naming it."""
    import shutil

    from miscgrasp_drake.datagen.storage import ConfigMismatchError

    config, out = small
    c = tmp_path / "c"
    export_compact(out, c)
    held = tmp_path / "held"  # a full dataset of the same config: scenes pile_000000, 1
    shutil.copytree(out, held)
    before = {p.name: p.stat().st_mtime_ns for p in (held / "scenes").iterdir()}
    # Another dataset's scenes under the same ids (same config, one scene another seed).
    other = _compact_with(c, tmp_path / "other", seed_shift=1)
    with pytest.raises(ConfigMismatchError, match=r"another scene under the id pile_000000"):
        rebuild(other, held, progress=False)
    # Another config: its seed, or another resolution of the same set.
    reseeded = _compact_with(c, tmp_path / "reseeded", config={"seed": 6})
    with pytest.raises(ConfigMismatchError, match=r"another config \(seed 5 → 6"):
        rebuild(reseeded, held, progress=False)
    with pytest.raises(ConfigMismatchError, match=r"resolution 40 → 48"):
        rebuild(c, held, progress=False, resolution=48)
    assert {p.name: p.stat().st_mtime_ns for p in (held / "scenes").iterdir()} == before
    # no label written over the volumes
    assert (held / "grasps.csv").read_bytes() == (out / "grasps.csv").read_bytes()
    # An unrelated non-empty folder, a bare scenes/ folder holding another scene.
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("mine\n")
    with pytest.raises(ConfigMismatchError, match=r"junk is not empty \(notes.txt\)"):
        rebuild(c, junk, progress=False)
    bare = tmp_path / "bare"
    (bare / "scenes").mkdir(parents=True)
    for suffix in (".json", ".stats.json"):
        shutil.copy(held / "scenes" / f"pile_000000{suffix}", bare / "scenes")
    with pytest.raises(ConfigMismatchError, match="another scene under the id pile_000000"):
        rebuild(other, bare, progress=False)
    # generate-data: a foreign folder, a compact set, another config.
    with pytest.raises(ConfigMismatchError, match="junk is not empty"):
        DatasetWriter(junk, config)
    with pytest.raises(ConfigMismatchError, match="holds a compact dataset"):
        DatasetWriter(c, config)
    with pytest.raises(ConfigMismatchError, match="another config"):
        run(DataGenConfig(**{**config.to_dict(), "seed": 6}), held)
    # merge / export: a generated folder, another config, scenes the input lacks.
    with pytest.raises(ConfigMismatchError, match="holds a generated dataset"):
        merge([c], held)
    with pytest.raises(ConfigMismatchError, match="another config"):
        merge([reseeded], c)
    with pytest.raises(ConfigMismatchError, match="junk is not empty"):
        export_compact(out, junk)
    one = tmp_path / "one"
    meta, records, rows = read_compact(c)
    from miscgrasp_drake.datagen.compact import _write_compact

    _write_compact(one, meta, records[:1], [r for r in rows if r["scene_id"] == "pile_000000"],
                   [], "dataset merge")
    with pytest.raises(ConfigMismatchError, match="holds 1 scenes that the dataset merge "
                                                  "input lacks"):
        merge([one], c)
    with pytest.raises(ConfigMismatchError, match="another scene under the id pile_000000"):
        merge([other], c)
    # The same dataset is accepted: merging a set into itself, generating into its folder.
    assert merge([c], c)["scenes"] == 2
    DatasetWriter(held, config)
    (tmp_path / "empty" / "scenes").mkdir(parents=True)
    DatasetWriter(tmp_path / "empty", config)


def test_a_truncated_scene_file_is_one_line_in_export(small, tmp_path):
    import shutil

    _, out = small
    src = tmp_path / "src"
    shutil.copytree(out, src)
    npz = src / "scenes" / "pile_000001.npz"
    npz.write_bytes(npz.read_bytes()[:200])
    with pytest.raises(CompactDatasetError, match=r"pile_000001.npz: not a readable scene"):
        export_compact(src, tmp_path / "c")


def test_export_and_merge_refuse_rows_training_would_refuse(small, tmp_path):
    """dataset export copied NaN rows into the compact set (issue 36): non-finite values,
    labels outside {0, 1} and duplicate rows are one line naming file and line."""
    import shutil

    from miscgrasp_drake.dataset_format import DatasetError

    _, out = small
    for name, edit, match in (
            ("nan", lambda rows: rows[1].__setitem__(5, "nan"), r"grasps.csv:2: x is nan"),
            ("label", lambda rows: rows[2].__setitem__(9, "2"), r"grasps.csv:3: label is 2"),
            ("dup", lambda rows: rows.insert(2, list(rows[1])), r"grasps.csv:3: duplicate of row 2")):
        src = tmp_path / name
        shutil.copytree(out, src)
        lines = [ln.split(",") for ln in (src / "grasps.csv").read_text().splitlines()]
        assert lines[0][5] == "x" and lines[0][9] == "label"
        edit(lines)
        (src / "grasps.csv").write_text("\n".join(",".join(r) for r in lines) + "\n")
        with pytest.raises((DatasetError, CompactDatasetError), match=match):
            export_compact(src, tmp_path / f"{name}_compact")
        assert not (tmp_path / f"{name}_compact").exists()
    c = tmp_path / "c"
    export_compact(out, c)
    bad = _compact_with(c, tmp_path / "bad_shard")
    text = gzip.decompress((bad / "grasps.csv.gz").read_bytes()).decode().splitlines()
    fields = text[1].split(",")
    fields[1] = "inf"
    text[1] = ",".join(fields)
    (bad / "grasps.csv.gz").write_bytes(gzip.compress(("\n".join(text) + "\n").encode()))
    with pytest.raises(DatasetError, match=r"grasps.csv.gz:2: qx is inf"):
        merge([c, bad], tmp_path / "m")
