"""Where a network's detection pass runs: PyTorch itself, or the network compiled by OpenVINO.

Detection evaluates one dense volume at a time with no gradients, a workload that an
inference compiler serves better than PyTorch's eager kernels, one op at a time: OpenVINO
compiles the whole graph for the CPU. On a 2-core machine it detects the same grasps
1.1–1.4× faster (``benchmarks/results/detection_time.md``, AVX-512; four turns two at once:
VGN 0.20 s against 0.23, the skip ablation 0.28 against 0.35, the paper's network 0.67
against 0.76; on an AVX2 machine 0.37 / 0.52, 0.51 / 0.62, 1.12 / 1.35). The compiled network is exported from the PyTorch one in memory at first use
(``torch.export``, a few seconds), so it always runs the weights and code that PyTorch
would; its outputs agree with PyTorch's to float32 rounding (≈ 1e-5 in the quality logits),
not to the bit.

Like PyTorch, OpenVINO's float sums depend on the threads of one inference, not on how many
run at once: ``threads`` threads per request and ``streams`` requests side by side give the
bits of one request alone (``tests/test_runtimes.py``). Rounds therefore do not depend on
``streams`` (the planner's ``turn_threads``), as with PyTorch.

``openvino-bf16`` compiles the same network to compute in bfloat16 where the CPU does so
natively (AVX512_BF16 or AMX; OpenVINO keeps float32 elsewhere, and
``OpenVINONetwork.precision`` says which it got). Its grasp qualities move by up to ≈ 0.02
(sigmoid) from float32's, and on such a CPU it detects 1.4–1.8× faster than ``openvino``
(four turns two at once: VGN 0.14 s, the skip ablation 0.19, the paper's network 0.37).
The ranking holds (held-out AP 0.856 / 0.853 / 0.832 in both precisions,
``benchmarks/results/heldout_runtimes.md``); where qualities crowd, the best grasp changes
(the paper's network: PyTorch's best grasp in 17 of 24 detections, the others in 24 of 24).
It is a choice, not the default: rounds run on it are not the bits of rounds run on
``torch`` or ``openvino``.

OpenVINO is an optional dependency (``pip install 'miscgrasp_drake[openvino]'``).
"""

from __future__ import annotations

import queue
from typing import TYPE_CHECKING

import numpy as np

from miscgrasp_drake.errors import InputValueError, MissingDependencyError

# PyTorch is imported where a network is compiled, so that the scenario's check of its
# runtime name stays light.
if TYPE_CHECKING:
    import torch

#: The runtimes ``NetworkPlanner.runtime``, the scenario's ``grasping.runtime`` and
#: ``miscgrasp evaluate --runtime`` accept; ``torch`` is the default everywhere.
RUNTIMES = ("torch", "openvino", "openvino-bf16")

#: The inference precision each OpenVINO runtime asks for.
OPENVINO_PRECISIONS = {"openvino": "f32", "openvino-bf16": "bf16"}

_OUTPUTS = ("quality", "rotation", "width")


def check_runtime(name: str, field: str = "runtime") -> None:
    """Refuses an unknown runtime, or an OpenVINO one where the package is not installed."""
    if name not in RUNTIMES:
        raise InputValueError(f"{field} must be one of {', '.join(RUNTIMES)}, got {name!r}",
                              field=field)
    if name in OPENVINO_PRECISIONS:
        _openvino()


def _openvino():
    try:
        import openvino
    except ImportError as e:
        raise MissingDependencyError(
            "the OpenVINO runtimes need the openvino package: "
            "pip install 'miscgrasp_drake[openvino]'") from e
    return openvino


def _volume_outputs(net):
    """A grasp network's dense forward as the tuple of the three volumes (the export takes
    tensors out, not the dict with the FPN features)."""
    import torch

    class VolumeOutputs(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.net = net

        def forward(self, x):
            out = self.net(x)
            return tuple(out[name] for name in _OUTPUTS)

    return VolumeOutputs()


class OpenVINONetwork:
    """A grasp network compiled by OpenVINO for the CPU: called like the network's forward on
    one (1, 1, N, N, N) volume, it returns the ``quality`` logits, ``rotation`` and ``width``
    volumes as tensors. Safe to call from ``streams`` threads at once (one infer request
    each; a further caller waits for a free one).

    Args:
        net: the network (eval mode is set for the export; its weights are copied into the
            compiled model, so later changes to them are not seen).
        threads: threads of one inference (the bits of its float sums depend on it).
        streams: inferences that run side by side, ``threads`` each.
        precision: ``f32`` (the network's own), or ``bf16`` where the CPU computes it
            natively (else OpenVINO keeps f32); ``precision`` after construction is the one
            the compiled model runs.
    """

    def __init__(self, net: torch.nn.Module, *, threads: int = 1, streams: int = 1,
                 precision: str = "f32"):
        import torch

        if threads < 1 or streams < 1:
            raise ValueError(f"threads and streams must be ≥ 1, got {threads}, {streams}")
        if precision not in ("f32", "bf16"):
            raise ValueError(f"precision must be f32 or bf16, got {precision!r}")
        ov = _openvino()
        n = int(net.config.resolution)
        example = torch.zeros(1, 1, n, n, n)
        was_training = net.training
        net.eval()
        try:
            # The export fixes the Python branches on shapes and modes: one resolution, eval
            # mode, as detection runs it.
            with torch.no_grad():
                exported = torch.export.export(_volume_outputs(net), (example,))
            model = ov.convert_model(exported)
        finally:
            net.train(was_training)
        self.threads, self.streams, self.resolution = threads, streams, n
        # The hint is always given: left out, OpenVINO picks bf16 on CPUs that have it, which
        # would change the grasps of a run asked for in f32. No pinning: OpenVINO
        # pins its threads to cores by default, and two processes that each pin one thread
        # (two benchmark workers; the diagram beside a real-time driver thread) share one
        # core — measured here, VGN at 40³ 0.28 s an inference pinned against 0.15 unpinned.
        self._compiled = ov.Core().compile_model(model, "CPU", {
            "NUM_STREAMS": streams, "INFERENCE_NUM_THREADS": threads * streams,
            "INFERENCE_PRECISION_HINT": precision, "ENABLE_CPU_PINNING": False})
        # What the compiled model runs: bf16 falls back to f32 on a CPU without it.
        self.precision = self._compiled.get_property("INFERENCE_PRECISION_HINT").get_type_name()
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        for _ in range(streams):
            self._requests.put(self._compiled.create_infer_request())

    def __call__(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        import torch

        if tuple(x.shape) != (1, 1, *(self.resolution,) * 3):
            raise ValueError(f"OpenVINONetwork runs one (1, 1, {self.resolution}, "
                             f"{self.resolution}, {self.resolution}) volume, got "
                             f"{tuple(x.shape)}")
        request = self._requests.get()
        try:
            result = request.infer({0: np.ascontiguousarray(x.detach().cpu().numpy(),
                                                            dtype=np.float32)})
            # The request reuses its output buffers on the next call: copy out.
            return {name: torch.from_numpy(np.array(result[self._compiled.output(i)]))
                    for i, name in enumerate(_OUTPUTS)}
        finally:
            self._requests.put(request)
