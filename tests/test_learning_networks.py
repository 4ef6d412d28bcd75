"""Shapes and structure of every registered network and ablation."""

import pytest
import torch

from miscgrasp_drake.learning.base import gather_at_voxels, sample_trilinear
from miscgrasp_drake.learning.config import NetConfig
from miscgrasp_drake.learning.networks import available_networks, build_network, net_config
from miscgrasp_drake.learning.transformers import EmpowerTransformer
from miscgrasp_drake.machine import cpu_has_native_bf16

torch.set_num_threads(1)  # the CI machine has 2 shared cores; 1 thread avoids contention

PAPER_ROWS = [
    "miscgrasp", "miscgrasp-no-contrast", "miscgrasp-contrast-top-only", "miscgrasp-infonce",
    "miscgrasp-intra-scene", "miscgrasp-skip", "miscgrasp-no-et", "miscgrasp-no-it",
    "miscgrasp-no-it-et", "miscgrasp-unshared-qk", "vgn", "giga",
]


def test_registry_has_every_table_row():
    assert set(PAPER_ROWS) <= set(available_networks())
    with pytest.raises(KeyError):
        net_config("no-such-net")


def _check_outputs(out, n):
    assert out["quality"].shape == (1, 1, n, n, n)
    assert out["rotation"].shape == (1, 4, n, n, n)
    assert out["width"].shape == (1, 1, n, n, n)
    norms = out["rotation"].norm(dim=1)
    assert torch.allclose(norms, torch.ones_like(norms), atol=1e-4)
    assert all(torch.isfinite(v).all() for k, v in out.items() if k != "features")


# The contrastive ablations share miscgrasp's network exactly (they differ in the training
# loss), so at 80³ (slow on the CPU) only the architecturally distinct entries are run.
CONTRAST_ONLY = {"miscgrasp-contrast-top-only", "miscgrasp-infonce", "miscgrasp-intra-scene",
                 "miscgrasp-no-contrast"}
SHAPE_CASES = [(name, 40) for name in PAPER_ROWS] + [
    (name, 80) for name in PAPER_ROWS if name not in CONTRAST_ONLY]


def test_contrast_ablations_share_the_network():
    contrast_fields = ("name", "contrast", "contrast_levels", "embed_dim", "bank_size",
                       "infonce_temperature")

    def arch(name):
        d = net_config(name).to_dict()
        return {k: v for k, v in d.items() if k not in contrast_fields}

    assert all(arch(name) == arch("miscgrasp") for name in CONTRAST_ONLY)


def test_skip_contrast_variants_train_the_released_skip_network():
    """The contrast ablation on the released architecture: the same network as
    ``miscgrasp-skip`` (weights interchangeable), only the training loss differs."""
    def arch(name):
        d = net_config(name).to_dict()
        return {k: v for k, v in d.items() if k not in ("name", "contrast", "contrast_levels",
                                                         "embed_dim", "bank_size",
                                                         "infonce_temperature")}

    assert net_config("miscgrasp-skip-contrast").contrast == "nn"
    assert net_config("miscgrasp-skip-infonce").contrast == "infonce"
    for name in ("miscgrasp-skip-contrast", "miscgrasp-skip-infonce"):
        assert arch(name) == arch("miscgrasp-skip")
        state = build_network(name, resolution=16).state_dict()
        build_network("miscgrasp-skip", resolution=16).load_state_dict(state)


