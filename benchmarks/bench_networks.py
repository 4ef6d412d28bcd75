"""Network benchmark: parameters, forward latency and training-step time, CPU or CUDA.

MISCGrasp, VGN and GIGA side by side at 40³ and 80³, with ratios against VGN. The forward
pass is one scene (batch 1, no grad, eval mode, the dense per-voxel volumes, as at inference);
the training step is the paper's batch of 4 scenes × (8 positive + 16 negative) grasps:
predictions at the grasps, grasp losses, MISCGrasp's contrastive loss and memory-bank update,
GIGA's occupancy loss at 2,048 points per scene, backward and an Adam step. Prints a table and
writes ``benchmarks/results/networks.{md,csv}``.

    .venv/bin/python benchmarks/bench_networks.py [--threads 2] [--device cpu]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import busy_cores, busy_cores_note  # noqa: E402
from _results import write_table  # noqa: E402
from _timing import median_seconds, trainer_step  # noqa: E402

from miscgrasp_drake.learning.networks import build_network  # noqa: E402

MODELS = ("miscgrasp", "vgn", "giga")


def _batch(n, device, g):
    B, M, P = 4, 24, 2048
    labels = torch.cat([torch.ones(B, 8), torch.zeros(B, 16)], dim=1)
    return {
        "tsdf": torch.rand(B, 1, n, n, n, generator=g),
        "points": torch.rand(B, M, 3, generator=g) * (n - 1),
        "rotations": torch.nn.functional.normalize(torch.randn(B, M, 4, generator=g), dim=-1),
        "widths": torch.rand(B, M, generator=g) * 10,
        "labels": labels, "valid": torch.ones(B, M),
        "occupancy_points": torch.rand(B, P, 3, generator=g) * (n - 1),
        "occupancy": (torch.rand(B, P, generator=g) > 0.8).float(),
    }


def bench(model: str, n: int, device: torch.device, repeats: int) -> dict:
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    net = build_network(model, resolution=n).to(device)
    params = sum(p.numel() for p in net.parameters())
    x = torch.rand(1, 1, n, n, n, generator=g).to(device)
    net.eval()

    def forward():
        with torch.no_grad():
            net(x)

    t_fwd = median_seconds(forward, repeats, device)
    net.train()
    step = trainer_step(net)
    batch = {k: v.to(device) for k, v in _batch(n, device, g).items()}
    if model != "giga":
        batch.pop("occupancy_points")
    t_step = median_seconds(lambda: step(batch), max(1, repeats // 2), device)
    return {"model": model, "resolution": n, "params": params, "forward_ms": 1e3 * t_fwd,
            "train_step_ms": 1e3 * t_step}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats-40", type=int, default=5)
    ap.add_argument("--repeats-80", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    busy = busy_cores()
    rows = []
    for n, reps in ((40, args.repeats_40), (80, args.repeats_80)):
        results = {m: bench(m, n, device, reps) for m in MODELS}
        ref = results["vgn"]
        for m in MODELS:
            r = results[m]
            r["params_vs_vgn"] = r["params"] / ref["params"]
            r["forward_vs_vgn"] = r["forward_ms"] / ref["forward_ms"]
            r["train_step_vs_vgn"] = r["train_step_ms"] / ref["train_step_ms"]
            rows.append(r)
            print(f"{m:10s} {n}³ fwd {r['forward_ms']:9.1f} ms  step {r['train_step_ms']:9.1f} ms",
                  flush=True)
    where = (torch.cuda.get_device_name(device) if device.type == "cuda"
             else f"CPU, {args.threads} torch threads, {os.cpu_count()} cores")
    notes = (f"Device: {where}; torch {torch.__version__}; {busy_cores_note(busy)}. "
             f"Forward: batch 1, "
             f"no grad, dense volumes (GIGA queries all N³ voxel centres); median of "
             f"{args.repeats_40} (40³) / {args.repeats_80} (80³) runs after a warm-up. Training "
             f"step: 4 scenes × 24 grasps, forward at the grasps + losses (+ contrastive for "
             f"MISCGrasp, + occupancy at 2,048 points/scene for GIGA) + backward + Adam; median "
             f"of {max(1, args.repeats_40 // 2)} / {max(1, args.repeats_80 // 2)} runs.")
    write_table("networks", "Grasp networks: size and speed", rows, notes)


if __name__ == "__main__":
    main()
