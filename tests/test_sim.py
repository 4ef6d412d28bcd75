"""Scenes (single / pile / packed) and the free-floating grasp trial."""

import numpy as np
import pytest

from miscgrasp_drake.geometry import Grasp
from miscgrasp_drake.objects.registry import load_object_set
from miscgrasp_drake.sim.scene import SceneDescription, SceneObject
from miscgrasp_drake.sim.scene_builders import SceneConfig, build_scene
from miscgrasp_drake.sim.trial import Outcome, execute_grasp
from miscgrasp_drake.sim.world import GraspWorld

R_DOWN = np.diag([1.0, -1.0, -1.0])  # approach (z of G) straight down


@pytest.fixture(scope="module")
def procedural():
    return load_object_set("procedural")


@pytest.fixture(scope="module")
def cube_world(procedural):
    asset = procedural["box_small"].load()  # a 3 cm cube
    scale = 0.05 / max(asset.extents)  # a 5 cm cube
    scene = SceneDescription("single", 0, [SceneObject("procedural", "box_small", scale,
                                                       (0.2, 0.2, 0.0255))])
    world = GraspWorld(scene, [asset], renderer=False)
    world.advance(0.3)
    settled = scene.with_poses(world.object_poses())
    return world, settled


def _cube_grasp(settled, dx=0.0, dz=0.012):
    top = settled.objects[0].position[2] + 0.025
    return Grasp(R_DOWN, [0.2 + dx, 0.2, top + dz])


def test_centred_top_down_grasp_of_5cm_cube_succeeds(cube_world):
    world, settled = cube_world
    world.set_object_poses(settled)
    result = execute_grasp(world, _cube_grasp(settled))
    assert result.outcome is Outcome.SUCCESS, result
    assert result.object_index == 0
    assert result.opening == pytest.approx(0.05, abs=0.004)
    # The gripper's π symmetry: the flipped grasp is the same grasp.
    world.set_object_poses(settled)
    assert execute_grasp(world, _cube_grasp(settled).flipped()).success


def test_grasp_inside_object_fails_before_closing(cube_world):
    world, settled = cube_world
    world.set_object_poses(settled)
    result = execute_grasp(world, _cube_grasp(settled, dz=-0.03))
    assert result.outcome in (Outcome.COLLISION_PREGRASP, Outcome.COLLISION_APPROACH), result


def test_grasp_beside_object_grasps_nothing(cube_world):
    world, settled = cube_world
    world.set_object_poses(settled)
    result = execute_grasp(world, _cube_grasp(settled, dx=0.12))
    assert result.outcome is Outcome.MISS, result


def test_successful_grasp_can_remove_the_object(cube_world):
    world, settled = cube_world
    world.set_object_poses(settled)
    assert execute_grasp(world, _cube_grasp(settled), remove_grasped=True).success
    assert world.is_removed(0) and world.objects_in_workspace() == []
    world.set_object_poses(settled)
    assert not world.is_removed(0)


def test_pile_of_ten_settles_in_workspace_and_is_deterministic(procedural):
    config = SceneConfig(scene_type="pile", fixed_count=10)
    scene, assets = build_scene(procedural, config, seed=1)
    assert len(scene.objects) == 10
    active = scene.active_objects
    assert len(active) >= 5  # some roll off, as in VGN; those are removed
    for i in active:
        p = np.asarray(scene.objects[i].position)
        assert np.all(p[:2] >= 0) and np.all(p[:2] <= 0.4) and 0 <= p[2] <= 0.2
    again, _ = build_scene(procedural, config, seed=1)
    assert again.to_json() == scene.to_json()
    other, _ = build_scene(procedural, config, seed=2)
    assert other.to_json() != scene.to_json()


def test_a_pile_that_does_not_settle_is_rebuilt_from_a_derived_seed(procedural):
    from miscgrasp_drake.seeds import derive_seed
    from miscgrasp_drake.sim.scene_builders import SceneError, build_scene_retrying

    # Seed 3 with five procedural objects diverges while settling (Drake's non-finite pose).
    config = SceneConfig(scene_type="pile", fixed_count=5)
    with pytest.raises(SceneError, match="seed 3"):
        build_scene(procedural, config, seed=3)
    scene, _, used = build_scene_retrying(procedural, config, 3)
    assert used == derive_seed(3, 1) and scene.active_objects
    with pytest.raises(SceneError, match="1 tries"):
        build_scene_retrying(procedural, config, 3, retries=1)


def test_scene_json_reloads_to_same_poses(procedural, tmp_path):
    scene, assets = build_scene(procedural, SceneConfig(scene_type="pile", fixed_count=4), seed=5)
    path = scene.save(tmp_path / "scene.json")
    loaded = SceneDescription.load(path)
    assert loaded == scene
    world = GraspWorld(loaded, assets, renderer=False)
    world.set_object_poses(loaded)
    for i in loaded.active_objects:
        p, q = world.object_poses()[i]
        np.testing.assert_allclose(p, loaded.objects[i].position, atol=1e-6)
        assert abs(abs(np.dot(q, loaded.objects[i].quaternion_wxyz)) - 1) < 1e-6


def test_packed_objects_stand_upright(procedural):
    scene, _ = build_scene(procedural, SceneConfig(scene_type="packed", fixed_count=5), seed=3)
    assert len(scene.active_objects) >= 3
    from scipy.spatial.transform import Rotation

    for i in scene.active_objects:
        w, x, y, z = scene.objects[i].quaternion_wxyz
        up = Rotation.from_quat([x, y, z, w]).as_matrix()[:, 2]
        assert up[2] > np.cos(np.radians(10)), (scene.objects[i].name, up)


def test_an_approach_stopped_by_contact_fails_or_closes_there_by_the_protocols_rule(cube_world):
    """VGN's two rules: data generation fails a touched approach; the clutter-removal
    benchmark (allow_approach_contact) closes where contact stopped the hand."""
    from miscgrasp_drake.grasp_protocol import GraspProtocol

    world, settled = cube_world
    deep = _cube_grasp(settled, dz=-0.02)  # the palm meets the cube's top before the end
    world.set_object_poses(settled)
    assert execute_grasp(world, deep).outcome is Outcome.COLLISION_APPROACH
    world.set_object_poses(settled)
    result = execute_grasp(world, deep, GraspProtocol(allow_approach_contact=True))
    assert result.outcome is Outcome.SUCCESS, result
    assert result.opening == pytest.approx(0.05, abs=0.004)
