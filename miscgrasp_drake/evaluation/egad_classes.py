"""The MISCGrasp authors' EGAD-Single classes: easy / medium / hard, with per-object weights.

For each of the 147 EGAD-Single objects (49 shapes × small / medium / large):

* complexity c: EGAD's shape-complexity entropy of the mesh (``objects.egad``; it is scale
  invariant, so the three sizes of a shape share it);
* difficulty d = 1 − success rate of simulated grasp trials on the object alone: six-view
  TSDF (``resolution``³) surface points with normal_z > −0.1, each offset outward along its
  normal by U(0, finger_depth), approached along −normal at 12 yaws over 2π. The gripper is
  symmetric under a half turn about its approach axis, so yaw and yaw + π are the same grasp:
  only the 6 distinct yaws over π are simulated and each counts twice (the success rate is
  that of the 12). Candidates whose five-keypoint gripper model lies in occupied TSDF space
  (``geometry.keypoints``) fail without a physics trial (they would collide);
* z-scores over the 147, score = 0.3·z_c + 0.7·z_d, sorted ascending: easy = first 39,
  medium = next 69, hard = last 39;
* weights: within a class, wᵢ = (scoreᵢ − min score over all 147 + 1), normalised so the
  class sums to 100 (the "+ 1", one z-score unit, keeps the easiest object's weight
  positive; the paper does not say how its scores are shifted).

``run_egad_classes`` computes this once and writes ``egad_classes.md`` / ``.csv``; the table
also reports how the ranks compare with EGAD's own grid codes (letter A–G, digit 0–6) by
Spearman rank correlation.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses as dc
import json
import logging
import multiprocessing
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from miscgrasp_drake.atomic import atomic_write, atomic_write_text

logger = logging.getLogger(__name__)

CLASS_SIZES = {"easy": 39, "medium": 69, "hard": 39}
W_COMPLEXITY, W_DIFFICULTY = 0.3, 0.7


@dc.dataclass
class EgadClassConfig:
    """Settings of the difficulty trials.

    Args:
        points_per_object: surface points sampled per object (each gives 6 simulated yaws).
        yaws: yaws over 2π (even; yaw + π repeats yaw, see module doc).
        resolution: voxels per side of the sampling TSDF (0.4 m workspace).
        normal_z_min: keep surface points with normal_z above this.
        seed: base seed; object k uses ``SeedSequence([seed, k])``.
        workers: parallel processes (1: this process).
    """

    points_per_object: int = 8
    yaws: int = 12
    resolution: int = 80
    normal_z_min: float = -0.1
    seed: int = 0
    workers: int = 1


@dc.dataclass
class ObjectDifficulty:
    name: str
    complexity: float
    trials: int  # simulated (distinct) trials
    successes: int
    pruned: int  # candidates failed by the keypoint check
    candidates: int  # distinct candidates (points × yaws/2)
    seconds: float

    @property
    def success_rate(self) -> float:
        return self.successes / self.candidates if self.candidates else 0.0

    @property
    def difficulty(self) -> float:
        return 1.0 - self.success_rate


def object_difficulty(entry, index: int, config: EgadClassConfig) -> ObjectDifficulty:
    """Grasp trials on one EGAD-Single object (``ObjectEntry``) alone on the table."""
    from miscgrasp_drake.datagen.candidates import candidate_rotations
    from miscgrasp_drake.geometry import Grasp, GripperSpec, Workspace
    from miscgrasp_drake.geometry.keypoints import tsdf_collision_mask
    from miscgrasp_drake.objects.egad import shape_complexity
    from miscgrasp_drake.objects.registry import ObjectSet
    from miscgrasp_drake.perception.rigs import CameraIntrinsics, EvalRig
    from miscgrasp_drake.perception.tsdf import fuse_views
    from miscgrasp_drake.sim.scene_builders import ScaleConfig, SceneConfig, build_scene
    from miscgrasp_drake.sim.trial import execute_grasp
    from miscgrasp_drake.sim.world import GraspWorld

    t0 = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, index]))
    one = ObjectSet(entry.set_name, (entry,))
    scene, assets = build_scene(one, SceneConfig("single", scale=ScaleConfig(mode="fixed")),
                                int(rng.integers(2**31)), scene_id=entry.name)
    world = GraspWorld(scene, assets, renderer=True)
    world.set_object_poses(scene)
    ws = Workspace(size=world.config.workspace_size, resolution=config.resolution)
    K = CameraIntrinsics.d435()
    poses = EvalRig().poses(ws)
    fuser = fuse_views([world.render_depth(X, K) for X in poses], K, poses, backend="open3d",
                       workspace=ws, truncation_voxels=4.0)
    grid = fuser.grid()
    pts, nrm = fuser.point_cloud()
    keep = (nrm[:, 2] > config.normal_z_min) & (pts[:, 2] > 0.002)
    pts, nrm = pts[keep], nrm[keep]
    spec: GripperSpec = world.config.gripper_spec
    yaws = np.arange(config.yaws // 2) * (2 * np.pi / config.yaws)  # the distinct half
    trials = successes = pruned = candidates = 0
    if len(pts):
        pick = rng.choice(len(pts), size=config.points_per_object,
                          replace=len(pts) < config.points_per_object)
        for p, n in zip(pts[pick], nrm[pick], strict=True):
            n = n / np.linalg.norm(n)
            pos = p + n * rng.uniform(0.0, spec.finger_depth)
            Rs = candidate_rotations(n, yaws)  # datagen's surface frame, turned
            hit = tsdf_collision_mask(Rs, np.repeat(pos[None], len(Rs), 0), grid, ws, spec)
            for R, collides in zip(Rs, hit, strict=True):
                candidates += 1
                if collides:
                    pruned += 1
                    continue
                world.set_object_poses(scene)
                trials += 1
                successes += execute_grasp(world, Grasp(R, pos)).success
    return ObjectDifficulty(entry.name, shape_complexity(entry.source_path), trials, successes,
                            pruned, candidates, time.perf_counter() - t0)


def _zscore(x: np.ndarray) -> np.ndarray:
    sd = x.std()
    return (x - x.mean()) / sd if sd > 0 else np.zeros_like(x)


def assign_classes(names: list[str], complexity, difficulty,
                   sizes: dict[str, int] | None = None) -> list[dict]:
    """Rows with z-scores, score, rank, class and weight (module doc), sorted by score."""
    sizes = CLASS_SIZES if sizes is None else sizes
    c, d = np.asarray(complexity, float), np.asarray(difficulty, float)
    if sum(sizes.values()) != len(names):
        raise ValueError(f"class sizes {sizes} do not add up to {len(names)} objects")
    zc, zd = _zscore(c), _zscore(d)
    score = W_COMPLEXITY * zc + W_DIFFICULTY * zd
    order = np.argsort(score, kind="stable")
    labels = np.empty(len(names), dtype=object)
    start = 0
    for cls, k in sizes.items():
        labels[order[start:start + k]] = cls
        start += k
    shifted = score - score.min() + 1.0
    weights = np.zeros(len(names))
    for cls in sizes:
        m = labels == cls
        weights[m] = 100.0 * shifted[m] / shifted[m].sum()
    rank = np.empty(len(names), int)
    rank[order] = np.arange(len(names))
    rows = [{"name": names[i], "grid_code": names[i].split("-")[0],
             "size": names[i].split("-")[-1], "complexity": float(c[i]),
             "difficulty": float(d[i]), "z_complexity": float(zc[i]),
             "z_difficulty": float(zd[i]), "score": float(score[i]), "rank": int(rank[i]),
             "class": str(labels[i]), "weight": float(weights[i])} for i in range(len(names))]
    return sorted(rows, key=lambda r: r["rank"])


def grid_code_correlation(rows: list[dict]) -> dict[str, float]:
    """Spearman ρ of our measures against EGAD's grid codes (letter A–G → 0–6, digit 0–6)."""
    from scipy.stats import spearmanr

    letter = [ord(r["grid_code"][0]) - ord("A") for r in rows]
    digit = [int(r["grid_code"][1:]) for r in rows]
    out = {}
    for key in ("complexity", "difficulty", "score"):
        v = [r[key] for r in rows]
        out[f"{key}~letter"] = float(spearmanr(v, letter).statistic)
        out[f"{key}~digit"] = float(spearmanr(v, digit).statistic)
    return out


