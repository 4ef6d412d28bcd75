"""How the closed loop counts objects: removed only by a successful grasp, credited by the
simulation's ground truth of what the pads held; everything else that left is fallen."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia

from miscgrasp_drake.closed_loop import _RemovalTracker
from miscgrasp_drake.geometry import Workspace
from miscgrasp_drake.sim.world import object_model_name

WORKSPACE = Workspace(origin=(0.3, -0.2, 0.0), size=0.4, resolution=40)
PLACE = (0.3, 0.5, 0.3)


def _tracker(xy: dict[int, tuple[float, float]]):
    plant = MultibodyPlant(0.0)
    bodies = {}
    for i in xy:
        instance = plant.AddModelInstance(object_model_name(i))
        bodies[i] = plant.AddRigidBody("body", instance,
                                       SpatialInertia.SolidSphereWithMass(0.1, 0.02))
    plant.Finalize()
    context = plant.CreateDefaultContext()

    def move(i, p):
        plant.SetFreeBodyPose(context, bodies[i], RigidTransform([p[0], p[1], 0.02]))

    for i, p in xy.items():
        move(i, p)
    scene = SimpleNamespace(active_objects=list(xy),
                            objects={i: SimpleNamespace(name=f"obj{i}") for i in xy})
    return _RemovalTracker(plant, context, scene, WORKSPACE, PLACE), move


def test_an_object_resting_outside_the_footprint_is_credited_to_the_grasp_that_took_it():
    # Object 0's origin lies 1 cm outside the footprint from the start (a ring at the edge,
    # its rim inside): it is "outside" before any attempt, then a grasp carries it away.
    tracker, move = _tracker({0: (0.71, 0.0), 1: (0.5, 0.0)})
    tracker.poll([])
    attempts = [{"outcome": None}]
    tracker.poll(attempts)
    move(0, PLACE[:2])
    attempts[0] = {"outcome": "SUCCESS", "truth": {"close": 0, "lift": 0, "place": 0}}
    tracker.poll(attempts)
    removed, fallen = tracker.annotate(attempts)
    assert removed == ["obj0"] and fallen == []
    assert attempts[0]["removed"] == ["obj0"]


def test_without_ground_truth_the_carried_object_is_the_one_nearest_the_place_position():
    tracker, move = _tracker({0: (0.5, 0.0), 1: (0.4, 0.1)})
    attempts = [{"outcome": None}]
    tracker.poll(attempts)
    move(0, PLACE[:2])  # carried
    move(1, (0.9, -0.5))  # knocked off the table in the same attempt
    tracker.poll(attempts)
    attempts[0] = {"outcome": "SUCCESS"}
    tracker.poll(attempts)
    removed, fallen = tracker.annotate(attempts)
    assert removed == ["obj0"] and fallen == ["obj1"]


def test_a_dropped_object_is_fallen_never_removed():
    tracker, move = _tracker({0: (0.5, 0.0)})
    attempts = [{"outcome": None}]
    tracker.poll(attempts)
    move(0, (0.25, 0.3))  # slipped out on the way to the place position
    tracker.poll(attempts)
    attempts[0] = {"outcome": "DROPPED", "truth": {"close": 0, "lift": -1}}
    tracker.poll(attempts)
    removed, fallen = tracker.annotate(attempts)
    assert removed == [] and fallen == ["obj0"]
    assert np.isfinite(tracker._xy(0)).all()
