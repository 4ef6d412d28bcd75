"""Training volumes fused from an evaluation protocol's views (GIGA's noisy side view)."""

import numpy as np
import pytest
import yaml

from miscgrasp_drake.datagen.compact import CompactDatasetError, export_compact, rebuild
from miscgrasp_drake.datagen.config import DataGenConfig
from miscgrasp_drake.datagen.observation import PROTOCOL_OBSERVATIONS
from miscgrasp_drake.datagen.runner import run
from miscgrasp_drake.datagen.storage import ConfigMismatchError, read_labels
from miscgrasp_drake.errors import InputValueError
from miscgrasp_drake.evaluation.experiments import EVALUATION_PROTOCOLS, GIGA_SIDE_VIEW
from miscgrasp_drake.geometry import Workspace

SCENES = ("pile_000000", "pile_000001")


def _config(**changes) -> DataGenConfig:
    return DataGenConfig(scene_type="pile", num_scenes=2, seed=5, grasp_points=3,
                         antipodal_grasps=6, keep_all=True, occupancy_points=0,
                         progress=False, **changes)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """The same two scenes generated with the rig's volumes and with GIGA's."""
    out = {}
    for observation in ("rig", "giga"):
        root = tmp_path_factory.mktemp(observation)
        run(_config(observation=observation), root)
        out[observation] = root
    return out


def _scene(root, sid):
    return np.load(root / "scenes" / f"{sid}.npz")


def test_the_observation_names_are_the_protocols_and_a_wrong_one_is_one_line():
    assert PROTOCOL_OBSERVATIONS == tuple(EVALUATION_PROTOCOLS)
    with pytest.raises(InputValueError, match="observation must be one of rig, paper, giga"):
        DataGenConfig(observation="sideview")


def test_giga_volumes_are_the_side_view_and_the_labels_stay_the_rigs(generated):
    ws = Workspace(size=0.4)
    side = np.stack(GIGA_SIDE_VIEW.poses(ws))
    rig_rows, giga_rows = read_labels(generated["rig"]), read_labels(generated["giga"])
    # Candidates, pruning and labels come from the rig's views in both.
    assert [(r["scene_id"], r["label"], r["x"]) for r in rig_rows] == \
        [(r["scene_id"], r["label"], r["x"]) for r in giga_rows]
    for sid in SCENES:
        rig, giga = _scene(generated["rig"], sid), _scene(generated["giga"], sid)
        assert len(rig["X_TC"]) == 6 and np.allclose(giga["X_TC"], side)
        assert giga["intrinsics"][2] == EVALUATION_PROTOCOLS["giga"].intrinsics.fx == 540.0
        # One side view leaves far more of the workspace unobserved than six around it.
        unknown = [float(np.mean(v["tsdf"] == 0.0)) for v in (rig, giga)]
        assert unknown[1] > unknown[0] + 0.03, unknown


def test_a_rig_compact_set_rebuilds_as_giga_as_the_generator_made_it(generated, tmp_path):
    export_compact(generated["rig"], tmp_path / "c")
    rebuild(tmp_path / "c", tmp_path / "giga", observation="giga", progress=False)
    rebuild(tmp_path / "c", tmp_path / "giga_again", observation="giga", progress=False)
    for sid in SCENES:
        made = _scene(generated["giga"], sid)["tsdf"]
        rebuilt = _scene(tmp_path / "giga", sid)["tsdf"]
        # The same views and the same noise draws (the scene's own stream).
        assert np.mean(np.sign(made - 0.5) == np.sign(rebuilt - 0.5)) >= 0.999
        assert np.array_equal(rebuilt, _scene(tmp_path / "giga_again", sid)["tsdf"])
    # One dataset per folder: GIGA's volumes never land beside the rig's.
    rebuild(tmp_path / "c", tmp_path / "rig", progress=False)
    with pytest.raises(ConfigMismatchError, match="observation"):
        rebuild(tmp_path / "c", tmp_path / "rig", observation="giga", progress=False)
    # Nor beside volumes the protocol's cameras fused from elsewhere: resuming a folder
    # whose recorded cameras differ from the protocol's now would mix two datasets.
    meta = yaml.safe_load((tmp_path / "giga" / "metadata.yaml").read_text())
    assert meta["observation_cameras"]["rig"]["radius"] == 0.6
    meta["observation_cameras"]["rig"]["radius"] = 0.8
    (tmp_path / "giga" / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(CompactDatasetError, match="fused by other cameras"):
        rebuild(tmp_path / "c", tmp_path / "giga", observation="giga", progress=False)


def test_a_giga_compact_set_cannot_pretend_to_hold_the_rigs_views(generated, tmp_path):
    export_compact(generated["giga"], tmp_path / "c")
    with pytest.raises(CompactDatasetError, match="stores the views of observation 'giga'"):
        rebuild(tmp_path / "c", tmp_path / "out", observation="rig", progress=False)
