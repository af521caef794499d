"""The log's topic names and message types: one module for the writer, the reader and replay."""

from __future__ import annotations

CONTROLLER_STATE = "coopgrasp_msgs/ControllerState"
WRENCH = "geometry_msgs/WrenchStamped"
POSE = "geometry_msgs/PoseStamped"
GRASP = "coopgrasp_msgs/GraspState"
DIAGNOSTICS = "diagnostic_msgs/DiagnosticArray"
JOINT_STATE = "sensor_msgs/JointState"
TF = "tf2_msgs/TFMessage"
LOOP_TIMING = "coopgrasp_msgs/LoopTiming"
STRING = "std_msgs/String"
WORLD = {"header": {"frame_id": "world"}}

EVENTS = "/events"  # DiagnosticArray, one status per event
TF_TOPIC = "/tf"  # TFMessage: the movable joints of every robot
TF_STATIC = "/tf_static"  # TFMessage: world -> each base, and fixed joints
OBJECT_POSE = "/object/pose"  # PoseStamped: the object's true pose (simulation)
GRASP_TOPIC = "/grasp"  # GraspState: H against W
LOOP_TIMING_TOPIC = "/loop/timing"  # LoopTiming (wall-clock runs)
#: per robot, /<robot>/contact_true: WrenchStamped of its tool's true contact with the object
#: (simulation): force.z the normal (compressive) force, force.x the friction force's magnitude
CONTACT_LEAF = "contact_true"


def robot_topic(robot: str, leaf: str) -> str:
    """A robot's topic, e.g. robot_topic('serial', 'force') -> '/serial/force'."""
    return f"/{robot}/{leaf}"


def robot_of(topic: str) -> str:
    """The robot a per-robot topic belongs to ('/serial/force' -> 'serial')."""
    return topic.split("/")[1]
