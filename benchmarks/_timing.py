"""What the network benchmarks time: a median over repeated calls and the trainer's step."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import torch

from miscgrasp_drake.learning.contrastive import ContrastiveModule
from miscgrasp_drake.learning.train import TrainModule


def median_seconds(fn: Callable[[], object], repeats: int,
                   device: torch.device | None = None) -> float:
    """Median seconds of ``repeats`` calls of ``fn`` after one warm-up call; on CUDA each
    call is timed between device synchronisations."""

    def sync():
        if device is not None and device.type == "cuda":
            torch.cuda.synchronize(device)

    fn()
    times = []
    for _ in range(repeats):
        sync()
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def trainer_step(net: torch.nn.Module, *, seed: int = 0, other_scenes_only: bool = False,
                 channels_last: bool = False, cpu_bf16: bool = False
                 ) -> Callable[[dict[str, torch.Tensor]], None]:
    """One training step of ``net`` as the trainer takes it: ``TrainModule`` forward (grasp
    losses, the contrastive loss where the config has one, weight 0.5), backward, an Adam
    step (lr 1e-4) and the memory-bank update. The module lives on ``net``'s device.
    ``cpu_bf16``: the forward under bfloat16 autocast on the CPU (``TrainConfig.cpu_bf16``)."""
    device = next(net.parameters()).device
    contrast = (ContrastiveModule(net.config, net.feature_channels, seed,
                                  other_scenes_only=other_scenes_only)
                if net.config.contrast != "none" else None)
    module = TrainModule(net, contrast, 0.5, channels_last=channels_last).to(device)
    if channels_last:
        module = module.to(memory_format=torch.channels_last_3d)
    opt = torch.optim.Adam(module.parameters(), lr=1e-4)

    def step(batch: dict[str, torch.Tensor]) -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cpu_bf16):
            losses, z_pos = module(batch)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        opt.step()
        if contrast is not None and z_pos is not None:
            contrast.update(z_pos.float(), contrast.last_scene)

    return step