@pytest.mark.parametrize(("name", "n"), SHAPE_CASES)
def test_output_shapes(name, n):
    torch.manual_seed(0)
    net = build_network(name, resolution=n).eval()
    with torch.no_grad():
        out = net(torch.rand(1, 1, n, n, n) * 2 - 1)
    _check_outputs(out, n)
    feats = out["features"]
    assert [f.shape[1] for f in feats] == net.feature_channels
    if net.config.architecture == "miscgrasp":
        assert [f.shape[-1] for f in feats] == [n // 2, n // 4, n // 8]
        assert sum(net.feature_channels) == 224


def test_vgn_parameter_count_matches_reference():
    net = build_network("vgn", resolution=40)
    assert sum(p.numel() for p in net.parameters()) == 313_238  # FACTS: ~313k


def test_ablations_change_the_architecture():
    def n_params(name):
        return sum(p.numel() for p in build_network(name, resolution=40).parameters())

    full = n_params("miscgrasp-no-contrast")
    assert n_params("miscgrasp-no-et") < full
    assert n_params("miscgrasp-no-it") < full
    assert n_params("miscgrasp-no-it-et") < n_params("miscgrasp-no-it")
    assert n_params("miscgrasp-unshared-qk") == full + 128 * 128 + 128
    net = build_network("miscgrasp-skip", resolution=40)
    assert net.et is None and net.it3 is None and hasattr(net, "skip3")


def test_mos_coefficients_sum_to_one_and_attention_runs():
    torch.manual_seed(0)
    et = EmpowerTransformer(128, mixtures=2)
    x = torch.randn(3, 128, 4, 4, 4)
    pi = et.mixture_coefficients(et.query(x).flatten(2))
    assert pi.shape == (3, 2)
    assert torch.allclose(pi.sum(-1), torch.ones(3))
    assert (pi > 0).all()
    assert et.eval()(x).shape == x.shape


def test_et_shares_query_and_key_parameters():
    shared = EmpowerTransformer(64, shared_qk=True)
    assert shared.key_proj is shared.query
    assert not any("key" in n for n, _ in shared.named_parameters())
    unshared = EmpowerTransformer(64, shared_qk=False)
    assert unshared.key_proj is not unshared.query
    assert unshared.key_proj.weight.data_ptr() != unshared.query.weight.data_ptr()
    net = build_network("miscgrasp", resolution=40)
    assert net.et.shared_qk and not build_network("miscgrasp-unshared-qk").et.shared_qk


@pytest.mark.parametrize("name", ["miscgrasp", "vgn", "giga"])
def test_forward_at_matches_dense_volume_at_voxel_centres(name):
    torch.manual_seed(0)
    net = build_network(name, resolution=16).eval()
    x = torch.rand(2, 1, 16, 16, 16)
    pts = torch.randint(0, 16, (2, 5, 3)).float()
    with torch.no_grad():
        dense = net(x)
        at = net.forward_at(x, pts)
    for key, dim in (("quality", 1), ("width", 1), ("rotation", 4)):
        ref = gather_at_voxels(dense[key], pts)
        ref = ref[..., 0] if dim == 1 else ref
        assert torch.allclose(at[key], ref, atol=1e-5), key


@pytest.mark.parametrize("name", ["miscgrasp", "vgn"])
def test_sparse_heads_match_the_dense_pass_at_borders_and_outside(name):
    torch.manual_seed(1)
    net = build_network(name, resolution=16).eval()
    x = torch.rand(2, 1, 16, 16, 16)
    pts = torch.tensor([[[0.0, 0.0, 0.0], [15.0, 15.0, 15.0], [-3.0, 7.2, 20.0]],
                        [[0.4, 15.4, 8.6], [7.0, 0.0, 15.0], [30.0, -1.0, 2.0]]])
    with torch.no_grad():
        sparse = net.forward_at(x, pts)
        net.sparse_heads = False
        dense = net.forward_at(x, pts)
    for key in ("quality", "width", "rotation"):
        assert torch.allclose(sparse[key], dense[key], atol=1e-5), key


def test_giga_occupancy_head():
    net = build_network("giga", resolution=16)
    out = net.forward_at(torch.rand(2, 1, 16, 16, 16), torch.rand(2, 4, 3) * 15,
                         torch.rand(2, 7, 3) * 15)
    assert out["occupancy"].shape == (2, 7)


def test_trilinear_sampling_reads_every_level_at_the_same_physical_point():
    n = 16
    r = torch.arange(n).float()
    xs = r.view(1, 1, n, 1, 1).expand(1, 1, n, n, n)  # value = voxel x index at level 0
    zs = r.view(1, 1, 1, 1, n).expand(1, 1, n, n, n)
    vol = torch.cat([xs, zs], dim=1)
    pts = torch.tensor([[[3.0, 5.0, 9.0], [0.0, 15.0, 7.5]]])
    out = sample_trilinear(vol, pts, n)
    assert torch.allclose(out[0, :, 0], pts[0, :, 0]) and torch.allclose(out[0, :, 1], pts[0, :, 2])
    coarse = torch.nn.functional.avg_pool3d(vol, 2)  # level of half resolution
    # Coarse voxel centres sit at full-res coordinates 2i + 0.5; the value there is exact.
    out_c = sample_trilinear(coarse, torch.tensor([[[6.5, 2.5, 10.5]]]), n)
    assert torch.allclose(out_c[0, 0], torch.tensor([6.5, 10.5]))


def test_config_validation_and_round_trip():
    with pytest.raises(ValueError):
        NetConfig(resolution=42)
    cfg = net_config("miscgrasp-skip", resolution=80)
    assert NetConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError):
        NetConfig.from_dict({**cfg.to_dict(), "bogus": 1})


