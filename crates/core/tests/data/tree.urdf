<?xml version="1.0"?>
<!-- A branched test robot: two arms on a torso, fixed joints inside and at the
     tips, unaligned axes, rotated inertial frames and a continuous joint. -->
<robot name="tree">
  <link name="base"/>
  <joint name="torso_yaw" type="revolute">
    <parent link="base"/><child link="torso"/>
    <origin xyz="0.05 -0.02 0.3" rpy="0.1 -0.2 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="100" velocity="3"/>
  </joint>
  <link name="torso">
    <inertial><origin xyz="0.01 0.0 0.2" rpy="0.3 0.1 -0.4"/><mass value="5.0"/>
      <inertia ixx="0.20" ixy="0.01" ixz="-0.02" iyy="0.15" iyz="0.005" izz="0.08"/></inertial>
  </link>
  <joint name="left_mount" type="fixed">
    <parent link="torso"/><child link="left_plate"/>
    <origin xyz="0 0.2 0.4" rpy="0.5 0 0"/>
  </joint>
  <link name="left_plate">
    <inertial><origin xyz="0 0.02 0" rpy="0 0 0"/><mass value="0.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="left_shoulder" type="revolute">
    <parent link="left_plate"/><child link="left_upper"/>
    <origin xyz="0 0.05 0" rpy="0 0 0"/>
    <axis xyz="0.3 0.8 -0.2"/>
    <limit lower="-3" upper="3" effort="50" velocity="4"/>
    <dynamics damping="0.2" friction="0.5"/>
  </joint>
  <link name="left_upper">
    <inertial><origin xyz="0 0 -0.15" rpy="0 0.2 0"/><mass value="2.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.003"/></inertial>
  </link>
  <joint name="left_elbow" type="continuous">
    <parent link="left_upper"/><child link="left_fore"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0.7"/>
    <axis xyz="1 0 0"/>
  </joint>
  <link name="left_fore">
    <inertial><origin xyz="0 0 -0.12" rpy="0 0 0"/><mass value="1.2"/>
      <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial>
  </link>
  <joint name="left_tip" type="fixed">
    <parent link="left_fore"/><child link="left_hand"/>
    <origin xyz="0 0.01 -0.25" rpy="0 0 0"/>
  </joint>
  <link name="left_hand"/>
  <joint name="right_shoulder" type="revolute">
    <parent link="torso"/><child link="right_upper"/>
    <origin xyz="0 -0.25 0.4" rpy="-0.4 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="50" velocity="4"/>
  </joint>
  <link name="right_upper">
    <inertial><origin xyz="0.01 0 -0.14" rpy="0 0 0"/><mass value="1.9"/>
      <inertia ixx="0.021" ixy="0" ixz="0.001" iyy="0.02" iyz="0" izz="0.003"/></inertial>
  </link>
  <joint name="right_elbow" type="revolute">
    <parent link="right_upper"/><child link="right_fore"/>
    <origin xyz="0 0 -0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="30" velocity="4"/>
  </joint>
  <link name="right_fore">
    <inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="1.0"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.0015"/></inertial>
  </link>
  <exorehab end_effector="left_hand">
    <drive joint="left_shoulder" gear_ratio="100" armature="0.05" stribeck_torque="0.8" stribeck_velocity="0.05"/>
  </exorehab>
</robot>
