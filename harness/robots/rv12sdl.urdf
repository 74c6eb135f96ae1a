<?xml version="1.0"?>
<!--
  Mitsubishi RV-12SDL, simulation model.
  Link chain (joint origins, axes, speed limits): RV-13FRL proxy from Mitsubishi's ROS 2 description,
  joint ranges: the paper's RV-12SDL ranges (Lindner & Milecki 2022, section 2.3.1). See
  ../shared/notes/robot-sensor-protocol.md section 1. This is a substitution, not RV-12SDL data.
  Zero pose: arm straight up. Home (0, 0, 90, 0, 90, 0) deg: forearm horizontal, tool pointing down.
  Colliders are simple convex proxies (capsules, boxes, cylinders) sized like the real arm.
  Units: metres, radians, kilograms, rad/s.
  Link "tcp": tool centre point, 0.10 m beyond the flange (front face of the sensor head).
-->
<robot name="rv12sdl">
  <link name="base_link">
    <inertial><origin xyz="0 0 0.1"/><mass value="60"/><inertia ixx="1.2" iyy="1.2" izz="0.8" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="base"><origin xyz="0 0 0.11"/><geometry><cylinder radius="0.16" length="0.22"/></geometry></collision>
  </link>
  <link name="link1">
    <inertial><origin xyz="0.04 0 0.33"/><mass value="30"/><inertia ixx="0.6" iyy="0.6" izz="0.4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="shoulder"><origin xyz="0.04 0 0.34"/><geometry><box size="0.30 0.26 0.24"/></geometry></collision>
  </link>
  <link name="link2">
    <inertial><origin xyz="0 0 0.28"/><mass value="20"/><inertia ixx="0.6" iyy="0.6" izz="0.08" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="upper_arm"><origin xyz="0 0 0.2825"/><geometry><capsule radius="0.085" length="0.565"/></geometry></collision>
  </link>
  <link name="link3">
    <inertial><origin xyz="-0.03 0 0.03"/><mass value="10"/><inertia ixx="0.08" iyy="0.08" izz="0.06" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="elbow"><origin xyz="-0.035 0 0.04"/><geometry><box size="0.17 0.16 0.18"/></geometry></collision>
  </link>
  <link name="link4">
    <inertial><origin xyz="0 0 0.33"/><mass value="8"/><inertia ixx="0.3" iyy="0.3" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="forearm"><origin xyz="0 0 0.33"/><geometry><capsule radius="0.06" length="0.50"/></geometry></collision>
  </link>
  <link name="link5">
    <inertial><origin xyz="0 0 0.02"/><mass value="3"/><inertia ixx="0.01" iyy="0.01" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="wrist"><origin xyz="0 0 0.02"/><geometry><cylinder radius="0.05" length="0.12"/></geometry></collision>
  </link>
  <link name="link6">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.8"/><inertia ixx="0.002" iyy="0.002" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="sensor_head"><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.045" length="0.10"/></geometry></collision>
  </link>
  <link name="tcp"/>

  <joint name="j1" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="1000" velocity="4.08407"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.13 0 0.45" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.74533" upper="2.26893" effort="1000" velocity="2.86234"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0 0 0.565" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.26893" upper="2.79253" effort="600" velocity="3.82227"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="-0.065 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.79253" upper="2.79253" effort="200" velocity="6.54498"/>
  </joint>
  <joint name="j5" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.69" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.09440" upper="2.09440" effort="200" velocity="6.54498"/>
  </joint>
  <joint name="j6" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.097" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.28319" upper="6.28319" effort="100" velocity="12.56637"/>
  </joint>
  <joint name="tool" type="fixed">
    <parent link="link6"/><child link="tcp"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
</robot>