def test_test_time_turns_map_turned_scenes_to_turned_grasps():
    """With all four turns the prediction is exactly equivariant, for any weights: a scene
    turned by 90° gets the turned quality map and orientations turned by R_z(90°)."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from miscgrasp_drake.learning.inference import predict_volumes

    torch.manual_seed(0)
    net = build_network("vgn", resolution=16)
    rng = np.random.default_rng(0)
    grid = rng.uniform(0.0, 1.0, (16, 16, 16)).astype(np.float32)
    q, r, w = predict_volumes(net, grid, turns=4)
    q1, r1, w1 = predict_volumes(net, np.rot90(grid, 1, axes=(0, 1)).copy(), turns=4)
    np.testing.assert_allclose(q1, np.rot90(q, 1), atol=1e-6)
    # Width and orientation come from each voxel's best turn: equal up to near-ties.
    assert np.mean(np.abs(w1 - np.rot90(w, 1)) > 1e-6) < 0.01
    expected = (Rotation.from_euler("z", np.pi / 2)
                * Rotation.from_quat(np.rot90(r, 1).reshape(-1, 4)))
    angle = (Rotation.from_quat(r1.reshape(-1, 4)) * expected.inv()).magnitude()
    assert np.mean(angle > 1e-3) < 0.01
    # One turn is the network's own output.
    q0, _, _ = predict_volumes(net, grid, turns=1)
    assert not np.allclose(q0, q) and q0.shape == q.shape
    with pytest.raises(ValueError, match="turns"):
        predict_volumes(net, grid, turns=3)


def test_turned_orientations_are_those_of_turning_every_volume():
    """``predict_volumes`` turns back only the orientation each voxel keeps (its best turn's):
    the same bits as turning every turn's whole volume back and then choosing."""
    import numpy as np
    from scipy.spatial.transform import Rotation

    from miscgrasp_drake.learning.inference import predict_volumes, to_network_input

    torch.manual_seed(1)
    net = build_network("vgn", resolution=16).eval()
    grid = np.random.default_rng(1).uniform(-1.0, 1.0, (16, 16, 16)).astype(np.float32)
    x = to_network_input(torch.from_numpy(grid)[None, None], net.config.input_convention)
    for turns in (2, 4):
        qualities, rotations = [], []
        for k in range(0, 4, 4 // turns):
            with torch.no_grad():
                out = net(torch.rot90(x, k, dims=(2, 3)))
            qualities.append(np.rot90(torch.sigmoid(out["quality"][0, 0]).numpy(), -k))
            r = np.rot90(out["rotation"][0].permute(1, 2, 3, 0).numpy(), -k)
            if k:
                r = (Rotation.from_euler("z", -k * np.pi / 2)
                     * Rotation.from_quat(r.reshape(-1, 4))).as_quat().reshape(r.shape)
            rotations.append(r)
        best = np.argmax(np.stack(qualities), axis=0)
        expected = np.take_along_axis(np.stack(rotations), best[None, ..., None], axis=0)[0]
        _, rotation, _ = predict_volumes(net, grid, turns=turns)
        assert len(np.unique(best)) == turns  # every turn wins somewhere
        assert rotation.dtype == expected.dtype and np.array_equal(rotation, expected)


def test_turns_side_by_side_give_the_bits_of_one_thread():
    """``turn_threads`` runs the turns on their own threads: the same bits as one after the
    other on the caller's thread (the diagram's detection relies on it), for the MISCGrasp
    trunk with its oneDNN convolutions too; a count below one is refused."""
    import numpy as np

    from miscgrasp_drake.learning.inference import predict_volumes, torch_threads

    torch.manual_seed(2)
    net = build_network("miscgrasp-paper-cells", resolution=16)
    grid = np.random.default_rng(2).uniform(0.0, 1.0, (16, 16, 16)).astype(np.float32)
    with torch_threads(1):
        alone = predict_volumes(net, grid, turns=4)
        for turn_threads in (2, 4):
            together = predict_volumes(net, grid, turns=4, turn_threads=turn_threads)
            assert all(np.array_equal(a, b) for a, b in zip(alone, together, strict=True))
    assert net.training  # the mode is restored
    with pytest.raises(ValueError, match="turn_threads"):
        predict_volumes(net, grid, turns=2, turn_threads=0)


def test_stacked_head_convs_give_the_bits_of_three(monkeypatch):
    """Detection runs the heads' first convs as one stacked conv (``GraspHeads
    .stack_first_convs``): every output has the bits of the three separate convs."""
    from miscgrasp_drake.learning.base import GraspHeads

    torch.manual_seed(3)
    for name in ("miscgrasp-skip", "miscgrasp-paper-cells"):
        net = build_network(name, resolution=16).eval()
        x = torch.randn(1, 1, 16, 16, 16)
        with torch.no_grad():
            stacked = net(x)
            monkeypatch.setattr(GraspHeads, "stack_first_convs", False)
            separate = net(x)
            monkeypatch.setattr(GraspHeads, "stack_first_convs", True)
        for key in ("quality", "rotation", "width"):
            assert torch.equal(stacked[key], separate[key]), (name, key)


def test_heads_report_how_many_hidden_units_a_query_activates():
    """The dead-head detector training logs (``quality_head_active``): a quality head whose
    ReLU layer died predicts one constant everywhere."""
    from miscgrasp_drake.learning.base import GraspHeads

    torch.manual_seed(0)
    heads = GraspHeads(8, 16)
    x = torch.randn(1, 8, 6, 6, 6)
    points = torch.tensor([[[1.0, 2.0, 3.0], [4.0, 4.0, 1.0], [2.0, 2.0, 2.0]]])
    heads.at_voxels(x, points)
    assert 0.2 < float(heads.active_fraction["quality"]) < 0.8
    with torch.no_grad():
        heads.quality[0].bias.fill_(-100.0)  # every hidden unit below zero: dead
    out = heads.at_voxels(x, points)
    assert float(heads.active_fraction["quality"]) == 0.0
    q = out["quality"].squeeze()
    assert torch.allclose(q, q[0].expand_as(q))  # a constant, whatever the input


def test_paper_cells_keep_the_papers_levels_on_a_40_grid():
    """stage_strides (1, 2, 2) at 40³: levels 40³/20³/10³ (1, 2, 4 cm over 0.4 m), as the
    paper's (2, 2, 2) at 80³; IT and ET see a 10³ top level in both."""
    for name, n, levels in (("miscgrasp-paper-cells", 40, [40, 20, 10]),
                            ("miscgrasp", 80, [40, 20, 10]),
                            ("miscgrasp", 40, [20, 10, 5])):
        net = build_network(name, resolution=n).eval()
        assert net.et is not None and net.it2 is not None and net.it3 is not None
        with torch.no_grad():
            feats = net.trunk(torch.zeros(1, 1, n, n, n))[1]
        assert [f.shape[-1] for f in feats] == levels
        assert net.config.workspace_size / levels[-1] == pytest.approx(0.04 if levels[-1] == 10
                                                                      else 0.08)


@pytest.mark.parametrize("name", ["miscgrasp-paper-cells", "miscgrasp-paper-cells-skip"])
def test_paper_cells_output_shapes(name):
    torch.manual_seed(0)
    net = build_network(name, resolution=16).eval()
    with torch.no_grad():
        out = net(torch.rand(1, 1, 16, 16, 16) * 2 - 1)
    _check_outputs(out, 16)
    assert [f.shape[-1] for f in out["features"]] == [16, 8, 4]


def test_stage_strides_are_checked():
    with pytest.raises(ValueError, match="stage_strides"):
        NetConfig(stage_strides=(2, 1, 2))
    with pytest.raises(ValueError, match="multiple of 4"):
        NetConfig(stage_strides=(1, 2, 2), resolution=42)
    assert NetConfig.from_dict(NetConfig(stage_strides=(1, 2, 2)).to_dict()).stage_strides \
        == (1, 2, 2)


def test_a_net_config_holds_only_what_its_architecture_uses():
    """The skip-connection ablation has no IT or ET, VGN no MISCGrasp fields: the checkpoint
    header says what the weights are."""
    skip = net_config("miscgrasp-skip-infonce")
    assert not skip.use_it and not skip.use_et
    assert "use_it" not in skip.to_dict() and "mos_mixtures" not in skip.to_dict()
    assert net_config("miscgrasp-skip", use_it=True) == net_config("miscgrasp-skip")
    paper = net_config("miscgrasp-paper-cells").to_dict()
    assert paper["use_it"] and paper["use_et"] and paper["stage_strides"] == [1, 2, 2]
    assert set(net_config("vgn").to_dict()) == {"name", "architecture", "resolution",
                                                "workspace_size", "input_convention",
                                                "contrast", "extras"}
    assert "embed_dim" not in net_config("miscgrasp-no-contrast").to_dict()
    for name in available_networks():  # a round trip gives the same config
        c = net_config(name)
        assert NetConfig.from_dict(c.to_dict()) == c


@pytest.mark.parametrize("name, n", [("miscgrasp-paper-cells", 16), ("miscgrasp-paper-cells", 24),
                                     ("miscgrasp", 16)])
def test_detection_reads_the_finest_lateral_without_building_it(name, n):
    """In eval mode IT(p4, p2) reads p2 = lat2(f2) + up(p3) through composed kernels
    (``MISCGraspNet._insight_on_p2``): the same outputs as building p2, borders included."""
    torch.manual_seed(1)
    net = build_network(name, resolution=n).eval()
    with torch.no_grad():
        for p in net.parameters():  # biases far from zero, so the border terms matter
            p.add_(0.05 * torch.randn_like(p))
        x = torch.rand(1, 1, n, n, n) * 2 - 1
        folded = net(x)
        net.fold_finest_lateral = False
        dense = net(x)
    for key in ("quality", "rotation", "width"):
        assert torch.allclose(folded[key], dense[key], atol=2e-5, rtol=1e-4), key


def test_one_volume_convolution_matches_pytorchs():
    from miscgrasp_drake.learning.base import conv3d_one_volume

    torch.manual_seed(0)
    for c, n, k, stride in ((128, 10, 3, 1), (32, 16, 3, 2), (8, 12, 1, 1), (4, 9, 4, 2)):
        x, w, b = torch.randn(1, c, n, n, n), torch.randn(16, c, k, k, k), torch.randn(16)
        with torch.no_grad():
            got = conv3d_one_volume(x, w, b, stride=stride, padding=k // 2)
        ref = torch.nn.functional.conv3d(x, w, b, stride=stride, padding=k // 2)
        assert torch.allclose(got, ref, atol=1e-3, rtol=1e-4)
    # With gradients (training) it is PyTorch's own path.
    w.requires_grad_(True)
    conv3d_one_volume(x, w, b, stride=2, padding=2).sum().backward()
    assert w.grad is not None


@pytest.mark.skipif(not cpu_has_native_bf16(), reason="this CPU has no native bfloat16")
@pytest.mark.parametrize("depth, k", [(2, 3), (3, 5), (6, 3)])
def test_cpu_bf16_weight_gradients_match_float32_at_every_depth(depth, k):
    """Under CPU bfloat16 autocast the weight gradient of a k³ conv stays within bfloat16's
    rounding of float32's, call after call: PyTorch's own is garbage where the depth lies
    between 1 and k (``_cpu_bf16_weight_grad_is_wrong``)."""
    from miscgrasp_drake.learning.base import conv3d

    torch.manual_seed(0)
    conv = conv3d(32, 32, k)
    x = torch.randn(2, 32, depth, 5, 5)
    conv(x).sum().backward()
    reference = conv.weight.grad.clone()
    for _ in range(6):
        conv.zero_grad(set_to_none=True)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y = conv(x)
        y.float().sum().backward()
        error = (conv.weight.grad - reference).norm() / reference.norm()
        assert torch.isfinite(conv.weight.grad).all() and error < 0.02, float(error)
