"""URDFs the solvers would misread are refused by `validate`, located in the URDF file:
lower > upper limits, a zero or non-finite joint axis, non-finite limits or masses, a DOCTYPE or
entity declaration (an XML entity bomb), XML that is not well-formed."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_experiment, load_robot_spec
from coopgrasp.robots.model import check_urdf, load_robot_model
from tests.conftest import ROOT

URDF = ROOT / "robots" / "planar_3r" / "planar_3r.urdf"
TEXT = URDF.read_text()
LIMITS = [m.start() for m in re.finditer(r"<limit ", TEXT)]
AXES = [m.start() for m in re.finditer(r"<axis ", TEXT)]


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _robot_copy(tmp_path: Path, text: str) -> Path:
    folder = tmp_path / "planar_3r"
    shutil.copytree(URDF.parent, folder)
    (folder / "planar_3r.urdf").write_text(text)
    return folder


def _refused(text: str, tmp_path: Path) -> ConfigError:
    urdf = tmp_path / "r.urdf"
    urdf.write_text(text)
    with pytest.raises(ConfigError) as info:
        check_urdf(text, urdf, ("robots", "a", "spec", "urdf"))
    for p in info.value.problems:
        assert p.location.file == str(urdf), str(p)
        assert p.path == ("robots", "a", "spec", "urdf")
    return info.value


def test_the_shipped_urdfs_pass() -> None:
    for name in ("planar_3r", "five_bar"):
        path = ROOT / "robots" / name / f"{name}.urdf"
        check_urdf(path.read_text(), path, ())


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    k=st.integers(0, len(LIMITS) - 1),
    lo=st.floats(-10, 10, allow_nan=False),
    gap=st.floats(1e-6, 10, allow_nan=False),
)
def test_lower_above_upper_is_refused_at_the_limit(tmp_path, k, lo, gap) -> None:
    pos = LIMITS[k]
    end = TEXT.index("/>", pos)
    bad = f'<limit lower="{lo + gap!r}" upper="{lo!r}" effort="2.0" velocity="4.0"'
    text = TEXT[:pos] + bad + TEXT[end:]
    exc = _refused(text, tmp_path)
    (p,) = exc.problems
    assert p.location.line == _line_of(text, pos)
    assert "is above upper" in p.message and "swap them" in p.message


@pytest.mark.parametrize("axis", ["0 0 0", "0 0 1e-12", "nan 0 1", "0 inf 0", "1 0", "x y z"])
@pytest.mark.parametrize("k", range(len(AXES)))
def test_a_zero_or_non_finite_axis_is_refused_at_the_axis(tmp_path, axis, k) -> None:
    pos = AXES[k]
    end = TEXT.index("/>", pos)
    text = TEXT[:pos] + f'<axis xyz="{axis}"' + TEXT[end:]
    (p,) = _refused(text, tmp_path).problems
    assert p.location.line == _line_of(text, pos)
    assert "axis" in p.message


@pytest.mark.parametrize("field", ["lower", "upper", "effort", "velocity"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "abc"])
def test_non_finite_limits_are_refused(tmp_path, field, value) -> None:
    text = re.sub(rf'{field}="[^"]*"', f'{field}="{value}"', TEXT, count=1)
    (p,) = _refused(text, tmp_path).problems
    assert f"limit {field}=" in p.message


@pytest.mark.parametrize("value", ["nan", "-1", "inf"])
def test_a_bad_mass_is_refused(tmp_path, value) -> None:
    text = re.sub(r'<mass value="[^"]*"', f'<mass value="{value}"', TEXT, count=1)
    (p,) = _refused(text, tmp_path).problems
    assert "mass" in p.message


@pytest.mark.parametrize(
    "decl",
    [
        '<!DOCTYPE robot [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">]>',
        '<!DOCTYPE robot SYSTEM "http://example.invalid/robot.dtd">',
        "<!DOCTYPE robot>",
    ],
)
def test_a_doctype_or_entity_is_refused(tmp_path, decl) -> None:
    text = TEXT.replace("<robot", decl + "\n<robot", 1)
    (p,) = _refused(text, tmp_path).problems
    assert p.location.line == _line_of(text, text.index("<!DOCTYPE"))
    assert "DOCTYPE" in p.message


def test_malformed_xml_is_located(tmp_path) -> None:
    text = TEXT[: len(TEXT) // 2]
    (p,) = _refused(text, tmp_path).problems
    assert "not well-formed" in p.message and p.location.line > 1


def test_validate_of_a_robot_yaml_and_of_an_experiment_checks_the_urdf(tmp_path) -> None:
    """Both paths a user takes: `validate robot.yaml` and an experiment using the robot."""
    text = TEXT.replace('lower="-2.9" upper="2.9"', 'lower="2.9" upper="-2.9"', 1)
    folder = _robot_copy(tmp_path, text)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "validate", str(folder / "robot.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert res.returncode == 2
    line = _line_of(text, text.index('lower="2.9"'))
    assert res.stderr.startswith(f"{folder / 'planar_3r.urdf'}:{line}:"), res.stderr
    assert "Traceback" not in res.stderr

    from coopgrasp.builtins import default_registries
    from coopgrasp.pipeline.build import build

    registries = default_registries(plugins=False)
    exp = load_experiment(
        ROOT / "experiments" / "stable_grasp.yaml",
        registries,
        [f"robots.serial.spec=!include {folder / 'robot.yaml'}"],
        include_roots=[tmp_path],  # outside the experiment's project: named (issue 25)
    )
    with pytest.raises(ConfigError) as info:
        build(exp, registries, connect=False)
    assert str(info.value).startswith(f"{folder / 'planar_3r.urdf'}:{line}:")


def test_a_good_copy_still_loads(tmp_path) -> None:
    folder = _robot_copy(tmp_path, TEXT)
    assert load_robot_model(load_robot_spec(folder / "robot.yaml").model).n_actuated == 3


# --- inertias and origins (issue 25: NaN/inf/negative passed, MuJoCo then ran to exit 0) ------

INERTIAS = [m.start() for m in re.finditer(r"<inertia ", TEXT)]
ORIGINS = [m.start() for m in re.finditer(r"<origin ", TEXT)]
_BAD = st.sampled_from(["nan", "inf", "-inf", "-1e-3", "-5", "abc"])


def _owner_of(text: str, pos: int) -> str:
    """The name of the link or joint whose element starts last before `pos`."""
    tags = list(re.finditer(r'<(link|joint) name="([^"]+)"', text[:pos]))
    return f"{tags[-1].group(1)} '{tags[-1].group(2)}'"


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    k=st.integers(0, len(INERTIAS) - 1),
    key=st.sampled_from(["ixx", "iyy", "izz", "ixy", "ixz", "iyz"]),
    bad=_BAD,
)
def test_a_non_finite_or_negative_inertia_is_refused_naming_the_link(tmp_path, k, key, bad) -> None:
    pos = INERTIAS[k]
    end = TEXT.index("/>", pos)
    element = TEXT[pos:end]
    if key in ("ixy", "ixz", "iyz") and bad.startswith("-") and bad[1:2].isdigit():
        bad = "nan"  # a negative product of inertia can be physical; NaN never is
    new = re.sub(rf'{key}="[^"]*"', f'{key}="{bad}"', element)
    text = TEXT[:pos] + new + TEXT[end:]
    exc = _refused(text, tmp_path)
    (p,) = exc.problems
    assert p.location.line == _line_of(text, pos)
    assert _owner_of(text, pos) in p.message and f"{key}='{bad}'" in p.message, p.message


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    k=st.integers(0, len(ORIGINS) - 1),
    key=st.sampled_from(["xyz", "rpy"]),
    bad=st.sampled_from(["nan", "inf", "-inf"]),
    at=st.integers(0, 2),
)
def test_a_non_finite_origin_is_refused_naming_its_owner(tmp_path, k, key, bad, at) -> None:
    pos = ORIGINS[k]
    end = TEXT.index("/>", pos)
    values = ["0", "0", "0"]
    values[at] = bad
    element = re.sub(rf'\s{key}="[^"]*"', "", TEXT[pos:end]) + f' {key}="{" ".join(values)}"'
    text = TEXT[:pos] + element + TEXT[end:]
    exc = _refused(text, tmp_path)
    (p,) = exc.problems
    assert p.location.line == _line_of(text, pos)
    assert _owner_of(text, pos) in p.message and f"origin {key}=" in p.message, p.message


def test_a_tensor_that_is_not_positive_semi_definite_is_refused(tmp_path) -> None:
    pos = INERTIAS[0]
    end = TEXT.index("/>", pos)
    bad = '<inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="5e-4" ixz="0" iyz="0"'
    exc = _refused(TEXT[:pos] + bad + TEXT[end:], tmp_path)
    assert "not positive semi-definite" in str(exc)


def test_a_triangle_inequality_breach_is_a_warning_naming_the_link(tmp_path) -> None:
    pos = INERTIAS[0]
    end = TEXT.index("/>", pos)
    bad = '<inertia ixx="1e-4" iyy="1e-4" izz="5e-4" ixy="0" ixz="0" iyz="0"'
    text = TEXT[:pos] + bad + TEXT[end:]
    urdf = tmp_path / "r.urdf"
    (warning,) = check_urdf(text, urdf, ())
    assert warning.startswith(f"{urdf}:{_line_of(text, pos)}: warning: {_owner_of(text, pos)}")
    assert "triangle inequality" in warning
    assert check_urdf(TEXT, URDF, ()) == []  # the shipped robot is physical


def test_a_nan_inertia_is_refused_by_the_robot_model(tmp_path) -> None:
    pos = INERTIAS[0]
    end = TEXT.index("/>", pos)
    bad = '<inertia ixx="nan" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"'
    folder = _robot_copy(tmp_path, TEXT[:pos] + bad + TEXT[end:])
    with pytest.raises(ConfigError) as info:
        load_robot_model(load_robot_spec(folder / "robot.yaml").model)
    (p,) = info.value.problems
    assert p.location.file.endswith("planar_3r.urdf") and "ixx='nan'" in p.message
