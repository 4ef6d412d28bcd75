"""The foundation: UR5 kinematics, the station's ports, the camera, a scripted pick, and
scenario errors."""

import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from miscgrasp_drake import DIAGRAMS_DIR, MODELS_DIR
from miscgrasp_drake.scenario import ScenarioError, load_scenario
from miscgrasp_drake.station import get_plant, make_station
from miscgrasp_drake.station_demo import add_box, run_scripted_pick
from miscgrasp_drake.systems.ur5_motion import UR5_HOME

sys.path.insert(0, str(MODELS_DIR / "tools"))
import make_ur5_sdf  # noqa: E402  (the DH table the model was generated from)

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SCENARIO)


@pytest.fixture(scope="module")
def station(scenario):
    return make_station(scenario, extra_models=add_box(np.array([0.5, 0.0, 0.025])))


def _dh_fk(q):
    T = np.eye(4)
    for theta, (d, a, alpha) in zip(q, make_ur5_sdf.DH, strict=True):
        T = T @ make_ur5_sdf.dh_transform(theta, d, a, alpha)
    return T


def test_ur5_forward_kinematics_matches_dh_product(station):
    plant = get_plant(station)
    context = plant.CreateDefaultContext()
    arm = plant.GetModelInstanceByName("ur5")
    tool0 = plant.GetFrameByName("tool0", arm)
    rng = np.random.default_rng(7)
    configs = [np.zeros(6), UR5_HOME] + [rng.uniform(-np.pi, np.pi, 6) for _ in range(6)]
    for q in configs:
        plant.SetPositions(context, arm, q)
        X = tool0.CalcPoseInWorld(context).GetAsMatrix4()
        T = _dh_fk(q)
        np.testing.assert_allclose(X[:3, 3], T[:3, 3], atol=1e-6)
        np.testing.assert_allclose(X[:3, :3], T[:3, :3], atol=1e-6)
    # The published UR5 reach: a2 + a3 + d6·0 at the stretched zero configuration.
    plant.SetPositions(context, arm, np.zeros(6))
    assert tool0.CalcPoseInWorld(context).translation()[0] == pytest.approx(-0.81725, abs=1e-6)


def test_station_exports_the_contract_ports(station):
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert inputs == {"ur5.position", "gripper.position", "gripper.force_limit"}
    expected = {"ur5.position_measured", "ur5.velocity_estimated", "ur5.state_estimated",
                "gripper.position_measured", "gripper.object_detected",
                "body_poses", "query_object"}
    for cam in ("wrist_camera", "scene_camera", "left_camera", "right_camera"):
        expected |= {f"{cam}.{p}" for p in ("rgb_image", "depth_image", "label_image", "X_WC",
                                           "camera_info")}
    assert outputs == expected
    assert station.GetOutputPort("ur5.state_estimated").size() == 12


def test_station_inputs_left_open_or_of_the_wrong_size_name_the_station_port(scenario,
                                                                             station):
    """A diagram that leaves a station input unconnected fails naming the station's port
    (Drake named ``u0`` of the arm controller's internal Multiplexer); a wrong size is
    refused at the station's port, naming it and both sizes."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from miscgrasp_drake.station_ports import STATION_INPUT_PORTS
    from miscgrasp_drake.systems.sim_drivers import StationInputError

    builder = DiagramBuilder()
    wired = builder.AddNamedSystem("station", make_station(scenario))
    seven = builder.AddSystem(ConstantVectorSource(np.zeros(7)))
    with pytest.raises(RuntimeError, match=r"ur5\.position of System station \(size 6\)"):
        builder.Connect(seven.get_output_port(), wired.GetInputPort("ur5.position"))
    for name, value in (("gripper.position", 0.085), ("gripper.force_limit", 40.0)):
        source = builder.AddSystem(ConstantVectorSource([value]))
        builder.Connect(source.get_output_port(), wired.GetInputPort(name))
    with pytest.raises(StationInputError, match=r'^station input "ur5\.position": not '
                                                r"connected \(expected 6 values"):
        Simulator(builder.Build()).AdvanceTo(0.01)
    # Every input names itself; a fixed value of the wrong size is refused at the port.
    context = station.CreateDefaultContext()
    for spec in STATION_INPUT_PORTS:
        way_in = station.GetSubsystemByName(f"{spec.name}.input")
        with pytest.raises(StationInputError, match=f'^station input "{spec.name}": not '
                                                    f"connected \\(expected {spec.shape} "):
            way_in.get_output_port().Eval(way_in.GetMyContextFromRoot(context))
    with pytest.raises(RuntimeError, match=r"size=6 for input port 'ur5\.position'.*size=7"):
        station.GetInputPort("ur5.position").FixValue(context, np.zeros(7))


def test_depth_camera_sees_box_at_true_distance(scenario):
    """A camera looking straight down at a box top reports its true distance (±2 mm)."""
    text = """
