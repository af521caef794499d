# Universal Robots UR5 (6-DOF industrial arm) from the example-robot-data package, its URDF
# untouched (transmissions, Gazebo blocks, Collada visual meshes by package://). It has no
# fingertip: the tool is a 1 cm sphere 4 cm out of the flange (tool0), pushing along tool0's z.
name: ur5
urdf: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
tool: {parent_link: tool0, xyz_m: [0, 0, 0.04], radius_m: 0.01, approach_axis: [0, 0, 1]}
task_axes: [x, y, z, roll, pitch, yaw]
# elbow up, wrist down: the branch of the IK that home and every target are solved in
working_mode: {shoulder_lift_joint: -1.0, elbow_joint: 1.8, wrist_1_joint: -0.8, wrist_2_joint: 1.57}
ik_tolerance_m: 1.0e-9
