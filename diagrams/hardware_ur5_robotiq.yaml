# The real UR5 + Robotiq 2F-85 + RealSense D435 station: the same diagram as
# sim_ur5_robotiq.yaml with hardware drivers behind the same port names
# (miscgrasp_drake.station.make_station dispatches on the driver tags).
# Edit the addresses, the serial port and the hand-eye calibration (X_PC) for your cell.
# Nothing moves before the drivers' explicit enable() (see miscgrasp_drake/hardware/).
random_seed: 0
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
