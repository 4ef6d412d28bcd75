"""The shipped scenarios and a scenario that names no network all use one release, and it is
a file of the package with a checked-detection threshold."""

import pytest

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.learning.checkpoint import checkpoint_path, detection_calibration
from miscgrasp_drake.scenario import RELEASED_CHECKPOINT, GraspingConfig, load_scenario


@pytest.mark.parametrize("scenario", ["sim_ur5_robotiq.yaml", "hardware_ur5_robotiq.yaml"])
def test_the_shipped_scenarios_name_the_release(scenario):
    assert load_scenario(DIAGRAMS_DIR / scenario).grasping.checkpoint == RELEASED_CHECKPOINT


def test_a_scenario_without_a_checkpoint_uses_the_release():
    assert GraspingConfig().checkpoint == RELEASED_CHECKPOINT


def test_the_release_is_shipped_with_a_checked_threshold():
    path = checkpoint_path(RELEASED_CHECKPOINT)
    assert path.is_file(), path
    assert detection_calibration(path, checks=True) is not None
