"""Robot folders: valid URDFs, the same model in Pinocchio and pybullet, located spec errors."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_robot_spec
from coopgrasp.core.errors import BuildError
from coopgrasp.robots.model import load_robot_model, resolved_urdf_text
from tests.conftest import ROOT

ROBOTS = ["planar_3r", "five_bar"]


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_passes_check_urdf(name: str) -> None:
    tool = shutil.which("check_urdf")
    if tool is None:
        pytest.skip("check_urdf (Debian liburdfdom-tools) is not installed; .ci/run installs it")
    proc = subprocess.run(
        [tool, str(ROOT / "robots" / name / f"{name}.urdf")], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Successfully Parsed XML" in proc.stdout


@pytest.mark.parametrize("name", ROBOTS)
def test_pinocchio_and_pybullet_agree_on_joints_limits_and_masses(name: str) -> None:
    import pinocchio as pin
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    spec = load_robot_spec(ROOT / "robots" / name / "robot.yaml").model
    rm = load_robot_model(spec)
    model = rm.model
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        body = client.loadURDF(str(rm.urdf_path), useFixedBase=True)
        infos = [client.getJointInfo(body, j) for j in range(client.getNumJoints(body))]
        movable = [i for i in infos if i[2] != pybullet.JOINT_FIXED]
        assert len(movable) == model.nq
        for info in movable:
            jname = info[1].decode()
            jid = model.getJointId(jname)
            q = model.joints[jid].idx_q
            assert info[8] == pytest.approx(model.lowerPositionLimit[q])
            assert info[9] == pytest.approx(model.upperPositionLimit[q])
            assert info[10] == pytest.approx(model.effortLimit[q])
            assert info[11] == pytest.approx(model.velocityLimit[q])
        # total mass: pybullet per link (base + every link) vs Pinocchio's bodies
        bullet_mass = sum(
            client.getDynamicsInfo(body, j)[0] for j in range(-1, client.getNumJoints(body))
        )
        data = model.createData()
        pin.computeTotalMass(model, data)
        assert bullet_mass == pytest.approx(data.mass[0], rel=1e-9)
    finally:
        client.disconnect()


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        (
            "ee_frame",
            "fingertop",
            "ee_frame: frame 'fingertop' is not in planar_3r.urdf (did you mean 'fingertip'?); it has: universe, base_link",
        ),
        (
            "actuated_joints",
            "[joint1, joint2, joint4]",
            "actuated_joints[2]: joint 'joint4' is not in planar_3r.urdf (did you mean 'joint3'?); it has: joint1, joint2, joint3",
        ),
        ("urdf", "missing.urdf", "urdf: URDF file not found:"),
    ],
)
def test_robot_yaml_mistakes_are_located_and_list_what_exists(
    write, registries, key, value, fragment
) -> None:
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build

    src = ROOT / "robots" / "planar_3r"
    text = (src / "robot.yaml").read_text()
    lines = [
        f"{key}: {value}" if line.startswith(f"{key}:") else line for line in text.splitlines()
    ]
    robot = write("robot/robot.yaml", "\n".join(lines) + "\n")
    shutil.copy(src / "planar_3r.urdf", robot.parent / "planar_3r.urdf")
    exp = write(
        "exp.yaml",
        """
        name: wrong
        duration_s: 0.1
        backend: {type: ideal}
        object: {position_m: [0, 0, 0]}
        robots:
          arm:
            spec: robot/robot.yaml
            approach_axis: [1, 0, 0]
            controller: {type: optimal_admittance, gamma: 0.001}
            trajectory: {type: waypoints, points: [{t_s: 0, at: start}]}
        """,
    )
    loaded = load_experiment(exp, registries)
    with pytest.raises(ConfigError) as info:
        build(loaded, registries)
    (problem,) = info.value.problems
    assert problem.location.file == str(robot.resolve())
    line_no = next(i for i, line in enumerate(lines, 1) if line.startswith(f"{key}:"))
    assert problem.location.line == line_no
    assert fragment in str(problem), str(problem)


def test_a_passive_joint_without_closure_is_refused() -> None:
    spec = load_robot_spec(ROOT / "robots" / "five_bar" / "robot.yaml").model
    broken = spec.model_copy(update={"loop_closures": []})
    with pytest.raises(BuildError, match="not actuated and no loop closure"):
        load_robot_model(broken, ("robots", "x", "spec"))


def test_package_uris_resolve_through_the_search_path(tmp_path) -> None:
    pkg = tmp_path / "share" / "my_arm" / "meshes"
    pkg.mkdir(parents=True)
    (pkg / "link.stl").write_text("solid x\nendsolid x\n")
    urdf = tmp_path / "arm.urdf"
    text = '<robot name="a"><link name="l"><visual><geometry><mesh filename="package://my_arm/meshes/link.stl"/></geometry></visual></link></robot>'
    out = resolved_urdf_text(text, urdf, [tmp_path / "share"])
    assert f'filename="{(pkg / "link.stl").resolve()}"' in out
    with pytest.raises(BuildError) as err:
        resolved_urdf_text(text, urdf, [tmp_path / "elsewhere"], ("spec",))
    # a missing mesh names the URI and every root searched, and says how to fix it
    assert "package://my_arm/meshes/link.stl" in err.value.message
    assert str(tmp_path / "elsewhere") in err.value.message
    assert str(tmp_path) in err.value.message  # the URDF's folder is searched too
    assert "package_dirs" in err.value.message
    assert err.value.path == ("spec", "package_dirs")


_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="wheel">
  <xacro:arg name="radius" default="0.05"/>
  <xacro:property name="r" value="$(arg radius)"/>
  <link name="base"/>
  <link name="wheel">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><sphere radius="${r}"/></geometry></collision>
  </link>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="wheel"/><axis xyz="0 0 1"/>
    <limit effort="2" velocity="10"/>
  </joint>
</robot>
"""


def test_xacro_with_a_continuous_joint_loads(tmp_path) -> None:
    (tmp_path / "wheel.urdf.xacro").write_text(_XACRO)
    (tmp_path / "robot.yaml").write_text(
        "urdf: wheel.urdf.xacro\nxacro_args: {radius: '0.07'}\nee_frame: wheel\n"
    )
    rm = load_robot_model(load_robot_spec(tmp_path / "robot.yaml").model)
    assert rm.joint_names == ["spin"] and rm.model.nq == 1  # an angle, not cos/sin
    assert rm.urdf_lower[0] < -1e5 and rm.urdf_upper[0] > 1e5  # unbounded
    assert rm.effort[0] == 2 and rm.velocity[0] == 10  # the URDF's limits
    assert 'radius="0.07"' in rm.urdf_text  # the argument reached the expansion
    assert 'type="continuous"' in rm.urdf_text  # pybullet reads it as written


def test_a_broken_xacro_is_a_located_error(tmp_path) -> None:
    (tmp_path / "bad.xacro").write_text(_XACRO.replace("$(arg radius)", "$(arg nope)"))
    (tmp_path / "robot.yaml").write_text("urdf: bad.xacro\nee_frame: wheel\n")
    with pytest.raises(BuildError) as err:
        load_robot_model(load_robot_spec(tmp_path / "robot.yaml").model)
    assert err.value.path == ("urdf",) and "cannot expand" in err.value.message
