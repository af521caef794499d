# The Open Dynamic Robot Initiative's FingerEdu (a 3-DOF finger hanging from its frame) from the
# example-robot-data package, its URDF untouched. Its finger_tip_link has no collision shape:
# the tool puts an 18 mm ball there, on which the force is sensed (wider than the lower link,
# so the link stays clear of the block).
name: finger_edu
urdf: package://example-robot-data/robots/finger_edu_description/robots/finger_edu.urdf
tool: {parent_link: finger_tip_link, radius_m: 0.018, approach_axis: [0, 0, -1]}
task_axes: [x, y, z]
# knuckle bent back, the lower link leaning away from the block: the IK branch home and the
# targets are solved in (bent forward, 0.6 / -1.2, the lower link touches the block unsensed)
working_mode: {finger_upper_to_middle_joint: -0.3, finger_middle_to_lower_joint: 1.3}
