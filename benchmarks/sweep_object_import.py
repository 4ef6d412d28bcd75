"""Import every object of every shared set (and the procedural set) into a fresh cache.

    nice .venv/bin/python benchmarks/sweep_object_import.py [--root DIR] [--keep-cache]

Per set: imported / rejected (with reasons), decomposition and mass sources, cold and cached
import time per object, and whether every asset's SDF loads into one Drake plant. Also the EGAD
shape complexity of the 49 EGAD meshes on their 7×7 grid. Writes
``benchmarks/results/object_import.md`` and ``object_import.csv`` (one row per entry).
The data root is ``--root`` or ``$MISCGRASP_OBJECTS_ROOT`` (default ``../shared/objects``).
"""

from __future__ import annotations

import argparse
import collections
import csv
import datetime
import json
import logging
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from miscgrasp_drake.objects.assets import ObjectImportError
from miscgrasp_drake.objects.egad import shape_complexity
from miscgrasp_drake.objects.registry import list_object_sets, load_object_set

RESULTS = Path(__file__).resolve().parent / "results"
REPO = Path(__file__).resolve().parents[1]


def sweep_set(name: str, root: Path, cache: Path) -> tuple[dict, list[dict]]:
    objects = load_object_set(name, root=root, cache_dir=cache)
    rows, assets = [], []
    seen: set[str] = set()

    def already_counted(a) -> bool:  # EGAD size variants share one entry: count its build once
        dup = a.content_hash in seen
        seen.add(a.content_hash)
        return dup

    for e in objects:
        t = time.perf_counter()
        try:
            a = e.load(cache_dir=cache)
        except ObjectImportError as err:
            rows.append({"set": name, "name": e.name, "status": "rejected", "reason": err.reason})
            continue
        t_first = time.perf_counter() - t
        if a.from_cache:  # an earlier (interrupted) sweep built it: report its build time
            t_first = json.loads((a.cache_path / "asset.json").read_text()).get("build_s", "")
        t = time.perf_counter()
        e.load(cache_dir=cache)
        t_cached = time.perf_counter() - t
        m, inertia = a.mass_properties(e.default_scale)
        assets.append((a, e))
        rows.append({
            "set": name, "name": e.name, "status": "ok", "reason": "",
            "cold_s": "" if t_first == "" or already_counted(a) else round(t_first, 4), "cached_ms": round(1e3 * t_cached, 3),
            "scale": e.default_scale, "mass_kg": round(m, 5),
            "max_extent_m": round(max(a.extents) * e.default_scale, 4),
            "pieces": len(a.collision_pieces), "decomposition": a.decomposition,
            "mass_source": a.mass_source, "watertight": a.is_watertight,
        })  # fmt: skip
    # Every asset's SDF into one plant: parsing and inertia validity.
    plant = MultibodyPlant(1e-3)
    drake_fail = 0
    for i, (a, e) in enumerate(assets):
        try:
            Parser(plant).AddModelsFromString(a.to_sdf(e.default_scale, f"m{i}"), "sdf")
        except Exception as err:  # report, keep sweeping
            drake_fail += 1
            logging.error("Drake rejected %s: %s", e.name, err)
    plant.Finalize()
    ok = [r for r in rows if r["status"] == "ok"]
    cold = [r["cold_s"] for r in ok if r["cold_s"] != ""]
    masses = [r["mass_kg"] for r in ok]
    summary = {
        "set": name, "entries": len(objects), "imported": len(ok),
        "rejected": len(rows) - len(ok), "drake_load_failures": drake_fail,
        "cold_imports": len(cold),
        "cold_s_median": float(np.median(cold)) if cold else float("nan"),
        "cold_s_max": float(np.max(cold)) if cold else float("nan"),
        "cold_s_total": float(np.sum(cold)) if cold else 0.0,
        "cached_ms_median": float(np.median([r["cached_ms"] for r in ok])) if ok else float("nan"),
        "mass_kg_range": f"{min(masses):.3g}–{max(masses):.3g}" if masses else "",
        "pieces_median": float(np.median([r["pieces"] for r in ok])) if ok else float("nan"),
        "decomposition": dict(collections.Counter(r["decomposition"] for r in ok)),
        "mass_source": dict(collections.Counter(r["mass_source"] for r in ok)),
    }  # fmt: skip
    return summary, rows


