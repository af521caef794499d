<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="arm">
  <xacro:arg name="prefix" default="left_"/>
  <xacro:arg name="use_tip" default="true"/>
  <xacro:property name="prefix" value="$(arg prefix)"/>
  <xacro:property name="r" value="0.02"/>
  <xacro:property name="dims" value="${xacro.load_yaml('../config/dims.yaml')}"/>
  <xacro:property name="table" value="${dict(a=1, b=[1, 2, 3])}"/>
  <xacro:property name="names" value="${['x', 'y'] + list(('z',))}"/>
  <xacro:include filename="$(dirname)/parts.xacro"/>
  <xacro:include filename="$(find arm_description)/urdf/parts.xacro" ns="p"/>
  <link name="${prefix}base"/>
  <xacro:arm_link name="${prefix}upper" length="${dims['link']['length']}">
    <origin xyz="0 0 ${dims.link.length / 2}" rpy="0 ${-pi/2} ${math.atan2(1, 1)}"/>
  </xacro:arm_link>
  <xacro:p.arm_link name="${prefix}lower">
    <origin xyz="${' '.join([str(v) for v in [0, 0, 1]]) if False else '0 0 1'}"/>
  </xacro:p.arm_link>
  <xacro:if value="$(arg use_tip)">
    <link name="${prefix + 'tip'}"/>
  </xacro:if>
  <xacro:unless value="${len(names) == 3 and 'z' in names}">
    <link name="never"/>
  </xacro:unless>
  <joint name="${dims.joints[0]}" type="revolute">
    <parent link="${prefix}base"/><child link="${prefix}upper"/>
    <axis xyz="0 0 1"/>
    <limit lower="${-dims.angle}" upper="${dims.angle}" effort="${table['b'][-1] * 2}" velocity="${python.abs(-3) if table['a'] == 1 else 0}"/>
  </joint>
  <joint name="${dims.joints[1]}" type="fixed">
    <parent link="${prefix}upper"/><child link="${prefix}lower"/>
    <origin xyz="${'%.3f' % r} 0 ${round(1/3, 4)}" rpy="$(eval 0.5 * 2)  0 0"/>
  </joint>
  <link name="${prefix.upper().replace('_', '-')}x${int('7') // 2 % 5}${'yes' if 3 > 2 >= 2 else 'no'}${python.sorted([3, 1, 2])[0]}${python.sum(python.range(4))}${min(names)}"/>
</robot>
