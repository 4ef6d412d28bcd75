# The real UR5 + Robotiq 2F-85 + RealSense D435 station: the same diagram as
# sim_ur5_robotiq.yaml with hardware drivers behind the same port names
# (miscgrasp_drake.station.make_station dispatches on the driver tags).
# Edit the addresses, the serial port and the hand-eye calibration (X_PC) for your cell.
# Nothing moves before the drivers' explicit enable() (see miscgrasp_drake/hardware/).
directives:
- add_model:
    name: table
    file: package://miscgrasp_models/table/table.sdf
- add_weld:
    parent: world
    child: table::top
- add_model:
    name: ur5
    file: package://miscgrasp_models/ur5/ur5.sdf
    default_joint_positions:
      shoulder_pan_joint: [3.14159265]
      shoulder_lift_joint: [-1.5707963]
      elbow_joint: [1.5707963]
      wrist_1_joint: [-1.5707963]
      wrist_2_joint: [-1.5707963]
      wrist_3_joint: [0.0]
- add_weld:
    parent: world
    child: ur5::base_link
- add_model:
    name: gripper
    file: package://miscgrasp_models/robotiq_2f85/robotiq_2f85.sdf
- add_weld:
    parent: ur5::tool0
    child: gripper::base
- add_model:
    name: wrist_camera
    file: package://miscgrasp_models/realsense_d435/d435.sdf
- add_weld:
    parent: gripper::base
    child: wrist_camera::base
    X_PC:
      translation: [-0.042, 0.0, 0.06]
      rotation: !Rpy { deg: [0.0, 0.0, 90.0] }
model_drivers:
  ur5: !Ur5RtdeDriver
    hostname: 192.168.1.102
    frequency: 125.0
    max_joint_speed: 0.5
    watchdog_timeout: 0.05
    # SCHED_FIFO for the thread that runs the diagram (80: ur_rtde's real-time example gives
    # the application 80, its own receive/control threads 90/85): on a loaded host a normal thread waits 100+ ms for a core, past the watchdog
    # (benchmarks/results/tick_gaps.md). Needs CAP_SYS_NICE or an rtprio limit (else one
    # warning, normal scheduling); the perception worker stays at SCHED_OTHER.
    realtime_priority: 80
    # The TCP checked against the workspace box is the fingertip (grasp frame + finger
    # depth: 0.10 + 0.04 m from the flange), and the box's floor is the table top (B = W,
    # the table at z = 0): a grasp's fingertips may reach the table, never pass it.
    tcp_offset: [0.0, 0.0, 0.14]
    workspace_lower: [-0.85, -0.85, 0.0]
    workspace_upper: [0.85, 0.85, 1.0]
  gripper: !RobotiqModbusDriver
    serial_port: /dev/ttyUSB0
    slave_id: 9
    default_force: 40.0
  wrist_camera: !RealSenseDriver
    width: 640
    height: 480
    fps: 30
    # Hand-eye calibration: the optical frame in the flange frame (the sim model's mount).
    parent_frame: ur5::tool0
    X_PC:
      translation: [-0.042, 0.0, 0.0726]
      rpy_deg: [0.0, 0.0, 90.0]
workspace:
  frame: table::workspace
  size: 0.4
  resolution: 40
# The drivers pace the loop (servoJ's waitPeriod on the robot); a dry run against stand-ins
# (miscgrasp_drake/hil_dry_run.py) sets target_realtime_rate 1 instead.
simulator_config:
  target_realtime_rate: 0.0
  publish_every_time_step: false
grasping:
  # The grasp network and how its volumes become grasps: the same release and the same
  # checked detection as the simulated station (diagrams/sim_ur5_robotiq.yaml describes both;
  # models/checkpoints/MODEL_CARD.md lists the releases).
  checkpoint: package://miscgrasp_models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors
  device: cpu
  # The detection's test-time turns run this many at once, one thread each: the same grasps
  # for every value, 0.55–0.8 of one's time on two cores (benchmarks/results/detection_time.md).
  turn_threads: 2
  # What runs the network: torch, or openvino (compiled when the diagram is built; the same
  # grasps up to float32 rounding, faster on CPUs; needs miscgrasp_drake[openvino]).
  runtime: torch
  # The real cell has the wrist camera only: scan with it (same defaults as in simulation:
  # six views on a circle 0.45 m from the table centre, 25 degrees from vertical).
  cameras: []
  wrist_scan:
    camera: wrist_camera
    views: 6
    radius: 0.45
    polar_deg: 25.0
  # Required on hardware: nothing slow may run inside the drivers' tick (UR watchdog 50 ms).
  # latency null: results enter the diagram as soon as the worker has them; worker process:
  # fusion and inference in a child process (a thread would hold the interpreter lock for
  # 100-300 ms at a time, benchmarks/results/tick_gaps.md).
  asynchronous:
    enabled: true
    latency: null
    worker: process
  tsdf_backend: open3d
  truncation_voxels: 4
  # null: the threshold the checkpoint carries for this detection.
  quality_threshold: null
  detection:
    refine_yaw: true
    body_check: true
    table_clearance: 0.005
    table_lift: true
    turns: 4
    max_grasps: 32
  # The grasp protocol of data generation and the benchmark (grasp_protocol.GraspProtocol,
  # VGN's values): the arm's executive runs the same pre-grasp, approach, close, lift and
  # verdicts, and the same consecutive-failure stop rule.
  protocol:
    pregrasp_distance: 0.05
    approach_duration: 0.3
    close_duration: 0.5
    lift_distance: 0.10
    lift_duration: 0.4
    hold_duration: 0.2
    force_limit: 40.0
    min_opening_fraction: 0.1
    max_consecutive_failures: 2
  max_attempts: 12
  observe_joints: [3.14159265, -2.6, 2.6, -1.5707963, -1.5707963, 0.0]
  # Grasped objects are dropped here (world frame = the UR base frame, m): outside the
  # workspace, inside the driver's workspace box.
  place_position: [0.45, 0.42, 0.25]
