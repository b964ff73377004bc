<?xml version="1.0"?>
<!-- Copyright 2026 The ehs_ppc Authors. SPDX-License-Identifier: Apache-2.0 -->
<!--
  The electro-hydraulic rotary actuator as one revolute joint, named as in the topic contract
  (ehs_runtime.contract.JOINT_NAME), for robot_state_publisher, RViz and ros2_control users
  of joint_states (docs/topic_contract.md, "Standard interfaces").
  Limits: the valve driver's default travel and overspeed limits (ehs_hardware.safety.
  SafetyLimits: theta_min, theta_max, velocity_max) and the largest hydraulic torque
  Dm * Ps of the nominal model (ehs_runtime/config/model.yaml: 5.8e-5 m^3/rad x 1.0e7 Pa).
  Set them to your rig's, as its board.yaml and model do. The geometry is a sketch.
-->
<robot name="ehs_hra">
  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
    </visual>
  </link>
  <link name="rotor_link">
    <visual>
      <origin xyz="0.1 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.2 0.03 0.02"/></geometry>
    </visual>
  </link>
  <joint name="hra_joint" type="revolute">
    <parent link="base_link"/>
    <child link="rotor_link"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" velocity="20.0" effort="580.0"/>
  </joint>
</robot>
