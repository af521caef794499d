# Unitree Z1 (6-DOF arm with a one-jaw gripper) from the example-robot-data package, its URDF
# untouched (transmissions, Collada meshes by package://). The gripper is locked closed; the
# tool is a 1 cm sphere beyond the jaws, along the stator's x axis.
name: z1
urdf: package://example-robot-data/robots/z1_description/urdf/z1.urdf
locked_joints: {jointGripper: 0.0}
tool: {parent_link: gripperStator, xyz_m: [0.17, 0, 0], radius_m: 0.01, approach_axis: [1, 0, 0]}
task_axes: [x, y, z, roll, pitch, yaw]
working_mode: {joint2: 1.0, joint3: -1.0}
