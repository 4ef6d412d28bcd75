"""VGN-style grasp detection on synthetic quality / rotation / width volumes."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from miscgrasp_drake.geometry.types import Workspace
from miscgrasp_drake.learning import detection
from miscgrasp_drake.learning.detection import (
    MAX_WIDTH,
    MIN_WIDTH,
    band_dilation_for,
    detect_grasps,
    gripper_band_dilation,
    nms_size_for,
    predict,
    process,
    select,
    tsdf_band_mask,
)

# Peaks in units of N/40 voxels: (centre, amplitude).
PEAKS = {"p1": ((10, 10, 10), 0.99), "p2": ((30, 12, 20), 0.97), "p3": ((20, 30, 10), 0.95),
         "low": ((30, 30, 30), 0.85), "wide": ((10, 30, 30), 0.999),
         "neighbour_of_p1": ((11, 10, 10), 0.985)}


def _volumes(n: int):
    u = n // 40
    ijk = np.stack(np.meshgrid(*(np.arange(n),) * 3, indexing="ij"), axis=-1).astype(float)
    qual = np.zeros((n,) * 3)
    rot = np.zeros((4, n, n, n))
    rot[3] = 1.0
    width = np.full((n,) * 3, 0.05)
    centres = {}
    for k, (name, (c, a)) in enumerate(PEAKS.items()):
        c = np.array(c) * u
        centres[name] = c
        d = np.linalg.norm(ijk - c, axis=-1) / u
        # A slightly domed plateau of radius 3·u voxels: survives σ = 1 voxel smoothing
        # above the 0.9 threshold, with its maximum at the centre.
        qual = np.maximum(qual, np.where(d <= 3, a * (1 - 1e-3 * d ** 2), 0.0))
        rot[:, c[0], c[1], c[2]] = Rotation.from_euler("z", 0.3 * (k + 1)).as_quat()
    c = centres["wide"]
    width[c[0] - 3 * u:c[0] + 3 * u + 1, c[1] - 3 * u:c[1] + 3 * u + 1,
          c[2] - 3 * u:c[2] + 3 * u + 1] = 0.08
    return qual, rot, width, centres


@pytest.mark.parametrize("n", [40, 80])
def test_peaks_in_order_and_neighbours_suppressed(n):
    ws = Workspace(origin=(0.1, -0.2, 0.0), size=0.4, resolution=n)
    qual, rot, width, centres = _volumes(n)
    inputs = [a.copy() for a in (qual, rot, width)]
    grasps = detect_grasps(qual, rot, width, workspace=ws)
    # Inputs are not modified.
    for a, b in zip(inputs, (qual, rot, width), strict=True):
        np.testing.assert_array_equal(a, b)
    assert [g.extras["voxel"] for g in grasps] == [tuple(centres[k]) for k in ("p1", "p2", "p3")]
    qs = [g.quality for g in grasps]
    assert qs == sorted(qs, reverse=True) and min(qs) > 0.9
    for g, k in zip(grasps, ("p1", "p2", "p3"), strict=True):
        np.testing.assert_allclose(g.position, ws.voxel_to_world(centres[k]))
        assert g.width == pytest.approx(0.05)
        i = list(PEAKS).index(k)
        np.testing.assert_allclose(g.rotation, Rotation.from_euler("z", 0.3 * (i + 1)).as_matrix(),
                                   atol=1e-12)
    # With a lower threshold the sub-threshold peak appears, after the others.
    more = detect_grasps(qual, rot, width, workspace=ws, threshold=0.8)
    assert [g.extras["voxel"] for g in more][-1] == tuple(centres["low"])
    assert len(more) == 4
    # max_grasps keeps the best ones.
    assert len(detect_grasps(qual, rot, width, workspace=ws, max_grasps=2)) == 2


def test_nms_window_scales_with_resolution():
    assert nms_size_for(40) == 4 and nms_size_for(80) == 8 and nms_size_for(160) == 16
    assert MIN_WIDTH == pytest.approx(0.009975) and MAX_WIDTH == pytest.approx(0.069975)


def test_nms_keeps_only_the_best_within_a_window():
    n = 40
    ws = Workspace(resolution=n)
    qual = np.zeros((n,) * 3)
    qual[10, 10, 10] = 0.99
    qual[11, 10, 10] = 0.95  # inside the window of the first
    qual[20, 10, 10] = 0.97  # far away
    rot = np.zeros((4, n, n, n))
    rot[3] = 1
    width = np.full((n,) * 3, 0.04)
    got = select(qual, rot, width, workspace=ws)
    assert [g.extras["voxel"] for g in got] == [(10, 10, 10), (20, 10, 10)]
    got = select(qual, rot, width, workspace=ws, nms_size=1)
    assert len(got) == 3


def test_band_mask_removes_grasps_inside_objects():
    n = 40
    ws = Workspace(resolution=n)
    qual, rot, width, centres = _volumes(n)
    tsdf = np.full((n,) * 3, 0.75, np.float32)  # outside band everywhere...
    c = centres["p2"]
    tsdf[c[0] - 4:c[0] + 5, c[1] - 4:c[1] + 5, c[2] - 4:c[2] + 5] = 0.3  # ...but p2 is inside
    got = detect_grasps(qual, rot, width, workspace=ws, tsdf=tsdf)
    assert [g.extras["voxel"] for g in got] == [tuple(centres[k]) for k in ("p1", "p3")]
    # VGN's mask: grows the outside band by round(N/20) voxels into unknown space only.
    t = np.zeros((n,) * 3, np.float32)
    t[20] = 0.7
    t[19] = 0.3
    m = tsdf_band_mask(t)
    assert m[20:23].all() and not m[23].any() and not m[19].any() and not m[:19].any()


def test_predict_normalises_and_checks():
    n = 40
    qual, rot, width, _ = _volumes(n)
    q, r, w = predict(np.zeros((n,) * 3, np.float32), lambda t: (qual, 3.0 * rot, width))
    np.testing.assert_allclose(np.linalg.norm(r, axis=0), 1.0)
    with pytest.raises(ValueError, match="rotation volume"):
        predict(np.zeros((n,) * 3), lambda t: (qual, rot[:3], width))
    with pytest.raises(ValueError, match="does not match the TSDF"):
        predict(np.zeros((20,) * 3), lambda t: (qual, rot, width))
    with pytest.raises(ValueError, match="width volume"):
        process(qual, rot, width[:-1])
    with pytest.raises(ValueError, match="resolution"):
        select(qual, rot, width, workspace=Workspace(resolution=80))


def test_detection_is_pure_numpy():
    assert "torch" not in detection.__dict__ and "pydrake" not in str(detection.__dict__)
    src = open(detection.__file__).read()
    assert "import torch" not in src and "pydrake" not in src
    assert "miscgrasp_drake.learning.detection" in sys.modules


def test_gripper_band_reaches_one_finger_depth():
    # VGN: 7.5 mm voxels, truncation 4 voxels (3 cm), 5 cm fingers → its 2-voxel dilation.
    assert gripper_band_dilation(0.3 / 40, 4.0, 0.05) == 2 == band_dilation_for(40)
    # This project's default: 1 cm voxels and 4 cm truncation already reach the 4 cm pads.
    assert gripper_band_dilation(0.01, 4.0, 0.04) == 0
    # Finer grids or shorter truncation need the band grown to keep the reach.
    assert gripper_band_dilation(0.005, 4.0, 0.04) == 4
    assert gripper_band_dilation(0.01, 8.0, 0.04) == 0
