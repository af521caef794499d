"""The log's URDF: names prefixed with the robot's, extension blocks left alone."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from coopgrasp.recording.urdf import prefixed_urdf

URDF = """<robot name="arm">
  <link name="base"/><link name="l1"/><link name="finger_a"/><link name="finger_b"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="fa" type="prismatic"><parent link="l1"/><child link="finger_a"/>
    <limit lower="0" upper="0.01" effort="1" velocity="1"/></joint>
  <joint name="fb" type="prismatic"><parent link="l1"/><child link="finger_b"/>
    <mimic joint="fa" multiplier="1"/><limit lower="0" upper="0.01" effort="1" velocity="1"/></joint>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <gazebo reference="l1"><material>Gazebo/Grey</material></gazebo>
</robot>"""


def test_transmissions_and_gazebo_blocks_are_left_alone() -> None:
    text, joints = prefixed_urdf(URDF, "serial")
    assert joints == [
        ("j1", "revolute", "base", "l1"),
        ("fa", "prismatic", "l1", "finger_a"),
        ("fb", "prismatic", "l1", "finger_b"),
    ]
    root = ET.fromstring(text)
    assert [j.get("name") for j in root.findall("joint")] == ["serial/j1", "serial/fa", "serial/fb"]
    assert {x.get("name") for x in root.findall("link")} == {
        "serial/base",
        "serial/l1",
        "serial/finger_a",
        "serial/finger_b",
    }
    assert root.find("joint/mimic").get("joint") == "serial/fa"
    # the transmission still names the joint as its own package wrote it
    assert root.find("transmission/joint").get("name") == "j1"
