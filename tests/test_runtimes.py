"""The networks' runtimes: OpenVINO computes PyTorch's volumes, its streams keep the bits of
one request, and a runtime that cannot run is refused by name."""

import pickle
import sys

import numpy as np
import pytest
import torch

from miscgrasp_drake.errors import InputValueError, MissingDependencyError
from miscgrasp_drake.learning.inference import predict_volumes, torch_threads
from miscgrasp_drake.learning.networks import build_network
from miscgrasp_drake.learning.runtimes import RUNTIMES, check_runtime
from miscgrasp_drake.planning import NetworkPlanner, observation_from_tsdf

torch.set_num_threads(1)

N = 16


def _grid(seed: int = 0) -> np.ndarray:
    """A TSDF-like grid: a slab of free space above a rough surface (values in [0, 1])."""
    rng = np.random.default_rng(seed)
    z = np.arange(N)[None, None, :]
    height = 5 + rng.integers(0, 4, (N, N, 1))
    return np.clip(0.5 + (z - height) / 8.0, 0.0, 1.0).astype(np.float32)


def _vgn_with_widths(seed: int):
    """A fresh VGN whose widths sit at 2 voxels (5 cm at 16³ over 0.4 m), inside the
    gripper's range, so that its random qualities become grasps."""
    torch.manual_seed(seed)
    net = build_network("vgn", resolution=N)
    with torch.no_grad():
        net.width.weight.zero_()
        net.width.bias.fill_(2.0)
    return net


def test_runtime_names_are_checked():
    assert RUNTIMES[0] == "torch"
    check_runtime("torch")
    with pytest.raises(InputValueError, match="grasping.runtime must be one of torch"):
        check_runtime("onnx", "grasping.runtime")
    net = build_network("vgn", resolution=N)
    with pytest.raises(InputValueError, match="runtime must be one of"):
        NetworkPlanner.from_network(net, runtime="tensorrt")


def test_missing_openvino_is_a_one_line_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "openvino", None)  # import openvino → ImportError
    with pytest.raises(MissingDependencyError, match=r"pip install 'miscgrasp_drake\[openvino\]'"):
        check_runtime("openvino")


ov = pytest.importorskip("openvino")
from miscgrasp_drake.learning.runtimes import OpenVINONetwork  # noqa: E402


@pytest.mark.parametrize("name", ["vgn", "giga", "miscgrasp-skip", "miscgrasp-paper-cells",
                                  "miscgrasp"])
def test_openvino_computes_the_volumes_of_pytorch(name):
    torch.manual_seed(0)
    net = build_network(name, resolution=N).eval()
    x = torch.from_numpy(2 * _grid() - 1)[None, None]
    with torch.no_grad():
        expected = net(x)
    got = OpenVINONetwork(net)(x)
    for key in ("quality", "rotation", "width"):
        assert got[key].shape == expected[key].shape
        assert torch.allclose(got[key], expected[key], atol=1e-4, rtol=1e-4), key
    assert net.training is False


def test_openvino_streams_give_the_bits_of_one_request():
    """Four turns two at once on two one-thread streams: the bits of one stream in turn (the
    runtime keeps the property the diagram's ``turn_threads`` relies on)."""
    torch.manual_seed(1)
    net = build_network("miscgrasp-paper-cells", resolution=N)
    grid = _grid(1)
    with torch_threads(1):
        alone = predict_volumes(net, grid, turns=4, forward=OpenVINONetwork(net))
        together = predict_volumes(net, grid, turns=4, turn_threads=2,
                                   forward=OpenVINONetwork(net, streams=2))
    assert all(np.array_equal(a, b) for a, b in zip(alone, together, strict=True))
    # Unpinned: two processes with a stream each must not share one core.
    assert OpenVINONetwork(net)._compiled.get_property("ENABLE_CPU_PINNING") is False
    with pytest.raises(ValueError, match="one \\(1, 1, 16, 16, 16\\) volume"):
        OpenVINONetwork(net)(torch.zeros(2, 1, N, N, N))


def _cpu_has_bf16() -> bool:
    return "BF16" in ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


def test_openvino_bf16_runs_bfloat16_where_the_cpu_has_it():
    """``openvino-bf16``: bfloat16 on a CPU that computes it natively, f32 elsewhere (the
    compiled model says which); qualities near float32's either way. ``f32`` asked for is
    f32 on every CPU (OpenVINO's own default would pick bf16)."""
    torch.manual_seed(2)
    net = build_network("miscgrasp-paper-cells", resolution=N).eval()
    x = torch.from_numpy(2 * _grid(2) - 1)[None, None]
    with torch.no_grad():
        expected = torch.sigmoid(net(x)["quality"])
    half = OpenVINONetwork(net, precision="bf16")
    assert half.precision == ("bf16" if _cpu_has_bf16() else "f32")
    assert OpenVINONetwork(net).precision == "f32"
    got = torch.sigmoid(half(x)["quality"])
    assert float((got - expected).abs().max()) < 0.05
    with pytest.raises(ValueError, match="precision must be f32 or bf16"):
        OpenVINONetwork(net, precision="f16")


