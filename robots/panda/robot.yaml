# Franka Emika Panda (7-DOF arm and its two-finger hand) from the example-robot-data package,
# its URDF untouched (Collada visual meshes by package://). The right finger is a mimic of the
# left one (panda_finger_joint2 follows panda_finger_joint1): the tip is a sphere on the right
# finger's end, so the mimic joint carries the contact. The finger joint is actuated, the IK
# uses it with the arm's seven.
name: panda
urdf: package://example-robot-data/robots/panda_description/urdf/panda.urdf
tool: {parent_link: panda_rightfinger, xyz_m: [0, 0, 0.065], radius_m: 0.01, approach_axis: [0, 0, 1]}
task_axes: [x, y, z, roll, pitch, yaw]
# the "ready" pose, fingers half open: the IK branch home and the targets are solved in
working_mode:
  panda_joint2: -0.785
  panda_joint4: -2.356
  panda_joint6: 1.571
  panda_joint7: 0.785
  panda_finger_joint1: 0.03
# the IK stays 5 mm (5 mrad) inside the URDF limits: the finger's travel is only 40 mm
limits: {joint_margin_rad: 0.005}
