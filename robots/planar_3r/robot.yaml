# A 3-DOF planar serial arm like the paper's (section 5.1): three revolute joints about z. Its link
# lengths and masses are robots/generate_robots.py's assumptions (the paper gives only the bar's
# 9.525 mm thickness).
name: planar_3r
urdf: planar_3r.urdf
ee_frame: fingertip
tip_radius_m: 0.008
tool_axis: [1, 0, 0]          # the last link points into the object
actuated_joints: [joint1, joint2, joint3]
task_axes: [x, y, yaw]        # the fingertip stays perpendicular to the block face
home: {joint1: 0.8, joint2: -1.6, joint3: 0.8}
