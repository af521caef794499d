<?xml version="1.0"?>
<robot name="planar_3r">
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="blue"><color rgba="0.35 0.5 0.8 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="silicone"><color rgba="0.95 0.55 0.3 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.02"/>
      <mass value="0.5"/>
      <inertia ixx="0.000216667" ixy="0" ixz="0" iyy="0.000216667" iyz="0" izz="0.0003"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.029525000000000003"/>
      <geometry><box size="0.06 0.06 0.04"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.075 0 0"/>
      <mass value="0.0771525"/>
      <inertia ixx="3.15506e-06" ixy="0" ixz="0" iyy="0.000145244" iyz="0" izz="0.000147233"/>
    </inertial>
    <visual>
      <origin xyz="0.075 0 0"/>
      <geometry><box size="0.15 0.02 0.009525"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.0625 0 0"/>
      <geometry><box size="0.125 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.06 0 0"/>
      <mass value="0.061722"/>
      <inertia ixx="2.52405e-06" ixy="0" ixz="0" iyy="7.4533e-05" iyz="0" izz="7.61238e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.06 0 0"/>
      <geometry><box size="0.12 0.02 0.009525"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.0475 0 0"/>
      <geometry><box size="0.095 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.035 0 0"/>
      <mass value="0.0360045"/>
      <inertia ixx="1.47236e-06" ixy="0" ixz="0" iyy="1.4974e-05" iyz="0" izz="1.5902e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.035 0 0"/>
      <geometry><box size="0.07 0.02 0.009525"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.0225 0 0"/>
      <geometry><box size="0.045 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="fingertip">
    <inertial>
      <mass value="0.01"/>
      <inertia ixx="2.56e-07" ixy="0" ixz="0" iyy="2.56e-07" iyz="0" izz="2.56e-07"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.008"/></geometry>
      <material name="silicone"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.008"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.15 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.12 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="fingertip_joint" type="fixed">
    <parent link="link3"/>
    <child link="fingertip"/>
    <origin xyz="0.07 0 0"/>
  </joint>
</robot>