def test_planner_on_openvino_bf16_compiles_in_bfloat16():
    from miscgrasp_drake.geometry import Workspace

    net = _vgn_with_widths(5)
    obs = observation_from_tsdf(_grid(5), Workspace(size=0.4, resolution=N))
    planner = NetworkPlanner.from_network(net, threshold=0.0, runtime="openvino-bf16")
    _, q_half = planner.detect(obs)
    _, q_torch = NetworkPlanner.from_network(net, threshold=0.0).detect(obs)
    assert planner.precision == ("bf16" if _cpu_has_bf16() else "f32")
    assert NetworkPlanner.from_network(net, runtime="openvino").precision == "f32"
    assert np.abs(q_half - q_torch).max() < 0.05


def test_planner_on_openvino_detects_pytorchs_grasps():
    """The planner's runtime: the same quality volume up to float rounding and the same
    grasps; recorded for the run's resume check; a pickled planner compiles again."""
    from miscgrasp_drake.geometry import Workspace

    net = _vgn_with_widths(3)
    obs = observation_from_tsdf(_grid(3), Workspace(size=0.4, resolution=N))
    on_torch = NetworkPlanner.from_network(net, threshold=0.0, turn_threads=2)
    on_ov = NetworkPlanner.from_network(net, threshold=0.0, turn_threads=2, runtime="openvino")
    assert on_ov.config.runtime == "openvino" and on_torch.config.runtime == "torch"
    (g_torch, q_torch), (g_ov, q_ov) = on_torch.detect(obs), on_ov.detect(obs)
    assert g_ov
    assert np.allclose(q_torch, q_ov, atol=1e-5)
    assert [tuple(g.position) for g in g_torch] == [tuple(g.position) for g in g_ov]
    copy = pickle.loads(pickle.dumps(on_ov))
    assert copy._compiled is None
    assert np.array_equal(copy.detect(obs)[1], q_ov)
    with pytest.raises(InputValueError, match="runs on the CPU"):
        NetworkPlanner.from_network(net, runtime="openvino", device="cuda")


def test_a_run_recorded_before_runtimes_ran_pytorch():
    from miscgrasp_drake.evaluation.clutter_removal import _upgrade_planner_config

    old = {"checkpoint": "x", "threshold": 0.5, "truncation_voxels": 4.0, "detection": {}}
    assert _upgrade_planner_config(old)["runtime"] == "torch"
    assert _upgrade_planner_config({**old, "runtime": "openvino"})["runtime"] == "openvino"


def test_grasp_inference_system_runs_on_openvino():
    """The diagram's ``GraspInference`` with ``runtime="openvino"`` (the scenario's
    ``grasping.runtime``): the grasps of PyTorch on the same TSDF."""
    from miscgrasp_drake.geometry import Workspace
    from miscgrasp_drake.systems.grasp_inference import GraspInference

    net = _vgn_with_widths(4)
    ws = Workspace(size=0.4, resolution=N)
    grids = {rt: GraspInference(net, workspace=ws, threshold=0.0, runtime=rt).detect(_grid(4))
             for rt in RUNTIMES}
    assert grids["openvino"].grasps
    assert ([tuple(g.position) for g in grids["torch"].grasps]
            == [tuple(g.position) for g in grids["openvino"].grasps])


def test_validation_scores_read_another_runtimes_volumes(tmp_path):
    """Held-out scores on OpenVINO (``benchmarks/heldout_validation.py --runtimes``): the
    dense volume read at the labelled voxels, as ``forward_at`` reads PyTorch's."""
    from miscgrasp_drake.learning.calibration import validation_scores
    from miscgrasp_drake.learning.dataset import GraspDataset
    from miscgrasp_drake.learning.synthetic import write_box_dataset

    data = GraspDataset([write_box_dataset(tmp_path, n_scenes=2, resolution=N)], split="all")
    torch.manual_seed(3)
    net = build_network("vgn", resolution=N).eval()
    q_torch, y_torch = validation_scores(net, data)
    q_ov, y_ov = validation_scores(net, data, forward=OpenVINONetwork(net))
    assert len(q_torch) == len(y_torch) > 0
    assert np.array_equal(y_torch, y_ov)
    assert np.allclose(q_torch, q_ov, atol=1e-5)
