"""ROS 2 message definitions (`ros2msg` text) of every type the log uses, dependencies included.

MCAP readers (mcap_ros2, rosbags, Foxglove, Rerun) resolve nested types from the schema text
alone, so each schema carries the full definition of every nested type.
"""

from __future__ import annotations

import re

SEPARATOR = "=" * 80

DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/String": "string data\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
    "geometry_msgs/WrenchStamped": "std_msgs/Header header\ngeometry_msgs/Wrench wrench\n",
    "geometry_msgs/Transform": (
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    ),
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
    ),
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/DiagnosticStatus": (
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\n"
        "diagnostic_msgs/KeyValue[] values\n"
    ),
    "diagnostic_msgs/DiagnosticArray": (
        "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n"
    ),
    # coopgrasp's own: the admittance controller's state of one robot at one tick.
    "coopgrasp_msgs/ControllerState": (
        "# Optimal admittance controller state of one robot (world frame, SI units)\n"
        "std_msgs/Header header\n"
        "float64 force_ref_n      # desired force F_r\n"
        "float64 force_n          # measured force F\n"
        "float64 force_true_n     # true contact force (simulation only, else NaN)\n"
        "float64 force_error_n    # E = F_r - F\n"
        "float64 offset_m         # admittance offset X_r along the approach direction\n"
        "geometry_msgs/Point desired     # X_d\n"
        "geometry_msgs/Point commanded   # X_c = X_d + X_r * approach\n"
        "geometry_msgs/Point actual      # X, the fingertip position\n"
    ),
    "coopgrasp_msgs/LoopTiming": (
        "# One tick of a wall-clock loop (hardware): how it kept its deadline\n"
        "std_msgs/Header header\n"
        "float64 period_s         # from the previous tick's start to this one's\n"
        "float64 lateness_s       # this tick's start after its deadline\n"
        "float64 busy_s           # the work of this tick (sense, control, actuate, record)\n"
        "uint32 skipped_periods   # periods before this tick that had none (missed, not made up)\n"
    ),
    "coopgrasp_msgs/GraspState": (
        "# Finger separation H against the object width W\n"
        "std_msgs/Header header\n"
        "float64 separation_m     # H: distance between the two fingertips along the grasp axis\n"
        "float64 width_m          # W: the object's width along the grasp axis\n"
    ),
}

_TYPE = re.compile(r"^\s*([A-Za-z_][\w]*/[A-Za-z_]\w*)(\[\d*\])?\s+\w+", re.M)


def schema_name(short: str) -> str:
    """'geometry_msgs/Point' -> 'geometry_msgs/msg/Point' (the MCAP schema name)."""
    pkg, name = short.split("/")
    return f"{pkg}/msg/{name}"


def _dependencies(short: str, seen: list[str]) -> None:
    for match in _TYPE.finditer(DEFINITIONS[short]):
        dep = match.group(1)
        if dep not in seen:
            seen.append(dep)
            _dependencies(dep, seen)


def schema_text(short: str) -> str:
    """The full ros2msg schema text of a type: its definition, then every nested type."""
    deps: list[str] = []
    _dependencies(short, deps)
    parts = [DEFINITIONS[short]]
    for dep in deps:
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{DEFINITIONS[dep]}")
    return "\n".join(parts)
