"""benchmarks/grasp_contact_geometry.py: the palm gap, pad overlap, centre offset and pad
normals of a grasp read from an object's surface in the grasp frame."""

import sys
from pathlib import Path

import numpy as np
import trimesh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from grasp_contact_geometry import by_depth, grasp_geometry  # noqa: E402

from miscgrasp_drake.geometry import GripperSpec  # noqa: E402


def _box_surface(extents, centre, rotation=np.eye(3)):
    box = trimesh.creation.box(extents=extents)
    pts, faces = trimesh.sample.sample_surface(box, 40000, seed=1)
    return pts @ rotation.T + centre, box.face_normals[faces] @ rotation.T


def test_a_box_deep_between_the_pads_reads_its_depth_and_square_faces():
    g = GripperSpec()
    # 3 cm wide along the closing axis y, from z = 5 mm (5 mm below the palm) past the tips.
    pts, nrm = _box_surface((0.05, 0.03, 0.06), np.array([0.0, 0.0, 0.035]))
    m = grasp_geometry(pts, nrm, g)
    assert abs(m["palm_gap_mm"] - 5.0) < 0.5
    assert abs(m["pad_overlap_mm"] - 35.0) < 0.5
    assert m["centre_offset_mm"] < 0.5
    assert m["pad_normal_deg"] < 1.0
    assert m["x_coverage"] > 0.95


def test_a_shallow_off_centre_grasp_reads_a_large_gap_and_its_offset():
    g = GripperSpec()
    pts, nrm = _box_surface((0.05, 0.02, 0.06), np.array([0.0, 0.01, 0.063]))
    m = grasp_geometry(pts, nrm, g)
    assert abs(m["palm_gap_mm"] - 33.0) < 0.5  # only the last 7 mm of the pads
    assert abs(m["centre_offset_mm"] - 10.0) < 0.5


def test_faces_tilted_to_the_closing_axis_read_their_angle():
    g = GripperSpec()
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    about_x = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    pts, nrm = _box_surface((0.05, 0.03, 0.03), np.array([0.0, 0.0, 0.02]), about_x)
    assert abs(grasp_geometry(pts, nrm, g)["pad_normal_deg"] - 30.0) < 3.0


def test_nothing_between_the_fingers_is_no_row_and_bins_count_every_grasp():
    g = GripperSpec()
    pts, nrm = _box_surface((0.02, 0.02, 0.02), np.array([0.2, 0.0, 0.02]))
    assert grasp_geometry(pts, nrm, g) is None
    rows = [{"palm_gap_mm": gap, "outcome": o, "quality": q} for gap, o, q in
            [(5, "success", 0.9), (22, "slipped", 0.8), (35, "slipped", 0.7)]]
    table = by_depth("run", rows)
    assert sum(r["grasps"] for r in table) == 3
    assert next(r for r in table if r["palm gap (mm)"] == "[30, 41)")["slipped %"] == 100.0
