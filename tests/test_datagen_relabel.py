"""``datagen.relabel``: a generated dataset's trialled negatives replayed under the benchmark's
grasp rule, in real Drake trials of the stored scenes."""

import csv

import pytest

from miscgrasp_drake.datagen.compact import _world_for
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.relabel import RELABELS_DIR, relabel, replay_grasps
from miscgrasp_drake.datagen.runner import run
from miscgrasp_drake.dataset_format import (
    DatasetError,
    read_labels,
    read_metadata,
    scene_path,
    write_grasps_csv,
)
from miscgrasp_drake.evaluation.experiments import benchmark_grasp_protocol
from miscgrasp_drake.learning.dataset import GraspDataset
from miscgrasp_drake.sim.scene import SceneDescription

#: stored outcomes the test's source gives to trialled negatives, so that every scene has
#: rows to replay whatever the generator's own outcomes were
MARKED = "collision_approach"


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    config = DataGenConfig(scene_type="pile", num_scenes=2, seed=5, grasp_points=2,
                           antipodal_grasps=12, keep_all=True, prune_sweep_samples=3,
                           progress=False)
    out = tmp_path_factory.mktemp("generated")
    run(config, out)
    return out


@pytest.fixture(scope="module")
def source(generated, tmp_path_factory):
    """The generated dataset with every trialled negative's outcome set to MARKED (the
    scenes linked): the rows to replay."""
    from miscgrasp_drake.dataset_format import write_linked_view

    rows = read_labels(generated)
    marked = [{**r, "outcome": MARKED} if r["label"] == 0 and r["n_trials"] > 0 else r
              for r in rows]
    src = tmp_path_factory.mktemp("source")
    write_linked_view(generated, src, marked, {r["scene_id"] for r in rows})
    return src, rows


def test_the_generators_labels_replay_under_its_own_rule(generated):
    """``replay_grasps`` sets a trial up as data generation did: the stored labels of the
    trialled antipodal grasps come back under the generator's rule (a robust share: each trial
    is a chaotic contact simulation)."""
    config = DataGenConfig.from_dict(read_metadata(generated)["config"])
    rows = [r for r in read_labels(generated) if r["n_trials"] == 1
            and r["proposal"] == "antipodal"]
    agree = total = 0
    for sid in sorted({r["scene_id"] for r in rows}):
        scene = SceneDescription.load(scene_path(generated, sid, ".json"))
        world, _ = _world_for(scene, config, None, renderer=False)
        items = [r for r in rows if r["scene_id"] == sid]
        results = replay_grasps(world, scene, items, benchmark_grasp_protocol(False))
        agree += sum(int(res.success) == r["label"] for r, res in zip(items, results, strict=True))
        total += len(items)
    positives = sum(r["label"] for r in rows)
    assert total >= 8 and 0 < positives < total and agree >= 0.85 * total, (agree, total)


def test_a_relabelling_resumes_and_its_view_changes_only_the_replayed_negatives(source, tmp_path):
    src, rows = source
    out = tmp_path / "relabelled"
    first = relabel(src, out, scenes=1, progress=False)
    assert (first["replayed_scenes"], first["remaining"], first["view"]) == (1, 1, False)
    assert not (out / "grasps.csv").exists()  # no view until every scene is done
    second = relabel(src, out, progress=False)
    assert (second["skipped_existing"], second["replayed_scenes"], second["view"]) == (1, 1, True)
    marked = [i for i, r in enumerate(rows) if r["label"] == 0 and r["n_trials"] > 0]
    assert second["rows"] == len(marked) > 0
    view = read_labels(out)
    assert len(view) == len(rows)
    changed = [i for i, (a, b) in enumerate(zip(rows, view, strict=True))
               if (a["label"], a["outcome"]) != (b["label"], b["outcome"])]
    assert set(changed) <= set(marked)  # positives and pruned rows stay as they were
    assert sum(view[i]["label"] for i in marked) == second["now_positive"]
    assert all(view[i]["outcome"] != "pruned" for i in marked)
    for i in marked:  # a replayed row's label is its replay's verdict
        assert view[i]["label"] == int(view[i]["outcome"] == "success")
    with open(next((out / RELABELS_DIR).glob("*.csv")), newline="") as f:
        assert {r["outcome_before"] for r in csv.DictReader(f)} == {MARKED}
    meta = read_metadata(out)
    assert meta["relabelled"]["rows"] == len(marked)
    assert meta["relabelled"]["now_positive"] == second["now_positive"]
    ds = GraspDataset([out], split="all")
    assert len(ds) == 2 and ds.tsdf(0).shape == (40, 40, 40)
    # The same folder for other outcomes, a changed source, the source itself: refused.
    with pytest.raises(DatasetError, match="another dataset or outcomes"):
        relabel(src, out, outcomes=["slipped"], progress=False)
    with pytest.raises(DatasetError, match="over its dataset"):
        relabel(src, src, progress=False)
    with pytest.raises(DatasetError, match="trial failures"):
        relabel(src, tmp_path / "x", outcomes=["pruned"], progress=False)
    # A replay file that is not of the source's rows (copied from elsewhere), then a source
    # whose labels changed since the replays began.
    replay = next((out / RELABELS_DIR).glob("*.csv"))
    lines = replay.read_text().splitlines()
    cells = lines[1].split(",")
    cells[1] = str(float(cells[1]) + 0.01)
    replay.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
    with pytest.raises(DatasetError, match="does not match"):
        relabel(src, out, progress=False)
    write_grasps_csv(src, [{**r, "x": r["x"] + 0.01} for r in read_labels(src)])
    with pytest.raises(DatasetError, match="another dataset or outcomes"):
        relabel(src, out, progress=False)


def test_a_diverged_replay_is_none_and_the_next_rows_use_a_fresh_world(monkeypatch):
    import miscgrasp_drake.sim.trial as trial

    class World:
        def set_object_poses(self, scene):
            pass

    worlds, seen = [World()], []

    def execute(world, grasp, protocol):
        seen.append(worlds.index(world))
        if len(seen) == 2:
            raise RuntimeError("SceneGraph encountered a non-finite value (e.g., NaN or "
                               "infinity) on a pose input port.")
        return "result"

    def rebuild():
        worlds.append(World())
        return worlds[-1]

    monkeypatch.setattr(trial, "execute_grasp", execute)
    row = {"qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0, "x": 0.1, "y": 0.1, "z": 0.05}
    results = replay_grasps(worlds[0], None, [row] * 3, None, rebuild=rebuild)
    assert results == ["result", None, "result"] and seen == [0, 0, 1]
    with pytest.raises(RuntimeError, match="non-finite"):  # without rebuild: raised
        seen.clear()
        replay_grasps(worlds[0], None, [row] * 3, None)
    monkeypatch.setattr(trial, "execute_grasp", lambda *a: (_ for _ in ()).throw(
        RuntimeError("a bug, not physics")))
    with pytest.raises(RuntimeError, match="a bug"):
        replay_grasps(worlds[0], None, [row], None, rebuild=rebuild)
