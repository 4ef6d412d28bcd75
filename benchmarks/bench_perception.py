"""Perception benchmark: TSDF fusion time (Open3D vs torch) and keypoint-check throughput.

Six synthetic 640×480 depth images of a table with a few spheres (analytic ray casting, no
renderer needed) from the evaluation rig are fused at 40³, 80³ and 160³ over a 0.4 m
workspace. Prints a table and writes ``benchmarks/results/perception.{md,csv}``.

    .venv/bin/python benchmarks/bench_perception.py [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores, busy_cores_note  # noqa: E402

from miscgrasp_drake.geometry.keypoints import tsdf_collision_mask  # noqa: E402
from miscgrasp_drake.geometry.types import Workspace  # noqa: E402
from miscgrasp_drake.perception.rigs import CameraIntrinsics, EvalRig  # noqa: E402
from miscgrasp_drake.perception.tsdf import compare_states, make_tsdf_fuser  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
TABLE_Z = 0.05


def synthetic_views(ws: Workspace, K: CameraIntrinsics):
    """Depth images of the table plane and three spheres, by exact ray casting."""
    c = ws.center
    spheres = [(c + [0.0, 0.0, TABLE_Z + 0.05 - c[2]], 0.05),
               (c + [0.08, 0.06, TABLE_Z + 0.03 - c[2]], 0.03),
               (c + [-0.07, 0.05, TABLE_Z + 0.04 - c[2]], 0.04)]
    poses = EvalRig().poses(ws)
    v, u = np.mgrid[0:K.height, 0:K.width]
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones(u.shape)], -1)
    depths = []
    for X in poses:
        d_W = rays @ X[:3, :3].T
        o = X[:3, 3]
        t = np.where(d_W[..., 2] < 0, (TABLE_Z - o[2]) / np.minimum(d_W[..., 2], -1e-12), np.inf)
        for s, r in spheres:
            oc = o - s
            a = np.sum(d_W * d_W, -1)
            b = np.sum(d_W * oc, -1)
            disc = b * b - a * (oc @ oc - r * r)
            ts = np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / a, np.inf)
            t = np.minimum(t, ts)
        depths.append(t.astype(np.float32))  # t is the depth: rays have unit z in C
    return depths, poses


def time_fusion(backend, ws, K, depths, poses, repeats, device=None):
    fuser = make_tsdf_fuser(backend, ws, device=device)
    times = []
    for r in range(repeats + 1):
        fuser.reset()
        if device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for d, X in zip(depths, poses, strict=True):
            fuser.integrate(d, K, X)
        if device == "cuda":
            torch.cuda.synchronize()
        if r:  # the first run warms caches (voxel grid, ray scales)
            times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    n_points = len(fuser.point_cloud()[0])
    t_pc = time.perf_counter() - t0
    return fuser, min(times), float(np.median(times)), t_pc, n_points


def time_keypoints(grid, ws, m, repeats):
    rng = np.random.default_rng(0)
    p = ws.center + rng.uniform(-0.15, 0.15, (m, 3))
    R = Rotation.random(m, random_state=0).as_matrix()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        mask = tsdf_collision_mask(R, p, grid, ws)
        best = min(best, time.perf_counter() - t0)
    return m / best, float(mask.mean())


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads")
    ap.add_argument("--resolutions", type=int, nargs="+", default=[40, 80, 160])
    ap.add_argument("--grasps", type=int, default=50000, help="candidates per keypoint run")
    args = ap.parse_args()
    args.busy_cores = busy_cores()
    if args.threads:
        torch.set_num_threads(args.threads)
    K = CameraIntrinsics.d435()
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    rows = []
    for n in args.resolutions:
        ws = Workspace(origin=(0.0, 0.0, 0.0), size=0.4, resolution=n)
        depths, poses = synthetic_views(ws, K)
        o3d_f, o3d_best, o3d_med, o3d_pc, o3d_np = time_fusion("open3d", ws, K, depths, poses,
                                                               args.repeats)
        for dev in devices:
            t_f, t_best, t_med, t_pc, t_np = time_fusion("torch", ws, K, depths, poses,
                                                         args.repeats, device=dev)
            cmp = compare_states(o3d_f.state(), t_f.state())
            kps, frac = time_keypoints(o3d_f.grid(), ws, args.grasps, args.repeats)
            rows.append({
                "resolution": n, "torch_device": dev,
                "open3d_ms": round(1e3 * o3d_best, 1), "torch_ms": round(1e3 * t_best, 1),
                "torch_over_open3d": round(t_best / o3d_best, 2),
                "open3d_median_ms": round(1e3 * o3d_med, 1),
                "torch_median_ms": round(1e3 * t_med, 1),
                "open3d_cloud_ms": round(1e3 * o3d_pc, 1), "torch_cloud_ms": round(1e3 * t_pc, 1),
                "points_open3d": o3d_np, "points_torch": t_np,
                "same_sign": round(cmp["same_sign"], 5),
                "mean_abs_diff": f"{cmp['mean_abs_diff']:.2e}",
                "keypoint_checks_per_s": int(kps), "pruned_fraction": round(frac, 3),
            })
            print(rows[-1], flush=True)
    write(rows, args)


def write(rows, args):
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "perception.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    head = ("| N³ | torch device | Open3D ms | torch ms | torch/Open3D | cloud ms (O3D / torch) "
            "| same sign | mean abs Δtsdf | keypoint checks/s |")
    lines = [
        "# Perception benchmark",
        "",
        "Fusion of six 640×480 depth images (D435-like intrinsics, evaluation rig, synthetic "
        "table + spheres) into a 0.4 m workspace, truncation 4 voxels; best of "
        f"{args.repeats} after a warm-up (medians in the CSV). Keypoint checks: "
        f"{args.grasps} random candidates, grasp + pre-grasp, 9 points each, on the Open3D grid.",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__} with {torch.get_num_threads()} threads, "
        f"{busy_cores_note(args.busy_cores)}; compare within a row.",
        "",
        head,
        "|" + "|".join(["---"] * 9) + "|",
    ]
    for r in rows:
        lines.append(
            f"| {r['resolution']} | {r['torch_device']} | {r['open3d_ms']} | {r['torch_ms']} | "
            f"{r['torch_over_open3d']} | {r['open3d_cloud_ms']} / {r['torch_cloud_ms']} | "
            f"{r['same_sign']} | {r['mean_abs_diff']} | {r['keypoint_checks_per_s']:,} |")
    text = "\n".join(lines) + "\n"
    (RESULTS / "perception.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
