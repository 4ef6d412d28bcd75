"""Where the fingers meet the object: the contact geometry of the grasps a run executed.

    MISCGRASP_OBJECTS_ROOT=../shared/objects .venv/bin/python benchmarks/grasp_contact_geometry.py \
        --name grasp_geometry_validation \
        out/calibrated_s23/tune/pile-pile-val/miscgrasp-paper-cells-whole+checked-low \
        out/calibrated_s23/tune/pile-pile-val/miscgrasp-skip-infonce-all+checked-low

Each executed grasp of a run is set against the true mesh of the object it touched, posed as
the round recorded it (``scene_before`` of the attempt): no rendering, no simulation. The
object's surface, sampled, is read in the grasp frame G (palm-plane centre, z approach, y
closing; the fingers sweep ``|x| ≤ finger_width/2, 0 ≤ z ≤ finger_depth``):

* **palm gap**: distance from the palm plane to the nearest object point between the fingers
  (small: a deep grasp; near ``finger_depth``: only the fingertips reach the object);
* **pad overlap**: the part of the pads' depth the object spans between them;
* **centre offset**: how far the object's extent between the fingers sits off the closing
  centre (the 2F-85 closes symmetrically: an off-centre object is pushed first);
* **pad-normal angle**: the angle between the object's surface normals where each pad meets it
  and the closing axis (0°: faces square to the pads; past the friction cone, ≈ 27° at
  μ = 0.5, the contact slides);
* **x coverage**: the share of the pad width the object spans.

Rows: per run, all grasps and by outcome (success, slipped), medians; then per run and
palm-gap bin, the grasps' outcomes and median score (does the score know the depth?). Writes
``benchmarks/results/<name>.md`` and ``.csv``, and ``<name>_depth.md`` / ``.csv``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402

from miscgrasp_drake.errors import UserError  # noqa: E402
from miscgrasp_drake.evaluation.clutter_removal import load_rounds  # noqa: E402
from miscgrasp_drake.geometry import GripperSpec  # noqa: E402
from miscgrasp_drake.objects.registry import load_object_set  # noqa: E402

SURFACE_SAMPLES = 20000
#: points within this distance of the first surface each pad meets count as its contact (m)
CONTACT_BAND = 0.003
#: palm-gap bins (mm) of the depth table
GAP_BINS = ((0, 10), (10, 20), (20, 25), (25, 30), (30, 41))
METRICS = ("palm_gap_mm", "pad_overlap_mm", "centre_offset_mm", "pad_normal_deg",
           "x_coverage")


class MeshLibrary:
    """Object meshes by (set, name), loaded once, surface sampled once (seeded)."""

    def __init__(self, root: str | None):
        self.root = root
        self._sets: dict = {}
        self._samples: dict = {}

    def surface(self, set_name: str, name: str) -> tuple[np.ndarray, np.ndarray]:
        key = (set_name, name)
        if key not in self._samples:
            if set_name not in self._sets:
                self._sets[set_name] = load_object_set(set_name, root=self.root)
            asset = self._sets[set_name][name].load()
            mesh = trimesh.load(asset.visual_mesh, force="mesh", process=False)
            points, faces = trimesh.sample.sample_surface(mesh, SURFACE_SAMPLES, seed=0)
            self._samples[key] = (np.asarray(points), np.asarray(mesh.face_normals[faces]))
        return self._samples[key]


def grasp_geometry(points_G: np.ndarray, normals_G: np.ndarray, gripper: GripperSpec
                   ) -> dict[str, float] | None:
    """The contact metrics of one grasp from the object's surface samples in G; None when
    no object point lies between the fingers. The trial opens the gripper fully whatever
    width the network predicted (``sim.trial``), so the pads start ``max_opening`` apart."""
    half_x = gripper.finger_width / 2
    half_y = gripper.max_opening / 2
    inside = ((np.abs(points_G[:, 0]) <= half_x) & (np.abs(points_G[:, 1]) <= half_y)
              & (points_G[:, 2] >= 0.0) & (points_G[:, 2] <= gripper.finger_depth))
    if not inside.any():
        return None
    p, n = points_G[inside], normals_G[inside]
    y_lo, y_hi = p[:, 1].min(), p[:, 1].max()
    angles = []
    for side, edge in ((1.0, y_hi), (-1.0, y_lo)):
        band = np.abs(p[:, 1] - edge) <= CONTACT_BAND
        # The pad on the +y side closes along −y: a square face there has an outward normal
        # along +y.
        cos = np.clip(side * n[band, 1], -1.0, 1.0)
        angles.append(np.degrees(np.arccos(np.median(cos))))
    z = p[:, 2]
    return {"palm_gap_mm": 1e3 * float(z.min()),
            "pad_overlap_mm": 1e3 * float(z.max() - z.min()),
            "centre_offset_mm": 1e3 * float(abs(y_hi + y_lo) / 2),
            "pad_normal_deg": float(max(angles)),
            "x_coverage": float((p[:, 0].max() - p[:, 0].min()) / gripper.finger_width)}


def run_geometry(run_dir: Path, meshes: MeshLibrary, gripper: GripperSpec) -> list[dict]:
    """One row per executed grasp that touched a recorded object."""
    rows = []
    for rnd in load_rounds(run_dir):
        for a in rnd.attempts:
            idx, scene = a.object_index, a.scene_before
            if idx is None or idx < 0 or scene is None:
                continue
            obj = scene["objects"][idx]
            pts, nrm = meshes.surface(obj["set_name"], obj["name"])
            w, x, y, z = obj["quaternion_wxyz"]
            R_TO = Rotation.from_quat([x, y, z, w]).as_matrix()
            R_TG = Rotation.from_quat(a.quaternion_xyzw).as_matrix()
            p_T = obj["scale"] * pts @ R_TO.T + np.asarray(obj["position"])
            p_G = (p_T - np.asarray(a.position)) @ R_TG
            n_G = nrm @ R_TO.T @ R_TG
            g = grasp_geometry(p_G, n_G, gripper)
            if g is not None:
                rows.append({"outcome": a.outcome, "quality": a.quality, **g})
    return rows


def summarise(name: str, rows: list[dict]) -> list[dict]:
    out = []
    for label, keep in (("all", None), ("success", "success"), ("slipped", "slipped")):
        sel = [r for r in rows if keep is None or r["outcome"] == keep]
        row = {"run": name, "grasps": label, "n": len(sel)}
        for m in METRICS:
            row[m] = round(float(np.median([r[m] for r in sel])), 2) if sel else ""
        out.append(row)
    return out


def by_depth(name: str, rows: list[dict]) -> list[dict]:
    out = []
    for lo, hi in GAP_BINS:
        sel = [r for r in rows if lo <= r["palm_gap_mm"] < hi]
        n = len(sel)
        out.append({"run": name, "palm gap (mm)": f"[{lo}, {hi})", "grasps": n,
                    "share %": round(100 * n / len(rows), 1) if rows else "",
                    "success %": round(100 * sum(r["outcome"] == "success" for r in sel) / n, 1)
                    if n else "",
                    "slipped %": round(100 * sum(r["outcome"] == "slipped" for r in sel) / n, 1)
                    if n else "",
                    "median score": round(float(np.median([r["quality"] for r in sel])), 2)
                    if n else ""})
    return out


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="run folders written by `miscgrasp evaluate`")
    ap.add_argument("--name", default="grasp_geometry")
    ap.add_argument("--objects-root", default=None,
                    help="object sets' root (default: MISCGRASP_OBJECTS_ROOT)")
    args = ap.parse_args(argv)
    meshes, gripper = MeshLibrary(args.objects_root), GripperSpec()
    table, depth = [], []
    for r in args.runs:
        run = Path(r)
        if not (run / "run.json").is_file():
            raise SystemExit(f"grasp_contact_geometry: {run} is not a run folder (no run.json)")
        name = run.name
        try:
            rows = run_geometry(run, meshes, gripper)
        except UserError as e:
            raise SystemExit(f"grasp_contact_geometry: {e}") from None
        table += summarise(name, rows)
        depth += by_depth(name, rows)
        print(f"{name}: {len(rows)} grasps", flush=True)
    write_table(args.name, "Where the fingers meet the object (medians)", table,
                notes=__doc__.split("\n\n", 2)[2].strip() + "\n\nRuns: "
                + ", ".join(f"`{r}`" for r in args.runs))
    write_table(f"{args.name}_depth", "Outcomes by how deep the object sits between the pads",
                depth, notes=f"Palm gap: see `{args.name}.md`. Runs as there.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
