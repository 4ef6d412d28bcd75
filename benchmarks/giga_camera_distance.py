"""GIGA's side view at two distances: what its depth noise costs in metres.

    .venv/bin/python benchmarks/giga_camera_distance.py --rounds 60

GIGA's dex noise multiplies each depth image by one gamma factor (σ ≈ 3 %), so the whole
observed scene shifts along the view ray by ≈ 3 % of the camera's distance. GIGA's camera is
0.6 m away (2 × its 0.3 m workspace); this package's workspace is 0.4 m, and a rig scaled with
it (2 × 0.4 m) would put 33 % more error in metres into every volume. The top-down heuristic
(no learning, so no training distribution to match) on the validation seed with the training
objects (`pile-pile-val` under `--protocol giga`), with the protocol's camera at 0.6 m and at
0.8 m, each with and without the noise; the same scenes in every row. Writes
``benchmarks/results/<name>.md`` / ``.csv``.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_table  # noqa: E402


def variants():
    from miscgrasp_drake.evaluation.experiments import validation_experiment

    base = validation_experiment("pile-pile", "giga")
    far = base.replace(rig=dc.replace(base.rig, radius=0.8))
    return {"0.6 m, dex noise (the protocol)": base, "0.8 m, dex noise": far,
            "0.8 m, no noise": far.replace(depth_noise=None),
            "0.6 m, no noise": base.replace(depth_noise=None)}


def main(argv=None) -> int:
    from miscgrasp_drake.evaluation.clutter_removal import run_experiment
    from miscgrasp_drake.evaluation.metrics import summarize
    from miscgrasp_drake.planning import TopDownPlanner
    from miscgrasp_drake.seeds import VALIDATION_SEED

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=60)
    p.add_argument("--out", default="out/giga_camera_distance", help="run folders")
    p.add_argument("--objects-root", default=None)
    p.add_argument("--name", default="giga_camera_distance")
    args = p.parse_args(argv)
    rows = []
    for i, (name, exp) in enumerate(variants().items()):
        logs = run_experiment(TopDownPlanner(resolution=40), exp, Path(args.out) / f"v{i}",
                              seed=VALIDATION_SEED, rounds=args.rounds, workers=1,
                              objects_root=args.objects_root, progress=False)
        m = summarize(logs)
        rows.append({"camera": name, "rounds": m.rounds, "SR": m.sr_interval.format(),
                     "DR": m.dr_interval.format()})
        print(rows[-1], flush=True)
    notes = ("Top-down heuristic, `pile-pile-val` under `--protocol giga` (5 objects of "
             f"vgn-pile-train, validation seed {VALIDATION_SEED}), the same scenes in every "
             "row; 95 % bootstrap over rounds. Reproduce: `.venv/bin/python "
             f"benchmarks/giga_camera_distance.py --rounds {args.rounds}`.")
    write_table(args.name, "GIGA's side view at GIGA's distance and at twice our workspace",
                rows, notes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
