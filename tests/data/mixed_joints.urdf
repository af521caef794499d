<?xml version="1.0"?>
<!-- Test robot for the native kinematics: every joint kind it handles (revolute about a
     coordinate and an unaligned axis, prismatic, continuous, fixed), a branch, rotated origins. -->
<robot name="mixed_joints">
  <link name="base"/>
  <link name="l1"/>
  <link name="l2"/>
  <link name="l3"/>
  <link name="l4"/>
  <link name="l5"/>
  <link name="tool"/>
  <link name="b1"/>
  <link name="b2"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="5" velocity="5"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.02" rpy="0.2 -0.1 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="0.2" effort="5" velocity="1"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.1 0.02 0" rpy="0 0.4 0.1"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2" upper="2" effort="5" velocity="5"/>
  </joint>
  <joint name="j4" type="continuous">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0 0.12 0" rpy="0.5 0 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="fixed1" type="fixed">
    <parent link="l4"/><child link="l5"/>
    <origin xyz="0.03 0 0.01" rpy="0 0 1.2"/>
  </joint>
  <joint name="j5" type="prismatic">
    <parent link="l5"/><child link="tool"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 0.6 -0.8"/>
    <limit lower="-0.1" upper="0.1" effort="5" velocity="1"/>
  </joint>
  <joint name="k1" type="revolute">
    <parent link="l1"/><child link="b1"/>
    <origin xyz="-0.05 0.01 0" rpy="0 0 -0.7"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="5" velocity="5"/>
  </joint>
  <joint name="k2" type="continuous">
    <parent link="b1"/><child link="b2"/>
    <origin xyz="0 0 0.08" rpy="0.1 0.2 0.3"/><axis xyz="0.267261 0.534522 0.801784"/>
  </joint>
</robot>
