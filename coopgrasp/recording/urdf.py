"""URDF text for the log: every link and joint name of a robot prefixed with the robot's name."""

from __future__ import annotations

import xml.etree.ElementTree as ET


def prefixed_urdf(urdf_text: str, prefix: str) -> tuple[str, list[tuple[str, str, str, str]]]:
    """The URDF with every link and joint name prefixed `<prefix>/`, and its joints as
    (name, type, parent link, child link), unprefixed."""
    root = ET.fromstring(urdf_text)
    joints = []
    # the robot's own joints and links only: <transmission> and <gazebo> blocks hold <joint>
    # elements of their own (with no parent or child), which are not the tree
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        joints.append((j.get("name"), j.get("type"), parent.get("link"), child.get("link")))
        j.set("name", f"{prefix}/{j.get('name')}")
        parent.set("link", f"{prefix}/{parent.get('link')}")
        child.set("link", f"{prefix}/{child.get('link')}")
    for link in root.findall("link"):
        link.set("name", f"{prefix}/{link.get('name')}")
    for mimic in root.findall("joint/mimic"):
        mimic.set("joint", f"{prefix}/{mimic.get('joint')}")
    return ET.tostring(root, encoding="unicode"), joints