def load_class_table(path: str | Path) -> dict[str, tuple[str, float]]:
    """``{name: (class, weight)}`` from an ``egad_classes.csv`` (for ``metrics``)."""
    with open(path, newline="") as f:
        return {r["name"]: (r["class"], float(r["weight"])) for r in csv.DictReader(f)}


def _difficulty_job(entries, indices, config) -> list[ObjectDifficulty]:
    import torch

    torch.set_num_threads(1)
    return [object_difficulty(e, k, config) for e, k in zip(entries, indices, strict=True)]


def run_egad_classes(config: EgadClassConfig, out_dir: str | Path, *,
                     work_dir: str | Path | None = None,
                     objects_root: str | Path | None = None, limit: int | None = None,
                     progress: bool = True) -> list[dict]:
    """Trials on every EGAD-Single object, the classes, and the written table.

    Per-object results are kept in ``work_dir`` (one JSON each; default
    ``~/.cache/miscgrasp_drake/egad_trials``), so a killed run resumes where it stopped.
    """
    from miscgrasp_drake.objects.registry import load_object_set

    entries = list(load_object_set("egad-eval", root=objects_root))[:limit]
    work = (Path(work_dir) if work_dir is not None
            else Path.home() / ".cache" / "miscgrasp_drake" / "egad_trials")
    work.mkdir(parents=True, exist_ok=True)
    tag = f"p{config.points_per_object}-y{config.yaws}-r{config.resolution}-s{config.seed}"
    t0 = time.perf_counter()
    results: list[ObjectDifficulty | None] = [None] * len(entries)
    todo = []
    for k, e in enumerate(entries):
        f = work / f"{e.name}.{tag}.json"
        if f.is_file():
            results[k] = ObjectDifficulty(**json.loads(f.read_text()))
        else:
            todo.append(k)

    def done(k: int, r: ObjectDifficulty) -> None:
        results[k] = r
        atomic_write_text(work / f"{r.name}.{tag}.json", json.dumps(dc.asdict(r)))
        bar.update()

    bar = tqdm(total=len(entries), initial=len(entries) - len(todo), desc="egad difficulty",
               unit="obj", disable=not progress)
    if config.workers <= 1:
        for k in todo:
            done(k, object_difficulty(entries[k], k, config))
    else:
        # One job per shape: its size variants share one (slow) import, which two workers
        # would otherwise both compute.
        groups: dict[str, list[int]] = {}
        for k in todo:
            groups.setdefault(str(entries[k].source_path), []).append(k)
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(config.workers, mp_context=ctx) as pool:
            futs = {pool.submit(_difficulty_job, [entries[k] for k in ks], ks, config): ks
                    for ks in groups.values()}
            for f in cf.as_completed(futs):
                for k, r in zip(futs[f], f.result(), strict=True):
                    done(k, r)
    bar.close()
    wall = time.perf_counter() - t0
    seconds = sum(r.seconds for r in results)
    sizes = CLASS_SIZES if len(entries) == 147 else _scaled_sizes(len(entries))
    rows = assign_classes([r.name for r in results], [r.complexity for r in results],
                          [r.difficulty for r in results], sizes)
    by_name = {r.name: r for r in results}
    for row in rows:
        r = by_name[row["name"]]
        row.update(trials=r.trials, successes=r.successes, pruned=r.pruned,
                   candidates=r.candidates)
    write_class_table(rows, out_dir, config, wall, seconds)
    return rows


