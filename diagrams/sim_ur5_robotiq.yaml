# The simulated UR5 + Robotiq 2F-85 station (miscgrasp_drake.station.make_station).
# Swap the !Sim... drivers for the hardware ones (hardware_ur5_robotiq.yaml) to run the same
# diagram on the real robot; the station's port names do not change.
simulation_duration: 5.0
plant_config:
  time_step: 0.005
  contact_model: hydroelastic_with_fallback
  discrete_contact_approximation: sap  # objects rest still on the compliant table (benchmarks/results/rest.md)
simulator_config:
  target_realtime_rate: 0.0
  publish_every_time_step: false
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
cameras:
  wrist_camera:
    name: wrist_camera
    width: 640
    height: 480
    focal: !FocalLength { x: 386.0, y: 386.0 }
    clipping_near: 0.05
    clipping_far: 10.0
    z_near: 0.1
    z_far: 10.0
    X_PB:
      base_frame: wrist_camera::optical
    renderer_class: !RenderEngineVtkParams {}
  # Three fixed D435-like cameras at 45° polar angle, 0.8 m from the workspace centre:
  # the views fused into the TSDF by the closed loop (grasping.cameras).
  scene_camera:
    name: scene_camera
    width: 640
    height: 480
    focal: !FocalLength { x: 386.0, y: 386.0 }
    clipping_near: 0.05
    clipping_far: 10.0
    z_near: 0.1
    z_far: 10.0
    X_PB:
      base_frame: world
      translation: [1.0657, 0.0, 0.6157]
      rotation: !Rpy { deg: [-135.0, 0.0, 90.0] }
    renderer_class: !RenderEngineVtkParams {}
  left_camera:
    name: left_camera
    width: 640
    height: 480
    focal: !FocalLength { x: 386.0, y: 386.0 }
    clipping_near: 0.05
    clipping_far: 10.0
    z_near: 0.1
    z_far: 10.0
    X_PB:
      base_frame: world
      translation: [0.4018, 0.5571, 0.6157]
      rotation: !Rpy { deg: [-135.0, 0.0, -170.0] }
    renderer_class: !RenderEngineVtkParams {}
  right_camera:
    name: right_camera
    width: 640
    height: 480
    focal: !FocalLength { x: 386.0, y: 386.0 }
    clipping_near: 0.05
    clipping_far: 10.0
    z_near: 0.1
    z_far: 10.0
    X_PB:
      base_frame: world
      translation: [0.4018, -0.5571, 0.6157]
      rotation: !Rpy { deg: [-135.0, 0.0, -10.0] }
    renderer_class: !RenderEngineVtkParams {}
model_drivers:
  ur5: !SimUr5Driver {}
  gripper: !SimGripperDriver {}
workspace:
  frame: table::workspace
  size: 0.4
  resolution: 40
grasping:
  # The grasp network: a checkpoint file or package:// URI (models/checkpoints/MODEL_CARD.md
  # lists them and says which to use). miscgrasp_skip_infonce_all_40 is the paper's
  # skip-connection ablation at 40³ trained on all 5,000 shipped scenes; on the test seed it
  # removes more objects than miscgrasp_skip_40 in all four experiments
  # (benchmarks/results/calibrated_s23/). In this arm's loop it removed objects in 8 of 8
  # rounds, seeds 0-7, on 3-object piles (16 of 20) and on 5-object piles (13 of 27;
  # benchmarks/results/closed_loop_*miscgrasp_skip_infonce_all_40*.md).
  # Alternatives:
  #   package://miscgrasp_models/checkpoints/miscgrasp_skip_40.safetensors (the same
  #     network on 1,181 scenes; 14 of 20 and 16 of 27 on those piles: eight rounds
  #     each do not tell the two apart)
  #   package://miscgrasp_models/checkpoints/miscgrasp_paper_cells_whole_40.safetensors (the
  #     paper's network with its Insight and Empower Transformers; 1.6 s a detection on two
  #     threads, 0.4 s with detection.turns: 1)
  #   package://miscgrasp_models/checkpoints/vgn_40.safetensors (VGN)
  checkpoint: package://miscgrasp_models/checkpoints/miscgrasp_skip_infonce_all_40.safetensors
  device: cpu
  # The detection's test-time turns run this many at once, one thread each: the same grasps
  # for every value, 0.55–0.8 of one's time on two cores (benchmarks/results/detection_time.md).
  turn_threads: 2
  # What runs the network: torch, or openvino (compiled when the diagram is built; the same
  # grasps up to float32 rounding, faster on CPUs; needs miscgrasp_drake[openvino]).
  runtime: torch
  cameras: [scene_camera, left_camera, right_camera]
  tsdf_backend: open3d
  truncation_voxels: 4
  # null: the threshold the checkpoint carries (learning.checkpoint.detection_threshold).
  # With the checked detection below that is its checked_detection_calibration, chosen on
  # simulated rounds of the training objects (this checkpoint 0.10, VGN 0.55;
  # models/tools/record_checked_threshold.py, benchmarks/results/threshold_sweep.md); with
  # the paper's detection the one chosen on labelled validation grasps (0.5, VGN 0.6).
  quality_threshold: null
  # How the network's volumes become grasps (learning.detection.DetectionOptions; every
  # field may be set here; all off is the paper's VGN detection). This is the project's
  # checked detection (DetectionOptions.checked(), not in the paper): the closing yaw turned
  # to the nearest that passes the TSDF checks, the whole gripper swept from the pre-grasp
  # against the TSDF, grasps lifted clear of the table by 5 mm, the quality averaged over
  # four turns of the grid. With the wrist scan below and this checkpoint it removed objects
  # in 8 of 8 rounds (seeds 0-7, 3-object piles, 16 of 20 objects;
  # benchmarks/results/closed_loop_miscgrasp_skip_infonce_all_40_calibrated.md).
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
  # Arm pose that keeps the robot out of the cameras' view while they scan.
  observe_joints: [3.14159265, -2.6, 2.6, -1.5707963, -1.5707963, 0.0]
  # Grasped objects are dropped here, outside the workspace (world frame, m).
  place_position: [0.45, 0.42, 0.25]
  # The real cell's observation: a mapping scans with the wrist camera alone (K views on a
  # circle around the workspace, each fused at the pose measured at that frame;
  # systems/wrist_scan.py), here with the defaults: camera wrist_camera, views 6, radius
  # 0.45 m, polar_deg 25, target_height 0 (the table centre); unreachable views fail when
  # the diagram is built. null fuses the fixed `cameras` above instead:
  #   miscgrasp demo --scenario-text "grasping: {wrist_scan: null}"
  wrist_scan: {}
  # Fusion and inference on a worker thread (systems/async_perception.py), their result
  # applied `latency` simulated seconds after the request (the same round for the same
  # seed); null latency applies it when ready (real time, as on hardware).
  asynchronous:
    enabled: false
    latency: 0.5
