"""Records a release's threshold for detection with the checks, chosen on simulated rounds.

    .venv/bin/python models/tools/record_checked_threshold.py \
        models/checkpoints/miscgrasp_skip_40.safetensors out/tune/*/miscgrasp-skip+checked-low

The runs are ``miscgrasp evaluate --detection checked --threshold 0.05 --max-grasps 1`` runs
of that checkpoint on tuning scenes of the *training* objects (never a benchmark's sets, so
that the benchmark stays a measurement of objects the choice has not seen). The rule is
``evaluation.threshold_sweep.choose_threshold``: detect down to where an executed grasp
becomes more likely to fail than to succeed (success fitted non-decreasing in quality).
The header gains ``checked_detection_calibration`` (threshold, rule, the runs and their
grasps); ``evaluate``, ``GraspInference`` and the scenario use it for checked detection
unless told otherwise. The weights and the label-calibrated ``detection_calibration`` (for
VGN's detection) are untouched.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from miscgrasp_drake.errors import UserError
from miscgrasp_drake.evaluation.clutter_removal import load_rounds
from miscgrasp_drake.evaluation.threshold_sweep import (
    attempt_outcomes,
    choose_from_runs,
    run_threshold,
)
from miscgrasp_drake.learning.checkpoint import CALIBRATION_KEYS, write_header_entry


def _run_summary(run_dir: Path, checkpoint: Path) -> dict:
    meta = json.loads((run_dir / "run.json").read_text())
    cfg = meta.get("planner_config") or {}
    used = cfg.get("checkpoint")
    if used is None or Path(used).name != checkpoint.name:
        raise UserError(f"{run_dir} ran {used!r}, not {checkpoint.name}")
    if not (cfg.get("detection") or {}).get("refine_yaw"):
        raise UserError(f"{run_dir} did not run the checked detection (--detection checked)")
    e = meta["experiment"]
    return {"run": run_dir.name, "experiment": e["name"], "objects": e["objects"],
            "scene": e["scene_type"], "seed": meta["seed"],
            "rounds": len(load_rounds(run_dir)), "threshold_run": run_threshold(run_dir)}


def main(checkpoint: str, runs: list[str]) -> dict:
    ckpt = Path(checkpoint)
    dirs = [Path(r) for r in runs]
    summaries = [_run_summary(d, ckpt) for d in dirs]
    q, y = attempt_outcomes(dirs)
    choice = choose_from_runs(dirs)
    value = {"threshold": choice["threshold"], "method": choice["rule"],
             "grasps": int(len(q)), "successes": int(y.sum()), "bins": choice["bins"],
             "tuning_runs": summaries}
    write_header_entry(ckpt, CALIBRATION_KEYS[True], value)
    print(f"{ckpt}: checked-detection threshold {choice['threshold']:.2f} from {len(q)} "
          f"grasps of {sum(s['rounds'] for s in summaries)} tuning rounds")
    for b in choice["bins"]:
        print(f"  quality [{b['from']:.1f}, {b['to']:.1f}): {b['grasps']} grasps, "
              f"{b['success %']:.0f} % succeeded")
    return value


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="released .safetensors file")
    ap.add_argument("runs", nargs="+", help="tuning run folders of that checkpoint")
    args = ap.parse_args()
    try:
        main(args.checkpoint, args.runs)
    except UserError as e:
        raise SystemExit(f"record_checked_threshold: {e}") from None