def _scaled_sizes(n: int) -> dict[str, int]:
    """39/69/39 scaled to ``n`` objects (partial runs and tests)."""
    easy = int(round(n * 39 / 147))
    return {"easy": easy, "medium": n - 2 * easy, "hard": easy}


def write_class_table(rows: list[dict], out_dir: str | Path, config: EgadClassConfig,
                      wall_time: float, object_seconds: float | None = None) -> Path:
    """``egad_classes.csv`` (one row per object) and ``egad_classes.md`` (summary + table)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cols = list(rows[0])

    def write_csv(f):
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    atomic_write(out / "egad_classes.csv", write_csv)
    rho = grid_code_correlation(rows)
    lines = [
        "# EGAD-Single classes (MISCGrasp authors' recipe)", "",
        f"{len(rows)} objects; difficulty from {config.points_per_object} surface points × "
        f"{config.yaws} yaws per object ({config.yaws // 2} distinct yaws simulated, "
        f"see `evaluation/egad_classes.py`), sampling TSDF {config.resolution}³ over 0.4 m, "
        f"seed {config.seed}; the per-object jobs took {(object_seconds or wall_time) / 60:.1f} "
        f"min in all ({config.workers} worker(s); wall time including the one-off CoACD "
        f"import of each mesh, on a busy shared machine). Score = 0.3·z(complexity) + 0.7·z(difficulty); easy / medium / hard = "
        f"{', '.join(str(sum(r['class'] == c for r in rows)) for c in CLASS_SIZES)} objects.",
        "", "## Per class", "",
        "| class | objects | mean complexity (bits) | mean difficulty | small / medium / large |"
        " weight min–max |", "|---|---|---|---|---|---|"]
    for cls in CLASS_SIZES:
        m = [r for r in rows if r["class"] == cls]
        if not m:
            continue
        sizes = "/".join(str(sum(r["size"] == s for r in m)) for s in ("small", "medium", "large"))
        lines.append(f"| {cls} | {len(m)} | {np.mean([r['complexity'] for r in m]):.2f} | "
                     f"{np.mean([r['difficulty'] for r in m]):.3f} | {sizes} | "
                     f"{min(r['weight'] for r in m):.2f}–{max(r['weight'] for r in m):.2f} |")
    lines += ["", "## Against EGAD's grid codes (Spearman ρ)", "",
              "EGAD names objects by their cell in its 7×7 search grid: the letter A–G and the "
              "digit 0–6 (taken here as 0–6 each).", "",
              "| measure | ρ vs letter | ρ vs digit |", "|---|---|---|"]
    for key in ("complexity", "difficulty", "score"):
        lines.append(f"| {key} | {rho[f'{key}~letter']:+.3f} | {rho[f'{key}~digit']:+.3f} |")
    axis = "digit" if abs(rho["complexity~digit"]) >= abs(rho["complexity~letter"]) else "letter"
    other = "letter" if axis == "digit" else "digit"
    lines += ["", f"Our complexity follows the grid {axis} (ρ = {rho[f'complexity~{axis}']:+.2f}),"
              f" so EGAD's {axis} is its complexity axis and the {other} its grasp-difficulty "
              f"axis; our trial-based difficulty against the {other}: ρ = "
              f"{rho[f'difficulty~{other}']:+.2f} (EGAD ranks by Ferrari–Canny quality at "
              "its own 0.1 m size; ours mixes three sizes and a different gripper)."]
    lines += ["", "## Objects (by score)", "",
              "| rank | name | class | weight | complexity | difficulty | trials | successes "
              "| pruned | score |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['rank']} | {r['name']} | {r['class']} | {r['weight']:.3f} | "
                     f"{r['complexity']:.3f} | {r['difficulty']:.3f} | {r.get('trials', '')} | "
                     f"{r.get('successes', '')} | {r.get('pruned', '')} | {r['score']:+.3f} |")
    path = out / "egad_classes.md"
    atomic_write_text(path, "\n".join(lines) + "\n")
    logger.info("wrote %s and egad_classes.csv", path)
    return path
