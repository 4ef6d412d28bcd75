<?xml version="1.0"?>
<package format="2">
  <name>miscgrasp_models</name>
  <version>0.1.0</version>
  <description>Robot and scene models of miscgrasp_drake: UR5 arm (from the published DH
    kinematics), Robotiq 2F-85 gripper (simplified, coupled prismatic fingers with compliant
    hydroelastic pads), table with the 0.4 m workspace, RealSense D435-like camera body.
    Resolves offline as package://miscgrasp_models/...</description>
  <maintainer email="dev@miscgrasp.invalid">miscgrasp_drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
