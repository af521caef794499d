<?xml version="1.0"?>
<robot name="five_bar">
  <material name="grey"><color rgba="0.7 0.7 0.72 1"/></material>
  <material name="blue"><color rgba="0.35 0.5 0.8 1"/></material>
  <material name="dark"><color rgba="0.2 0.2 0.22 1"/></material>
  <material name="silicone"><color rgba="0.95 0.55 0.3 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.02"/>
      <mass value="0.8"/>
      <inertia ixx="0.000273333" ixy="0" ixz="0" iyy="0.00181333" iyz="0" izz="0.00187333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.029525000000000003"/>
      <geometry><box size="0.16 0.05 0.04"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <link name="left_proximal">
    <inertial>
      <origin xyz="0.05 0 0"/>
      <mass value="0.051435"/>
      <inertia ixx="2.10337e-06" ixy="0" ixz="0" iyy="4.32514e-05" iyz="0" izz="4.4577e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0"/>
      <geometry><box size="0.1 0.02 0.009525"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.0375 0 0"/>
      <geometry><box size="0.075 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="left_distal">
    <inertial>
      <origin xyz="0.07 0 0"/>
      <mass value="0.072009"/>
      <inertia ixx="2.94472e-06" ixy="0" ixz="0" iyy="0.000118159" iyz="0" izz="0.000120015"/>
    </inertial>
    <visual>
      <origin xyz="0.07 0 0"/>
      <geometry><box size="0.14 0.02 0.009525"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.0575 0 0"/>
      <geometry><box size="0.115 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="right_proximal">
    <inertial>
      <origin xyz="0.05 0 0"/>
      <mass value="0.051435"/>
      <inertia ixx="2.10337e-06" ixy="0" ixz="0" iyy="4.32514e-05" iyz="0" izz="4.4577e-05"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0"/>
      <geometry><box size="0.1 0.02 0.009525"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.0375 0 0"/>
      <geometry><box size="0.075 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <link name="right_distal">
    <inertial>
      <origin xyz="0.07 0 0"/>
      <mass value="0.072009"/>
      <inertia ixx="2.94472e-06" ixy="0" ixz="0" iyy="0.000118159" iyz="0" izz="0.000120015"/>
    </inertial>
    <visual>
      <origin xyz="0.07 0 0"/>
      <geometry><box size="0.14 0.02 0.009525"/></geometry>
      <material name="blue"/>
    </visual>
    <collision>
      <origin xyz="0.0575 0 0"/>
      <geometry><box size="0.115 0.02 0.009525"/></geometry>
    </collision>
  </link>
  <joint name="left_base" type="revolute">
    <parent link="base_link"/>
    <child link="left_proximal"/>
    <origin xyz="-0.05 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="left_elbow" type="revolute">
    <parent link="left_proximal"/>
    <child link="left_distal"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="right_base" type="revolute">
    <parent link="base_link"/>
    <child link="right_proximal"/>
    <origin xyz="0.05 0 0.012"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <joint name="right_elbow" type="revolute">
    <parent link="right_proximal"/>
    <child link="right_distal"/>
    <origin xyz="0.1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="2.0" velocity="4.0"/>
    <dynamics damping="0.002" friction="0.0"/>
  </joint>
  <link name="left_tip">
    <inertial>
      <mass value="1e-5"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
  </link>
  <joint name="left_tip_joint" type="fixed">
    <parent link="left_distal"/>
    <child link="left_tip"/>
    <origin xyz="0.14 0 0"/>
  </joint>
  <link name="right_tip">
    <inertial>
      <mass value="1e-5"/>
      <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-12" iyz="0" izz="1e-12"/>
    </inertial>
  </link>
  <joint name="right_tip_joint" type="fixed">
    <parent link="right_distal"/>
    <child link="right_tip"/>
    <origin xyz="0.14 0 0"/>
  </joint>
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
  <joint name="fingertip_joint" type="fixed">
    <parent link="left_tip"/>
    <child link="fingertip"/>
    <origin xyz="0 0 0.006"/>
  </joint>
</robot>
