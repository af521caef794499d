# A five-bar closed-chain parallel robot like the paper's (section 5.1), waist locked: planar, 2 DOF.
# Its geometry is robots/generate_robots.py's assumption (the paper gives only the bar thickness).
# The URDF is the tree of both branches; the loop closes where the two distal bars meet.
name: five_bar
urdf: five_bar.urdf
ee_frame: fingertip
tip_radius_m: 0.008
actuated_joints: [left_base, right_base]
task_axes: [x, y]
loop_closures:
  - {frame_a: left_tip, frame_b: right_tip, axes: [x, y]}
# working mode: both elbows pointing outwards, the end effector in front of the base (+y)
working_mode: {left_base: 2.0, left_elbow: -1.143, right_base: 1.1416, right_elbow: 1.143}
home: {left_base: 2.0, right_base: 1.1416}
