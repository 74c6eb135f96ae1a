<?xml version="1.0"?>
<!-- arm7: written by scripts/robots/make_arm7.py (this project's own 7-joint arm). -->
<robot name="arm7">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.100"/><mass value="4.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/base.stl" scale="0.01 0.01 0.01"/></geometry></collision>
  </link>
  <joint name="a1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.200" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="100" velocity="2.617994"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0 0 0.080"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link1.stl"/></geometry></collision>
  </link>
  <joint name="a2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.160" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="100" velocity="2.617994"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0 0 0.100"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link2.stl"/></geometry></collision>
  </link>
  <joint name="a3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.200" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="100" velocity="3.141593"/>
  </joint>
  <link name="link3">
    <inertial><origin xyz="0 0 0.100"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link3.stl"/></geometry></collision>
  </link>
  <joint name="a4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="0 0 0.200" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="100" velocity="3.141593"/>
  </joint>
  <link name="link4">
    <inertial><origin xyz="0 0 0.100"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link4.stl"/></geometry></collision>
  </link>
  <joint name="a5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.200" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" effort="100" velocity="3.839724"/>
  </joint>
  <link name="link5">
    <inertial><origin xyz="0 0 0.095"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link5.stl"/></geometry></collision>
  </link>
  <joint name="a6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.190" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" effort="100" velocity="3.839724"/>
  </joint>
  <link name="link6">
    <inertial><origin xyz="0 0 0.040"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link6.stl"/></geometry></collision>
  </link>
  <joint name="a7" type="revolute">
    <parent link="link6"/><child link="link7"/>
    <origin xyz="0 0 0.080" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" effort="100" velocity="4.537856"/>
  </joint>
  <link name="link7">
    <inertial><origin xyz="0 0 0.015"/><mass value="2.0"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/link7.stl"/></geometry></collision>
  </link>
  <joint name="hand_joint" type="fixed"><parent link="link7"/><child link="hand"/>
    <origin xyz="0 0 0.050" rpy="0 0 0"/></joint>
  <link name="hand">
    <inertial><origin xyz="0 0 0.030"/><mass value="0.6"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/hand.obj"/></geometry></collision>
  </link>
  <joint name="finger_joint_left" type="prismatic">
    <parent link="hand"/><child link="finger_left"/>
    <origin xyz="0 0 0.06" rpy="0 0 0.000000"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
  </joint>
  <link name="finger_left">
    <inertial><origin xyz="0 0 0.030"/><mass value="0.05"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/finger.dae"/></geometry></collision>
  </link>
  <joint name="finger_joint_right" type="prismatic">
    <parent link="hand"/><child link="finger_right"/>
    <origin xyz="0 0 0.06" rpy="0 0 3.141593"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="20" velocity="0.2"/>
    <mimic joint="finger_joint_left" multiplier="1" offset="0"/>
  </joint>
  <link name="finger_right">
    <inertial><origin xyz="0 0 0.030"/><mass value="0.05"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://arm7/meshes/finger.dae"/></geometry></collision>
  </link>
  <joint name="tcp_joint" type="fixed"><parent link="hand"/><child link="tcp"/>
    <origin xyz="0 0 0.120" rpy="0 0 0"/></joint>
  <link name="tcp"/>
</robot>
