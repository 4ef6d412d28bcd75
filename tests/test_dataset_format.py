"""The one dataset format: datagen's writer → the trainer's reader, headers, shipped data.

Drake-free and fast: scenes are handed to ``datagen.storage.DatasetWriter`` as made-up
``SceneResult``s (the generator's own output is read back in ``test_datagen.py``).
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from miscgrasp_drake import dataset_format as fmt
from miscgrasp_drake.datagen import storage
from miscgrasp_drake.datagen.compact import read_compact
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.pipeline import SceneResult
from miscgrasp_drake.errors import UserError
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.learning import dataset as learning_dataset
from miscgrasp_drake.learning.dataset import GraspDataset
from miscgrasp_drake.learning.synthetic import box_tsdf, write_box_dataset

REPO = Path(__file__).resolve().parents[1]
CONFIG = DataGenConfig(scene_type="pile", num_scenes=2, resolution=16, progress=False)


def _scene(index: int, rng: np.random.Generator) -> SceneResult:
    ws = Workspace(size=CONFIG.workspace_size, resolution=CONFIG.resolution)
    tsdf = box_tsdf(ws, np.array([0.15, 0.17, 0.0]), np.array([0.25, 0.23, 0.08]))
    rows = []
    for k in range(5):
        q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_quat()
        x, y, z = rng.uniform(0.05, 0.35, 3)
        rows.append({"scene_id": f"pile_{index:06d}", "qx": q[0], "qy": q[1], "qz": q[2],
                     "qw": q[3], "x": x, "y": y, "z": z, "width": 0.04 + 0.001 * k,
                     "label": k % 2, "grasp_type": "power", "opening": 0.04, "extent": 0.03,
                     "depth": 0.01, "yaw_index": k, "outcome": "success", "outcomes": "SX",
                     "pruned": 0, "n_pruned": 1, "n_trials": 2, "proposal": "vgn"})
    arrays = {"tsdf": tsdf, "occupancy_points": rng.uniform(0, 0.4, (50, 3)),
              "occupancy": rng.random(50) < 0.2}
    return SceneResult(index=index, scene_id=f"pile_{index:06d}", seed=index, ok=True,
                       scene_json="{}", arrays=arrays, rows=rows, stats={"trials": 2})


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp("written")
    writer = storage.DatasetWriter(root, CONFIG)
    rng = np.random.default_rng(3)
    scenes = [_scene(i, rng) for i in range(2)]
    for s in scenes:
        writer.write(s)
    writer.merge()
    return root, scenes


def test_an_outcome_view_drops_only_the_negatives_of_those_outcomes(tmp_path):
    root = tmp_path / "data"
    writer = storage.DatasetWriter(root, CONFIG)
    scene = _scene(0, np.random.default_rng(4))
    outcomes = ["collision_approach", "collision_approach", "slipped", "success", "pruned"]
    for row, outcome in zip(scene.rows, outcomes, strict=True):
        row["outcome"] = outcome
    writer.write(scene)
    writer.merge()
    view = tmp_path / "view"
    # Labels 0..4 alternate 0/1: the negative approach collision goes, the positive one stays.
    assert fmt.write_outcome_view(root, view, ["collision_approach"]) == (4, 1)
    assert fmt.read_metadata(view)["dropped_negatives"]["rows"] == 1
    kept = fmt.read_labels(view)
    assert [(r["label"], r["outcome"]) for r in kept] == [
        (1, "collision_approach"), (0, "slipped"), (1, "success"), (0, "pruned")]
    ds = GraspDataset([view], split="all")
    assert np.array_equal(ds.tsdf(0), scene.arrays["tsdf"])
    assert fmt.scene_path(view, scene.scene_id).is_symlink()
    with pytest.raises(fmt.DatasetError, match="some of pruned, success.*got touched"):
        fmt.write_outcome_view(root, tmp_path / "bad", ["touched"])
    with pytest.raises(fmt.DatasetError, match="over its dataset"):
        fmt.write_outcome_view(root, root, ["slipped"])


def test_datagen_writer_output_is_read_by_the_trainer_through_one_format(written):
    root, scenes = written
    meta = fmt.read_metadata(root)
    assert meta["format"] == fmt.FORMAT and meta["format_version"] == fmt.FORMAT_VERSION
    assert meta["csv_columns"] == list(fmt.ALL_COLUMNS)
    info = fmt.read_dataset_info(root)
    assert (info.layout, info.workspace.size, info.workspace.resolution) == (
        "project", CONFIG.workspace_size, CONFIG.resolution)
    ds = GraspDataset([root], split="all")
    assert [ds.scene_id(i) for i in range(len(ds))] == [s.scene_id for s in scenes]
    vs = info.workspace.voxel_size
    for i, s in enumerate(scenes):
        g = ds.grasps(i)
        xyz = np.array([[r["x"], r["y"], r["z"]] for r in s.rows])
        assert np.allclose(g.points, xyz / vs - 0.5, atol=1e-4)  # 6 digits on disk
        assert np.allclose(g.widths * vs, [r["width"] for r in s.rows], atol=1e-6)
        assert g.labels.tolist() == [float(r["label"]) for r in s.rows]
        assert np.array_equal(ds.tsdf(i), s.arrays["tsdf"])
        assert ds.occupancy(i)[0].shape == (50, 3)
    # Every column comes back from the one row reader, typed.
    rows = fmt.read_labels(root)
    assert len(rows) == 10 and set(rows[0]) == set(fmt.ALL_COLUMNS)
    assert rows[1]["label"] == 1 and rows[1]["outcomes"] == "SX" and rows[1]["opening"] == 0.04


def test_a_head_view_trains_on_the_first_scenes_without_copying_them(written, tmp_path):
    root, scenes = written
    view = tmp_path / "head"
    assert fmt.write_head_view(root, view, 1) == 1
    ds = GraspDataset([view], split="all")
    assert [ds.scene_id(i) for i in range(len(ds))] == [scenes[0].scene_id]
    assert np.array_equal(ds.tsdf(0), scenes[0].arrays["tsdf"])
    assert fmt.scene_path(view, scenes[0].scene_id).is_symlink()
    assert [r["scene_id"] for r in fmt.read_labels(view)] == [scenes[0].scene_id] * 5
    assert fmt.write_head_view(root, tmp_path / "all", 10) == 2  # no more than there are
    with pytest.raises(fmt.DatasetError, match="has 2 scenes, fewer than the 10"):
        fmt.write_head_view(root, tmp_path / "release", 10, exact=True)  # a release's scenes
    with pytest.raises(fmt.DatasetError, match="at least one"):
        fmt.write_head_view(root, tmp_path / "none", 0)


def test_one_definition_of_the_format_is_what_the_old_modules_export():
    for name in ("CSV_COLUMNS", "ALL_COLUMNS", "FORMAT", "FORMAT_VERSION", "read_labels",
                 "rows_csv"):
        assert getattr(storage, name) is getattr(fmt, name), name
    for name in ("CSV_COLUMNS", "DatasetError", "DatasetInfo", "read_dataset_info",
                 "read_grasps_csv"):
        assert getattr(learning_dataset, name) is getattr(fmt, name), name
    assert fmt.ALL_COLUMNS[: len(fmt.CSV_COLUMNS)] == fmt.CSV_COLUMNS  # VGN's columns first


@pytest.mark.parametrize("reader", ["read_grasps_csv", "read_labels", "GraspDataset"])
def test_a_wrong_header_is_one_line_naming_the_file(reader, tmp_path):
    root = write_box_dataset(tmp_path / "boxes", n_scenes=2, resolution=8)
    text = (root / "grasps.csv").read_text()
    (root / "grasps.csv").write_text(text.replace("scene_id,qx", "scene,qx", 1))
    call = {"read_grasps_csv": lambda: fmt.read_grasps_csv(root / "grasps.csv"),
            "read_labels": lambda: fmt.read_labels(root),
            "GraspDataset": lambda: GraspDataset([root], split="all")}[reader]
    with pytest.raises(UserError) as e:
        call()
    msg = str(e.value)
    assert isinstance(e.value, fmt.DatasetError) and "\n" not in msg
    assert str(root / "grasps.csv") in msg and "scene_id,qx,qy" in msg and "scene,qx" in msg


def test_an_empty_csv_and_a_short_row_are_one_line(tmp_path):
    p = tmp_path / "grasps.csv"
    p.write_text("")
    with pytest.raises(fmt.DatasetError, match="got nothing"):
        fmt.read_grasps_csv(p)
    p.write_text(",".join(fmt.CSV_COLUMNS) + "\na,0,0,0,1,0.1\n")
    with pytest.raises(fmt.DatasetError, match=r"grasps.csv:2: malformed row"):
        fmt.read_grasps_csv(p)


def test_a_wrong_header_stops_training_with_one_line(tmp_path, capsys):
    from miscgrasp_drake import cli

    root = write_box_dataset(tmp_path / "boxes", n_scenes=2, resolution=8)
    text = (root / "grasps.csv").read_text()
    (root / "grasps.csv").write_text(text.replace("label", "lbl", 1))
    rc = cli.main(["train", "--model", "vgn", "--data", str(root), "--steps", "1",
                   "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and "Traceback" not in err and len(lines) == 1, err
    assert "first columns must be" in lines[0] and "lbl" in lines[0]


def test_metadata_errors_are_dataset_errors(tmp_path):
    with pytest.raises(fmt.DatasetError, match="neither metadata.yaml"):
        fmt.read_dataset_info(tmp_path)
    (tmp_path / "metadata.yaml").write_text("a: [1, 2\n")
    with pytest.raises(fmt.DatasetError, match="not YAML"):
        fmt.read_metadata(tmp_path)
    (tmp_path / "metadata.yaml").write_text("workspace_size: 0.3\n")
    with pytest.raises(fmt.DatasetError, match="workspace_size and resolution"):
        fmt.read_dataset_info(tmp_path)
    # The older workspace mapping still reads; a newer format version is refused.
    (tmp_path / "metadata.yaml").write_text("workspace: {size: 0.3, resolution: 16}\n")
    assert fmt.read_dataset_info(tmp_path).workspace.resolution == 16
    fmt.write_metadata(tmp_path, {**fmt.format_metadata(0.3, 16), "format_version": 2})
    with pytest.raises(fmt.DatasetError, match="format version 2"):
        fmt.read_dataset_info(tmp_path)


def test_vgn_files_and_shipped_compact_sets_still_read(vgn_sample_root):
    info = fmt.read_dataset_info(vgn_sample_root)
    assert info.layout == "vgn" and info.intrinsic["width"] == 640
    rows = fmt.read_labels(vgn_sample_root)  # VGN's ten columns only
    by_scene = fmt.read_grasps_csv(vgn_sample_root / "grasps.csv")
    assert len(rows) == sum(len(v) for v in by_scene.values()) and set(rows[0]) == set(
        fmt.CSV_COLUMNS)
    for compact in sorted((REPO / "datasets").glob("*/metadata.yaml")):
        meta, records, label_rows = read_compact(compact.parent)
        assert meta["csv_columns"] == list(fmt.ALL_COLUMNS), compact
        assert label_rows and set(label_rows[0]) == set(fmt.ALL_COLUMNS)
        assert {r["scene_id"] for r in label_rows} <= {r["scene_id"] for r in records}
        # Writing the rows back gives the shipped bytes (floats already at 6 digits).
        shipped = gzip.decompress((compact.parent / fmt.COMPACT_GRASPS_FILE).read_bytes())
        assert fmt.rows_csv(label_rows, header=True).encode() == shipped


def test_every_grasp_outcome_has_a_dataset_code():
    from miscgrasp_drake.grasp_protocol import Outcome

    assert {o.value for o in Outcome} | {"pruned"} == set(fmt.OUTCOME_CODES)
    assert len(set(fmt.OUTCOME_CODES.values())) == len(fmt.OUTCOME_CODES)
