"""Protocol variants of the clutter-removal loop: the giga protocol's rig, camera and noise."""

import math

import numpy as np
import pytest

from miscgrasp_drake.evaluation.clutter_removal import SimEnv, build_round_scene
from miscgrasp_drake.evaluation.experiments import (
    EVALUATION_PROTOCOLS,
    GIGA_SIDE_VIEW,
    EvaluationProtocol,
    ExperimentConfig,
    custom_experiment,
    paper_experiment,
    protocol_experiment,
    resolve_object_set,
)
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.perception.depth_noise import DexNoise, make_depth_noise


def test_paper_protocol_is_the_default_experiment():
    for name in ("egad-single", "pile-pile", "packed-packed", "egad-adv-pile"):
        assert protocol_experiment(name, "paper") == paper_experiment(name)
    e = paper_experiment("pile-pile")
    assert (e.object_count, e.rig.n_views, e.depth_noise, e.protocol) == (10, 6, None, "paper")


def test_giga_protocol_builds_its_rig_camera_noise_and_scaling():
    pile = protocol_experiment("pile-pile", "giga")
    packed = protocol_experiment("packed-packed", "giga", rounds=3)
    assert (pile.name, packed.name) == ("pile-pile-giga", "packed-packed-giga")
    assert pile.object_count == packed.object_count == 5 and packed.rounds == 3
    assert (pile.scale.mode, packed.scale.mode) == ("vgn-pile", "vgn-packed")
    assert pile.objects == ("vgn-pile-test",) and packed.objects == ("vgn-packed-test",)
    assert pile.trial.max_consecutive_failures == 2 and pile.protocol == "giga"
    # GIGA's camera: 640 × 480, 540 px focal length (VGN's), one view.
    assert (pile.intrinsics.width, pile.intrinsics.height, pile.intrinsics.fx) == (640, 480, 540.0)
    assert pile.rig == GIGA_SIDE_VIEW
    (X,) = pile.rig.poses(Workspace(size=0.4))
    # GIGA: origin (s/2, s/2, s/3), polar π/3, azimuth −π/2 → on the −y side, at GIGA's own
    # distance 2 × 0.3 m (its noise is a fraction of the depth: metres of error need metres).
    s = 0.4
    target = np.array([s / 2, s / 2, s / 3])
    eye = target + 0.6 * np.array([0.0, -math.sin(math.pi / 3), math.cos(math.pi / 3)])
    np.testing.assert_allclose(X[:3, 3], eye, atol=1e-12)
    np.testing.assert_allclose(X[:3, 2], (target - eye) / np.linalg.norm(target - eye),
                               atol=1e-12)  # optical axis at the target
    # The noise it names is GIGA's released dex model.
    model = make_depth_noise(pile.depth_noise)
    assert model == DexNoise.giga() == DexNoise(gp_rate=0.5, upsample="bilinear")
    assert (model.gamma_shape, model.gp_sigma, model.gp_rescale) == (1000.0, 0.005, 4.0)
    with pytest.raises(KeyError, match="defines"):
        protocol_experiment("egad-single", "giga")
    with pytest.raises(KeyError, match="unknown protocol"):
        protocol_experiment("pile-pile", "edge")
    with pytest.raises(ValueError, match="unknown depth-noise"):
        ExperimentConfig("x", ("procedural",), depth_noise="kinect")
    assert set(EVALUATION_PROTOCOLS) == {"paper", "giga"}
    assert all(isinstance(p, EvaluationProtocol) for p in EVALUATION_PROTOCOLS.values())


def test_giga_dex_noise_field_on_half_the_images_bilinear():
    d = np.full((480, 640), 0.8, np.float32)
    d[0, 0] = np.inf
    model = DexNoise.giga()
    with_field = []
    for s in range(40):
        out = model.apply(d, np.random.default_rng(s))
        assert np.isinf(out[0, 0])  # missing stays missing
        resid = out[1:, :] - np.median(out[1:, :])
        with_field.append(np.std(resid) > 1e-4)
    assert 10 <= sum(with_field) <= 30  # GIGA's coin: p = 0.5 per image
    # Bilinear from a ×4 coarser grid: piecewise linear, so second differences vanish inside
    # each coarse cell (bicubic's do not).
    for s in range(40):
        out = model.apply(d, np.random.default_rng(s)).astype(np.float64)
        if np.std(out[1:] - np.median(out[1:])) > 1e-4:
            row = out[200, 10:30]
            second = np.abs(np.diff(row, 2))
            assert np.sort(second)[len(second) // 2] < 1e-6
            break


def _two_object_pile(protocol: str, objects_root):
    """(experiment, world, scene, seed, SimEnv) of a settled 2-object Pile-Pile scene."""
    from miscgrasp_drake.sim.world import GraspWorld

    exp = protocol_experiment("pile-pile", protocol, object_count=2, settle_time=0.3)
    scene, assets, seed = build_round_scene(exp, resolve_object_set(exp, objects_root), 3)
    world = GraspWorld(scene, assets, exp.world, renderer=True)
    world.set_object_poses(scene)
    return exp, world, scene, seed, SimEnv(world, scene, exp, seed=seed)


def test_giga_environment_renders_one_noisy_side_view(objects_root):
    exp, world, scene, seed, env = _two_object_pile("giga", objects_root)
    assert env.noise == DexNoise.giga()
    obs = env.observe(40, 4.0)
    assert len(env.views) == 1 and obs.tsdf.shape == (40, 40, 40)
    depth, X = env.views[0]
    clean = world.render_depth(X, exp.intrinsics)
    valid = np.isfinite(clean)
    assert valid.any() and np.array_equal(np.isfinite(depth), valid)
    assert np.abs(depth[valid] - clean[valid]).max() > 1e-4  # noise was applied
    # The noise stream is the scene's: a fresh environment draws the same first image.
    again = SimEnv(world, scene, exp, seed=seed)
    again.observe(40, 4.0)
    np.testing.assert_array_equal(again.views[0][0], depth)
    quiet = SimEnv(world, scene, custom_experiment("pile", "vgn-pile-test"), seed=seed)
    assert quiet.noise is None


def test_rescan_fuses_the_turned_rig_with_the_first_views(objects_root):
    exp, _, _, _, env = _two_object_pile("paper", objects_root)
    first = env.observe(40, 4.0)
    poses = [X for _, X in env.views]
    again = env.rescan(40, 4.0)
    n = exp.rig.n_views
    assert len(env.views) == 2 * n
    assert all(np.array_equal(a, X) for a, (_, X) in zip(poses, env.views[:n], strict=True))
    # The new cameras sit between the old ones on the same circle: none repeats a view.
    centres = np.array([X[:3, 3] for _, X in env.views])
    gaps = np.linalg.norm(centres[n:, None] - centres[None, :n], axis=-1)
    assert gaps.min() > 0.1
    assert again.tsdf.shape == first.tsdf.shape and not np.array_equal(again.tsdf, first.tsdf)