def egad_grid(root: Path) -> tuple[np.ndarray, float]:
    t = time.perf_counter()
    h = np.array([
        [shape_complexity(root / "egad_eval" / f"{letter}{d}.obj") for d in range(7)]
        for letter in "ABCDEFG"
    ])  # fmt: skip
    return h, (time.perf_counter() - t) / 49


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {n}" for k, n in v.items())
    return str(v)


def write_report(summaries, rows, grid, t_metric, wall_s) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    cols = list(summaries[0])
    lines = [
        "# Object import sweep", "",
        f"Measured {datetime.date.today()} on {platform.node()} ({os.cpu_count()} cores, shared; "
        f"`nice`), fresh cache, wall time {wall_s / 60:.1f} min. `cold` = first import of a file "
        "(EGAD size variants share one cache entry: 49 cold imports for 147 entries); "
        "`cached` = the same import again, served from the cache. Masses at the entry's default "
        "scale and 500 kg/m³.", "",
        "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols),
        *("| " + " | ".join(_fmt(s[c]) for c in cols) + " |" for s in summaries),
    ]  # fmt: skip
    rejected = [r for r in rows if r["status"] != "ok"]
    lines += ["", f"## Rejections ({len(rejected)})", ""]
    lines += [f"- {r['set']} / {r['name']}: {r['reason']}" for r in rejected] or ["none"]
    slow = sorted(
        (r for r in rows if r.get("cold_s") not in ("", None)), key=lambda r: -r["cold_s"]
    )
    lines += ["", "## Slowest cold imports", ""]
    lines += [
        f"- {r['set']} / {r['name']}: {r['cold_s']:.1f} s, {r['pieces']} pieces" for r in slow[:8]
    ]
    lines += [
        "", "## EGAD shape complexity (bits; rows = letter, columns = digit)", "",
        f"Angular-deficit entropy, 512 bins on [−2π, 2π); {1e3 * t_metric:.0f} ms per mesh.", "",
        "| | " + " | ".join(str(d) for d in range(7)) + " | mean |", "|---" * 9 + "|",
    ]  # fmt: skip
    for letter, row in zip("ABCDEFG", grid, strict=True):
        lines.append(
            f"| {letter} | " + " | ".join(f"{h:.2f}" for h in row) + f" | {row.mean():.2f} |"
        )
    lines.append("| mean | " + " | ".join(f"{h:.2f}" for h in grid.mean(0)) + " | |")
    digit_r = np.corrcoef(np.tile(np.arange(7), 7), grid.ravel())[0, 1]
    letter_r = np.corrcoef(np.repeat(np.arange(7), 7), grid.ravel())[0, 1]
    lines += [
        "", f"Correlation of complexity with the digit: r = {digit_r:.2f}; with the letter: "
        f"r = {letter_r:.2f}. A0 = {grid[0, 0]:.2f} bits, G6 = {grid[6, 6]:.2f} bits.",
    ]  # fmt: skip
    (RESULTS / "object_import.md").write_text("\n".join(lines) + "\n")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(RESULTS / "object_import.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    logging.warning("wrote %s", RESULTS / "object_import.md")


def main() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=None)
    p.add_argument("--keep-cache", action="store_true", help="keep the sweep's cache directory")
    p.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="use (and keep) this cache; a rerun resumes an interrupted sweep",
    )
    p.add_argument(
        "--sets",
        nargs="*",
        default=sorted(list_object_sets(), key=lambda n: n == "egad-eval"),  # slowest last
        help="subset of the sets",
    )
    args = p.parse_args()
    root = args.root or Path(
        os.environ.get("MISCGRASP_OBJECTS_ROOT", REPO.parent / "shared" / "objects")
    )
    if args.cache_dir:
        cache = args.cache_dir
        cache.mkdir(parents=True, exist_ok=True)
    else:
        base = Path.home() / ".cache" / "miscgrasp_drake"
        base.mkdir(parents=True, exist_ok=True)
        cache = Path(tempfile.mkdtemp(prefix="sweep-", dir=base))
    t0 = time.perf_counter()
    summaries, rows = [], []
    grid, t_metric = egad_grid(root)
    try:
        for name in args.sets:
            t = time.perf_counter()
            s, r = sweep_set(name, root, cache)
            logging.warning("%s: %d/%d in %.0f s", name, s["imported"], s["entries"],
                            time.perf_counter() - t)  # fmt: skip
            summaries.append(s)
            rows += r
            write_report(summaries, rows, grid, t_metric, time.perf_counter() - t0)  # partial
    finally:
        if not (args.keep_cache or args.cache_dir):
            shutil.rmtree(cache, ignore_errors=True)


if __name__ == "__main__":
    main()
