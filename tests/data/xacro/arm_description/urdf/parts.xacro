<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="arm_link" params="name length:=0.1 *origin">
    <link name="${name}">
      <inertial><mass value="${2.7e3 * pi * r**2 * length}"/>
        <xacro:insert_block name="origin"/>
        <inertia ixx="${1/12.0 * length**2}" iyy="${max(length, 0.1) / 3}" izz="${sqrt(2) * radians(10)}" ixy="0" ixz="0" iyz="0"/></inertial>
    </link>
  </xacro:macro>
</robot>
