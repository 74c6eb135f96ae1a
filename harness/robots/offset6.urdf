<?xml version="1.0"?>
<!--
  A second, deliberately different 6-DOF arm used to prove that the robot is data, not code:
  a lateral (y) shoulder offset, a taller base, shorter upper arm, longer forearm, a tool frame
  given with a non-trivial rpy, an intermediate fixed link, and joint names/limits of its own.
  Not a real product. Units: metres, radians, kilograms, rad/s.
-->
<robot name="offset6">
  <link name="world_base">
    <inertial><origin xyz="0 0 0.1"/><mass value="50"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.15"/><geometry><cylinder radius="0.15" length="0.30"/></geometry></collision>
  </link>
  <link name="pedestal">
    <inertial><origin xyz="0 0 0.05"/><mass value="10"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.05"/><geometry><box size="0.25 0.25 0.10"/></geometry></collision>
  </link>
  <link name="turret">
    <inertial><origin xyz="0 0.05 0.2"/><mass value="20"/><inertia ixx="0.4" iyy="0.4" izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0.05 0.2"/><geometry><box size="0.24 0.30 0.24"/></geometry></collision>
  </link>
  <link name="upper">
    <inertial><origin xyz="0 0 0.25"/><mass value="15"/><inertia ixx="0.4" iyy="0.4" izz="0.05" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.25"/><geometry><capsule radius="0.07" length="0.50"/></geometry></collision>
  </link>
  <link name="fore">
    <inertial><origin xyz="0.3 0 0"/><mass value="8"/><inertia ixx="0.02" iyy="0.3" izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.3 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.055" length="0.55"/></geometry></collision>
  </link>
  <link name="wrist1">
    <inertial><origin xyz="0 0 0"/><mass value="2"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <link name="wrist2">
    <inertial><origin xyz="0.03 0 0"/><mass value="1.5"/><inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.04 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.045" length="0.08"/></geometry></collision>
  </link>
  <link name="flange">
    <inertial><origin xyz="0.03 0 0"/><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.04 0 0" rpy="0 1.5707963 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry></collision>
  </link>
  <link name="tool_tip"/>

  <joint name="mount" type="fixed">
    <parent link="world_base"/><child link="pedestal"/><origin xyz="0 0 0.30"/>
  </joint>
  <joint name="a1" type="revolute">
    <parent link="pedestal"/><child link="turret"/><origin xyz="0 0 0.10"/><axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="1000" velocity="3.0"/>
  </joint>
  <joint name="a2" type="revolute">
    <parent link="turret"/><child link="upper"/><origin xyz="0.10 0.12 0.30"/><axis xyz="0 1 0"/>
    <limit lower="-1.6" upper="2.2" effort="1000" velocity="2.5"/>
  </joint>
  <joint name="a3" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0 -0.12 0.50"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="500" velocity="3.0"/>
  </joint>
  <joint name="a4" type="revolute">
    <parent link="fore"/><child link="wrist1"/><origin xyz="0.62 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="100" velocity="5.0"/>
  </joint>
  <joint name="a5" type="revolute">
    <parent link="wrist1"/><child link="wrist2"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="100" velocity="5.0"/>
  </joint>
  <joint name="a6" type="revolute">
    <parent link="wrist2"/><child link="flange"/><origin xyz="0.08 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-6.0" upper="6.0" effort="50" velocity="8.0"/>
  </joint>
  <joint name="tip" type="fixed">
    <parent link="flange"/><child link="tool_tip"/><origin xyz="0.09 0 0" rpy="0 0 0"/>
  </joint>
</robot>
