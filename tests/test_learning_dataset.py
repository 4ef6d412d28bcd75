"""Dataset reading (project and VGN layouts), sampling and augmentation."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial.transform import Rotation

from miscgrasp_drake.learning.dataset import (
    DatasetError,
    FusionRequiredError,
    GraspDataset,
    collate,
    read_grasps_csv,
    rotate_z90,
    shift_z,
    vgn_extrinsics_to_X_TC,
)
from miscgrasp_drake.learning.synthetic import write_box_dataset


@pytest.fixture(scope="module")
def box_data(tmp_path_factory):
    return write_box_dataset(tmp_path_factory.mktemp("boxes"), n_scenes=6, resolution=16,
                             positives=5, negatives=30)


def test_project_layout_converts_metres_to_voxels(box_data):
    ds = GraspDataset([box_data], split="all")
    assert len(ds) == 6 and ds.resolution == 16 and ds.tsdf_convention == "unit"
    rows = read_grasps_csv(box_data / "grasps.csv")[ds.scene_id(0)]
    g = ds.grasps(0)
    vs = 0.3 / 16
    assert np.allclose(g.points, rows[:, 4:7] / vs - 0.5, atol=1e-5)
    assert np.allclose(g.widths, rows[:, 7] / vs, atol=1e-4)
    assert ds.tsdf(0).shape == (16, 16, 16)
    occ = ds.occupancy(0)
    assert occ is not None and occ[0].shape[1] == 3


def test_extra_csv_columns_are_ignored_and_bad_headers_refused(tmp_path):
    p = tmp_path / "grasps.csv"
    p.write_text("scene_id,qx,qy,qz,qw,x,y,z,width,label,score\na,0,0,0,1,0.1,0.1,0.1,0.05,1,7\n")
    assert read_grasps_csv(p)["a"].shape == (1, 9)
    p.write_text("scene,qx\n")
    with pytest.raises(DatasetError):
        read_grasps_csv(p)


def _split_ids(root, split, fraction=0.3, seed=1):
    ds = GraspDataset([root], split=split, val_fraction=fraction, seed=seed)
    return {ds.scene_id(i) for i in range(len(ds))}


def test_split_is_by_scene_and_disjoint(box_data):
    ids_t, ids_v = _split_ids(box_data, "train"), _split_ids(box_data, "val")
    assert ids_v and ids_t and not ids_t & ids_v
    assert ids_t | ids_v == _split_ids(box_data, "all")
    assert _split_ids(box_data, "val", seed=1) == ids_v  # same seed, same split


def test_split_is_stable_as_the_dataset_grows(tmp_path):
    """Adding scenes never moves an existing scene between training and validation."""
    small = write_box_dataset(tmp_path / "d", n_scenes=12, resolution=8, positives=1,
                              negatives=2)
    val_small, train_small = _split_ids(small, "val"), _split_ids(small, "train")
    grown = write_box_dataset(tmp_path / "g" / "d", n_scenes=40, resolution=8, positives=1,
                              negatives=2)
    val_grown, train_grown = _split_ids(grown, "val"), _split_ids(grown, "train")
    assert val_small <= val_grown and train_small <= train_grown
    assert 0.1 < len(val_grown) / 40 < 0.5  # about the fraction asked for


def test_sample_shape_and_replacement_when_short(box_data):
    ds = GraspDataset([box_data], split="all")
    s = ds.sample(0, np.random.default_rng(0), positives=8, negatives=16, augment=False,
                  occupancy_points=100)
    assert s["points"].shape == (24, 3) and s["rotations"].shape == (24, 4)
    assert s["labels"][:8].all() and not s["labels"][8:].any()  # 5 positives → with replacement
    assert s["occupancy_points"].shape == (100, 3)
    b = collate([s, s])
    assert tuple(b["tsdf"].shape) == (2, 1, 16, 16, 16) and tuple(b["labels"].shape) == (2, 24)


def test_rotation_about_z_moves_grid_and_points_together():
    n = 8
    grid = np.zeros((n, n, n), np.float32)
    p = np.array([[1.0, 2.0, 3.0], [6.0, 0.0, 7.0]])
    for q in p.astype(int):
        grid[tuple(q)] = 1.0
    for k in range(4):
        g2, p2 = rotate_z90(grid, p, k)
        idx = np.round(p2).astype(int)
        assert np.allclose(p2, idx) and all(g2[tuple(i)] == 1.0 for i in idx)
        assert g2.sum() == 2
    assert np.allclose(shift_z(grid, 1, 0.0)[1, 2, 4], 1.0)
    assert np.allclose(shift_z(grid, -3, 0.0)[1, 2, 0], 1.0)


def test_augmentation_is_consistent_for_tsdf_points_and_orientations(box_data):
    ds = GraspDataset([box_data], split="all")
    c = (16 - 1) / 2.0
    seen_k = set()
    for seed in range(8):
        # The same stream picks the same grasps; the augmented draw then adds k and dz.
        raw = ds.sample(1, np.random.default_rng(seed), augment=False)
        aug = ds.sample(1, np.random.default_rng(seed), augment=True)
        idx_r = np.round(raw["points"]).astype(int)
        idx_a = np.round(aug["points"]).astype(int)
        assert np.all((idx_a >= 0) & (idx_a < 16))
        # The TSDF value under each grasp is unchanged by the transform.
        assert np.allclose(raw["tsdf"][0][tuple(idx_r.T)], aug["tsdf"][0][tuple(idx_a.T)])
        # Find the z rotation that maps the positions; orientations turned by the same one.
        ks = [k for k in range(4) if np.allclose(
            (Rotation.from_euler("z", k * np.pi / 2).apply(raw["points"] - c) + c)[:, :2],
            aug["points"][:, :2], atol=1e-4)]
        assert len(ks) == 1
        seen_k.add(ks[0])
        R = Rotation.from_euler("z", ks[0] * np.pi / 2)
        expect = (R * Rotation.from_quat(raw["rotations"])).as_matrix()
        assert np.allclose(Rotation.from_quat(aug["rotations"]).as_matrix(), expect, atol=1e-5)
        dz = aug["points"][:, 2] - raw["points"][:, 2]
        assert np.allclose(dz, np.round(dz[0]))  # one integer shift for the whole scene
    assert len(seen_k) > 1


def test_vgn_layout_requires_fusion(vgn_sample_root):
    ds = GraspDataset([vgn_sample_root], split="all")
    assert ds.workspace.size == pytest.approx(0.3) and ds.resolution == 40
    assert len(ds) == 5
    assert sum(len(ds.grasps(i).labels) for i in range(5)) == 600
    assert sum(int(ds.grasps(i).labels.sum()) for i in range(5)) == 20
    assert np.allclose(ds.grasps(0).widths[0], 0.08 / (0.3 / 40), atol=1e-3)
    with pytest.raises(FusionRequiredError, match="depth images"):
        ds.tsdf(0)


def test_vgn_extrinsics_are_camera_poses_looking_at_the_workspace(vgn_sample_root):
    z = np.load(next((vgn_sample_root / "scenes").glob("*.npz")))
    for X in vgn_extrinsics_to_X_TC(z["extrinsics"]):
        to_centre = np.array([0.15, 0.15, 0.05]) - X[:3, 3]
        assert np.dot(X[:3, 2], to_centre / np.linalg.norm(to_centre)) > 0.9


def test_vgn_layout_with_perception_fusion(vgn_sample_root):
    pytest.importorskip("miscgrasp_drake.perception.tsdf")
    from miscgrasp_drake.learning.dataset import perception_fuse

    ds = GraspDataset([vgn_sample_root], split="all", fuse=perception_fuse("torch"))
    for i in range(len(ds)):
        grid = ds.tsdf(i)
        surface = (grid > 0.3) & (grid < 0.7)
        dist = ndimage.distance_transform_edt(~surface)
        idx = np.clip(np.round(ds.grasps(i).points).astype(int), 0, 39)
        # VGN samples grasps within a finger depth (≈ 7 voxels) of the observed surface.
        assert dist[tuple(idx.T)].max() <= 8.0
    s = ds.sample(0, np.random.default_rng(0))
    assert s["tsdf"].shape == (1, 40, 40, 40)


def test_every_label_of_a_scene_in_one_sample_padded_and_masked(box_data):
    ds = GraspDataset([box_data], split="all")
    n = len(ds.grasps(0).labels)  # 35
    s = ds.sample(0, np.random.default_rng(0), augment=True, labels=48)
    assert s["points"].shape == (48, 3) and s["valid"].sum() == n
    assert s["labels"][s["valid"] == 0].sum() == 0  # padding never counts as a positive
    assert s["labels"].sum() == ds.grasps(0).labels.sum()
    few = ds.sample(0, np.random.default_rng(1), augment=False, labels=10)
    assert few["valid"].all() and few["points"].shape == (10, 3)


def test_crop_holds_a_label_and_keeps_points_on_their_voxels(box_data):
    ds = GraspDataset([box_data], split="all")
    for seed in range(5):
        rng = np.random.default_rng(seed)
        s = ds.sample(0, rng, augment=False, labels=48, crop=8)
        whole = ds.sample(0, np.random.default_rng(seed), augment=False, labels=48)
        assert s["tsdf"].shape == (1, 8, 8, 8)
        assert s["valid"].sum() >= 1
        idx = np.round(s["points"][s["valid"] > 0]).astype(int)
        assert ((idx >= 0) & (idx < 8)).all()
        # The crop is a window of the whole grid: the same label sees the same TSDF value.
        origin = np.round(whole["points"] - s["points"])[0].astype(int)
        grid = ds.tsdf(0)
        for p in idx:
            q = p + origin
            assert s["tsdf"][0][tuple(p)] == grid[tuple(q)]
        assert s["labels"][s["valid"] == 0].sum() == 0


@pytest.mark.parametrize(("row", "message"), [
    ("a,0,0,0,1,nan,0.1,0.1,0.05,1", "x is nan"),
    ("a,0,0,0,1,0.1,0.1,0.1,inf,1", "width is inf"),
    ("a,0,0,0,1,0.1,0.1,0.1,0.05,0.5", "label is 0.5"),
    ("a,0,0,0,0,0.1,0.1,0.1,0.05,1", "the quaternion"),
    ("a,0,0,0,1,0.1,0.1,0.1,-0.01,0", "width is -0.01"),
])
def test_label_rows_a_network_cannot_train_on_are_refused_with_their_line(tmp_path, row,
                                                                          message):
    p = tmp_path / "grasps.csv"
    p.write_text("scene_id,qx,qy,qz,qw,x,y,z,width,label\na,0,0,0,1,0.2,0.1,0.1,0.05,0\n"
                 f"{row}\n")
    with pytest.raises(DatasetError, match=f"grasps.csv:3: {message}"):
        read_grasps_csv(p)


def test_duplicate_rows_and_a_dataset_named_twice_are_refused(tmp_path, box_data):
    p = tmp_path / "grasps.csv"
    p.write_text("scene_id,qx,qy,qz,qw,x,y,z,width,label\na,0,0,0,1,0.1,0.1,0.1,0.05,1\n"
                 "b,0,0,0,1,0.1,0.1,0.1,0.05,1\na,0,0,0,1,0.1,0.1,0.1,0.05,1\n")
    with pytest.raises(DatasetError, match="grasps.csv:4: duplicate of row 2"):
        read_grasps_csv(p)
    with pytest.raises(DatasetError, match="named twice"):
        GraspDataset([box_data, str(box_data) + "/"], split="all")


def test_a_non_finite_or_truncated_scene_file_is_a_dataset_error(tmp_path):
    import shutil

    root = write_box_dataset(tmp_path / "d", n_scenes=2, resolution=16)
    ds = GraspDataset([root], split="all")
    scene = root / "scenes" / f"{ds.scene_id(0)}.npz"
    with np.load(scene) as z:
        arrays = dict(z)
    arrays["tsdf"][3, 3, 3] = np.nan
    np.savez_compressed(scene, **arrays)
    with pytest.raises(DatasetError, match="1 non-finite values"):
        GraspDataset([root], split="all").tsdf(0)
    other = root / "scenes" / f"{ds.scene_id(1)}.npz"
    shutil.copy(other, tmp_path / "whole.npz")
    other.write_bytes((tmp_path / "whole.npz").read_bytes()[:100])
    with pytest.raises(DatasetError, match="not a readable scene file"):
        GraspDataset([root], split="all").tsdf(1)