cameras:
  top_camera:
    name: top_camera
    width: 640
    height: 480
    focal: !FocalLength { x: 386.0, y: 386.0 }
    z_near: 0.1
    z_far: 10.0
    X_PB:
      base_frame: world
      translation: [0.5, 0.0, 0.6]
      rotation: !Rpy { deg: [180.0, 0.0, 0.0] }
    renderer_class: !RenderEngineVtkParams {}
"""
    s = load_scenario(SCENARIO, scenario_text=text)
    station = make_station(s, extra_models=add_box(np.array([0.5, 0.0, 0.025])))
    context = station.CreateDefaultContext()
    station.GetInputPort("ur5.position").FixValue(context, np.zeros(6))  # arm out of view
    depth = np.asarray(station.GetOutputPort("top_camera.depth_image").Eval(context).data)[..., 0]
    assert depth.shape == (480, 640)
    # Box top at z = 0.05, camera at z = 0.6: 0.55 m; the table around it at 0.6 m.
    centre = depth[235:245, 315:325]
    assert np.abs(centre - 0.55).max() < 0.002
    assert abs(float(np.median(depth[20:40, 20:40])) - 0.6) < 0.002
    X_WC = station.GetOutputPort("top_camera.X_WC").Eval(context)
    assert isinstance(X_WC, RigidTransform)
    np.testing.assert_allclose(X_WC.translation(), [0.5, 0.0, 0.6], atol=1e-9)
    info = station.GetOutputPort("top_camera.camera_info").Eval(context)
    assert (info.width(), info.height(), info.focal_x()) == (640, 480, 386.0)


def test_arm_picks_and_lifts_box_with_joint_commands_only(scenario):
    result = run_scripted_pick(scenario, lift=0.10)
    assert result.box_rise >= 0.09, result
    assert result.max_slip <= 0.005, result
    # The fingers stopped on the 5 cm box, not closed.
    assert result.final_opening == pytest.approx(0.05, abs=0.003)


def test_gripper_force_limit_and_object_detection(scenario):
    from pydrake.systems.analysis import Simulator

    station = make_station(scenario, extra_models=add_box(np.array([0.5, 0.0, 0.025])))
    sim = Simulator(station)
    context = sim.get_mutable_context()
    station.GetInputPort("ur5.position").FixValue(context, UR5_HOME)
    station.GetInputPort("gripper.position").FixValue(context, [0.0])
    station.GetInputPort("gripper.force_limit").FixValue(context, [50.0])
    sim.AdvanceTo(1.0)
    # Closing on nothing: fully closed, no object.
    assert station.GetOutputPort("gripper.position_measured").Eval(context)[0] < 0.001
    assert station.GetOutputPort("gripper.object_detected").Eval(context)[0] == 0.0
    station.GetInputPort("gripper.position").FixValue(context, [0.085])
    sim.AdvanceTo(2.0)
    assert station.GetOutputPort("gripper.position_measured").Eval(context)[0] > 0.084


def test_typo_in_field_is_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO.read_text().replace("time_step: 0.005", "time_stepp: 0.005"))
    with pytest.raises(ScenarioError, match=r"bad\.yaml.*'time_stepp'.*plant_config\.time_stepp"):
        load_scenario(bad)


def test_wrong_type_is_named(tmp_path):
    with pytest.raises(ScenarioError, match="scenario_text"):
        load_scenario(SCENARIO, scenario_text="simulation_duration: not_a_number")


def test_missing_model_file_is_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO.read_text().replace("table/table.sdf", "table/tabel.sdf"))
    with pytest.raises(ScenarioError, match=r"add_model 'table'.*tabel\.sdf"):
        make_station(load_scenario(bad))


def test_unknown_camera_frame_and_driver_are_named():
    text = SCENARIO.read_text().replace("base_frame: wrist_camera::optical",
                                        "base_frame: wrist_camera::opticl")
    with pytest.raises(ScenarioError, match=r"camera 'wrist_camera'.*opticl.*optical"):
        make_station(load_scenario(scenario_text=text))
    s = load_scenario(SCENARIO, scenario_text="model_drivers: {camera9: !SimUr5Driver {}}")
    with pytest.raises(ScenarioError, match="exactly one arm"):
        make_station(s)


def test_missing_scenario_file():
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario("no/such/scenario.yaml")
