"""A robot that is not one of ours, added by YAML alone: URDF with package:// meshes."""

from __future__ import annotations

import struct
import textwrap

import numpy as np

from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run


def _binary_stl_box(path, size: float) -> None:
    """A closed box mesh as a binary STL (12 triangles)."""
    h = size / 2
    v = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    faces = [
        (0, 1, 3),
        (0, 3, 2),
        (4, 6, 7),
        (4, 7, 5),
        (0, 4, 5),
        (0, 5, 1),
        (2, 3, 7),
        (2, 7, 6),
        (0, 2, 6),
        (0, 6, 4),
        (1, 5, 7),
        (1, 7, 3),
    ]
    data = bytearray(b"\0" * 80 + struct.pack("<I", len(faces)))
    for a, b, c in faces:
        n = np.cross(v[b] - v[a], v[c] - v[a])
        n = n / np.linalg.norm(n)
        data += struct.pack("<12fH", *n, *v[a], *v[b], *v[c], 0)
    path.write_bytes(bytes(data))


URDF = """<?xml version="1.0"?>
<robot name="two_link_demo">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>
  <link name="upper">
    <inertial><origin xyz="0.1 0 0"/><mass value="0.2"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><geometry><mesh filename="package://demo_arm_description/meshes/block.stl" scale="1 1 1"/></geometry></visual>
    <collision><geometry><mesh filename="package://demo_arm_description/meshes/block.stl"/></geometry></collision>
  </link>
  <link name="lower">
    <inertial><origin xyz="0.1 0 0"/><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><geometry><mesh filename="package://demo_arm_description/meshes/block.stl"/></geometry></visual>
  </link>
  <link name="tool"><inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="5" velocity="3"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="5" velocity="3"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="lower"/><child link="tool"/><origin xyz="0.2 0 0"/></joint>
</robot>
"""


def test_a_foreign_robot_runs_from_yaml_only(tmp_path, registries) -> None:
    share = tmp_path / "ws" / "share"
    meshes = share / "demo_arm_description" / "meshes"
    meshes.mkdir(parents=True)
    _binary_stl_box(meshes / "block.stl", 0.02)
    urdf_dir = share / "demo_arm_description" / "urdf"
    urdf_dir.mkdir()
    (urdf_dir / "demo.urdf").write_text(URDF)
    lab = tmp_path / "lab"
    lab.mkdir()
    (lab / "robot.yaml").write_text(
        textwrap.dedent(
            """
        name: two_link_demo
        urdf: ../ws/share/demo_arm_description/urdf/demo.urdf
        package_dirs: [../ws/share]
        ee_frame: tool
        actuated_joints: [shoulder, elbow]
        task_axes: [x, y]
        home: {shoulder: 0.5, elbow: -1.0}
        """
        )
    )
    (lab / "exp.yaml").write_text(
        textwrap.dedent(
            """
        name: foreign
        duration_s: 0.05
        backend: {type: ideal, object_fixed: true}
        object: {position_m: [0.5, 0.0, 0.0]}
        robots:
          demo:
            spec: robot.yaml
            approach_axis: [1, 0, 0]
            controller: {type: optimal_admittance, gamma: 0.001}
            motion: {type: kinematic}
            trajectory:
              type: waypoints
              points: [{t_s: 0, at: start}, {t_s: 0.05, position_m: [0.36, 0.05, 0.0]}]
        """
        )
    )
    loaded = load_experiment(lab / "exp.yaml", registries)
    runtime = build(loaded, registries)
    urdf_text = runtime.attachments["demo.urdf"].decode()
    assert str((meshes / "block.stl").resolve()) in urdf_text and "package://" not in urdf_text
    result = run(runtime)
    assert result.status == "completed"
    h = runtime.history
    # the end effector started at FK(home) and followed X_d through IK -> FK
    l1 = l2 = 0.2
    home = np.array([l1 * np.cos(0.5) + l2 * np.cos(-0.5), l1 * np.sin(0.5) + l2 * np.sin(-0.5), 0])
    assert np.allclose(h.x[0, 0], home, atol=1e-12)
    assert np.allclose(h.x[-1, 0], h.x_c[-2, 0], atol=1e-8)

    # and the resolved URDF (meshes found through the package path) loads in pybullet
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    resolved = tmp_path / "resolved.urdf"
    resolved.write_text(urdf_text)
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(str(resolved), useFixedBase=True)
        shapes = client.getCollisionShapeData(body, 0)
        assert shapes and shapes[0][2] == pybullet.GEOM_MESH
    finally:
        client.disconnect()
