"""`validate` checks what `robot check` checks (reach along the path, start pose), and warns
about millimetres in metre fields and a fingertip hidden inside its parent link."""

from __future__ import annotations

import pytest

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.robot_checks import (
    MILLIMETRES_LOOK_M,
    hidden_tip_warnings,
    millimetre_warnings,
)
from tests.conftest import ROOT

STABLE = ROOT / "experiments" / "stable_grasp.yaml"
SHIPPED = [
    p
    for p in sorted((ROOT / "experiments").glob("*.yaml"))
    + sorted((ROOT / "tests" / "data" / "wild").glob("*.yaml"))
    if "\naxes:" not in p.read_text()  # sweeps: their points are experiments
]


def _load(path, *overrides: str):
    registries = default_registries(plugins=False)
    return load_experiment(path, registries, list(overrides)), registries


def test_a_base_that_moves_the_path_out_of_reach_fails_validate_and_robot_check(cli) -> None:
    # the outsider's case: validate said ok, the run safe-stopped on joint.velocity
    moved = "robots.serial.base.position_m=[1.0,0.25,0.1]"
    proc = cli("validate", STABLE, "--set", moved)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "stable_grasp.yaml:" in proc.stderr
    assert "error: robots.serial.trajectory: X_d is out of reach at " in proc.stderr
    assert "joint1 at its lower limit" in proc.stderr and "Traceback" not in proc.stderr
    proc = cli("robot", "check", STABLE, "--set", moved)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "serial: UNREACHABLE at" in proc.stdout
    assert "parallel: every sample reachable" in proc.stdout


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_no_shipped_experiment_looks_like_millimetres(path) -> None:
    loaded, _ = _load(path)
    assert millimetre_warnings(loaded) == []


@pytest.mark.parametrize(
    ("override", "where"),
    [
        ("robots.serial.base.position_m=[303.11,271.52,100]", "robots.serial.base.position_m"),
        ("object.position_m=[0.0,250.0,100.0]", "object.position_m"),
        ("safety.max_offset_m=20", "safety.max_offset_m"),
    ],
)
def test_millimetres_in_a_metre_field_are_a_located_warning(override, where) -> None:
    loaded, _ = _load(STABLE, override)
    found = millimetre_warnings(loaded)
    assert len(found) == 1, found
    assert f": warning: {where}: " in found[0] and "millimetres in a metre field?" in found[0]
    assert found[0].startswith("<--set>:")
    assert MILLIMETRES_LOOK_M == 5.0


def test_a_tool_inside_its_flange_is_a_warning(write) -> None:
    pytest.importorskip("cmeel", reason="example-robot-data (the test extra) is not installed")
    erd = "package://example-robot-data/robots"
    robot = (
        f"urdf: {erd}/ur_description/urdf/ur5_robot.urdf\n"
        "task_axes: [x, y, z, roll, pitch, yaw]\n"
        "working_mode: {shoulder_lift_joint: -1.0, elbow_joint: 1.8, wrist_1_joint: -0.8}\n"
    )
    text = (ROOT / "tests/data/wild/stable_grasp_ur5.yaml").read_text()
    text = text.replace("../../../robots/ur5/robot.yaml", "robot.yaml")
    exp = write("exp.yaml", text.replace("../../../", f"{ROOT}/"))
    for tool, hidden in (
        ("{parent_link: tool0, xyz_m: [0, 0, -0.01], radius_m: 0.005}", True),
        ("{parent_link: tool0, xyz_m: [0, 0, 0.04], radius_m: 0.01}", False),
    ):
        write("robot.yaml", robot + f"tool: {tool}\n")
        loaded, registries = _load(exp)
        runtime = build(loaded, registries, connect=False)
        try:
            found = hidden_tip_warnings(loaded, runtime)
        finally:
            runtime.backend.close()
        if hidden:
            assert len(found) == 1 and "warning: robots.serial.spec.tool:" in found[0], found
            assert "leading point is inside 'ee_link', 'wrist_3_link'" in found[0]
        else:
            assert found == []
