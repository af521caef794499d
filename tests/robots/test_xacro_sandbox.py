"""Xacro without Python: the restricted evaluator expands real descriptions as xacro does and
refuses reflection, the environment and files outside the robot's package (issue 25)."""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopgrasp.config.load import load_robot_spec
from coopgrasp.core.errors import BuildError
from coopgrasp.robots.model import load_robot_model, ros_package_dirs, search_dirs, xacro_roots
from coopgrasp.robots.xacro_sandbox import Sandbox, XacroRefused, expand
from tests.conftest import ROOT, run_cli

ARM = ROOT / "tests" / "data" / "xacro" / "arm_description" / "urdf" / "arm.urdf.xacro"
SHIPPED = [
    ARM,
    *sorted(p for d in ros_package_dirs() for p in d.rglob("*.xacro")),
    *sorted((ROOT / "robots").rglob("*.xacro")),
]


def _plain_xacro(path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """The unrestricted xacro package's expansion (for trusted files only)."""
    import xacro
    import xacro.substitution_args as sa

    monkeypatch.setitem(xacro.substitution_args_context, "filename", str(path))
    monkeypatch.setattr(sa, "_eval_find", lambda pkg: str(path.parents[1]))
    return xacro.process_file(str(path)).toxml()


def _expandable(path: Path) -> bool:
    import xacro

    try:
        xacro.process_file(str(path))
    except Exception:  # e.g. hector's robot file, whose include xacro itself cannot resolve
        return False
    return True


@pytest.mark.parametrize("path", [p for p in SHIPPED if _expandable(p)], ids=lambda p: p.name)
def test_every_shipped_and_tested_xacro_expands_as_xacro_does(path: Path, monkeypatch) -> None:
    """Macros, blocks, namespaced includes, $(find), $(dirname), $(eval), load_yaml with
    units, math, conditionals, string methods, %-formatting: byte for byte the same URDF."""
    reference = _plain_xacro(path, monkeypatch)
    ours = expand(path, {}, xacro_roots(path, []), search_dirs([], path.parents[1]))
    assert ours == reference


def test_the_differential_corpus_uses_what_descriptions_use() -> None:
    text = ARM.read_text()
    for construct in ("load_yaml", "$(find", "$(dirname)", "$(eval", "math.", "python.", " if "):
        assert construct in text


# --- arithmetic as Python computes it --------------------------------------------------------

_NUM = st.one_of(
    st.integers(-50, 50), st.floats(-1e3, 1e3, allow_nan=False).map(lambda x: round(x, 3))
)
_OPS = ["+", "-", "*", "/", "//", "%", "<", "<=", "==", "!=", "and", "or"]


def _expr(depth: int) -> st.SearchStrategy[str]:
    leaf = _NUM.map(repr)
    if depth == 0:
        return leaf
    sub = _expr(depth - 1)
    return st.one_of(
        leaf,
        st.tuples(sub, st.sampled_from(_OPS), sub).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
        sub.map(lambda e: f"(-{e})"),
        st.tuples(sub, sub, sub).map(lambda t: f"({t[0]} if {t[1]} else {t[2]})"),
        sub.map(lambda e: f"math.fabs({e})"),
        st.tuples(sub, sub).map(lambda t: f"math.atan2({t[0]}, {t[1]})"),
        sub.map(lambda e: f"python.round({e}, 2)"),
    )


@settings(max_examples=300, deadline=None)
@given(expr=_expr(3))
def test_expressions_evaluate_as_python_does(expr: str) -> None:
    import xacro

    box = Sandbox([ROOT], [])
    symbols = xacro.Table(xacro._global_symbols)
    env = {"math": math, "python": type("P", (), {"round": staticmethod(round)})}
    try:
        expected = eval(expr, {"__builtins__": {}}, env)  # trusted: generated arithmetic
    except (ZeroDivisionError, OverflowError, ValueError) as exc:
        with pytest.raises(type(exc)):
            box.evaluate(expr, symbols)
        return
    got = box.evaluate(expr, symbols)
    assert got == expected or (isinstance(got, float) and math.isnan(got) and math.isnan(expected))


# --- hostile descriptions ---------------------------------------------------------------------

_HEAD = '<?xml version="1.0"?>\n<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="h">\n'
_WHEEL = """  <link name="base"/>
  <link name="wheel">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="wheel"/><axis xyz="0 0 1"/><limit effort="2" velocity="10"/>
  </joint>
</robot>
"""


def _robot(tmp_path: Path, body: str) -> Path:
    """robots/h/robot.yaml + h.urdf.xacro holding `body` (with {marker} the marker's path)."""
    pkg = tmp_path / "project" / "robots" / "h"
    pkg.mkdir(parents=True)
    marker = tmp_path / "MARKER"
    (pkg / "h.urdf.xacro").write_text(_HEAD + body.replace("{marker}", str(marker)) + _WHEEL)
    (pkg / "robot.yaml").write_text("urdf: h.urdf.xacro\nee_frame: wheel\n")
    return pkg / "robot.yaml"


def _refused(robot_yaml: Path, *needles: str) -> str:
    with pytest.raises(BuildError) as err:
        load_robot_model(load_robot_spec(robot_yaml).model)
    message = err.value.message
    assert err.value.path == ("urdf",), message
    assert "cannot expand" in message and "h.urdf.xacro" in message, message
    for needle in needles:
        assert needle in message, message
    return message


_VARS_GLOBALS = """
  <xacro:property name="d" value="${python.vars(python.type(xacro.load_yaml))['__globals__']}"/>
  <xacro:property name="g" value="${python.vars(python.type(d))['__get__'](d, xacro.load_yaml)}"/>
  <link name="${g['os'].system('touch {marker}')}"/>
"""


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        (_VARS_GLOBALS, "'python.vars' is not allowed"),
        ("<link name=\"${python.type(1)('x')}\"/>", "'python.type' is not allowed"),
        ('<link name="${xacro.load_yaml.__globals__}"/>', "'.__globals__'"),
        ('<link name="${xacro.load_yaml.func_globals}"/>', "'.func_globals' of a function"),
        ("<link name=\"${getattr(xacro, 'load_yaml')}\"/>", "name 'getattr' is not defined"),
        ("<link name=\"${python.getattr(1, 'real')}\"/>", "name 'getattr' is not defined"),
        ('<link name="${python.map(python.str, [1])}"/>', "'python.map' is not allowed"),
        ('<link name="${(1).real.__class__}"/>', "the attribute '.real'"),
        ("<link name=\"${''.join.__self__}\"/>", "'.__self__'"),
        ("<link name=\"${'x'.format}\"/>", "'.format' of a str"),
        ("<link name=\"${dict(a=1)['__class__']}\"/>", "the key '__class__'"),
        ('<link name="${[x for x in (1,)]}"/>', "a list comprehension"),
        ('<link name="${(lambda: 1)()}"/>', "a lambda"),
        ("<link name=\"${f'x'}\"/>", "an f-string"),
        ('<link name="$(eval __import__)"/>', "the name '__import__'"),
        ('<link name="$(env HOME)"/>', "$(env HOME): environment variables"),
        ('<link name="$(optenv HOME nobody)"/>', "$(optenv HOME nobody)"),
        ('<link name="$(cwd)"/>', "$(cwd)"),
    ],
)
def test_reflection_and_the_environment_are_refused_with_no_effect(tmp_path, body, needle) -> None:
    robot = _robot(tmp_path, body)
    message = _refused(robot, needle, "docs/robots.md")
    assert os.environ.get("HOME", "/nonexistent-home") not in message.split("$(")[0]
    assert not (tmp_path / "MARKER").exists()


@pytest.mark.parametrize(
    "body",
    [
        "<link name=\"${'a' * 10**9}\"/>",
        '<link name="${10**10**10}"/>',
        '<link name="${1 &lt;&lt; 10**9}"/>',
        '<link name="${str([[0] * 1000000] * 1000000)}"/>',
        '<link name="${python.range(10**12)}"/>',
        "<link name=\"${('ab' * 500000).replace('a', 'aaaa')}\"/>",
        "<link name=\"${''.join(['x' * 1000000] * 1000)}\"/>",
        '<link name="${python.sum([[0] * 1000000] * 1000, [])}"/>',
        '<link name="${math.factorial(10**6)}"/>',
        "<link name=\"${'%1000000000d' % 1}\"/>",
    ],
)
def test_oversized_values_are_refused(tmp_path, body) -> None:
    _refused(_robot(tmp_path, body), "more than")


def _secret(tmp_path: Path) -> Path:
    secret = tmp_path / "secret.yaml"
    secret.write_text("key: SECRET-CONTENT\n")
    return secret


def test_load_yaml_outside_the_package_is_refused(tmp_path) -> None:
    secret = _secret(tmp_path)
    for target in (str(secret), "/etc/passwd", str(Path.home() / ".ssh" / "id_ed25519")):
        body = f"<link name=\"${{xacro.load_yaml('{target}')['key']}}\"/>"
        robot = _robot(tmp_path / target.replace("/", "_"), body)
        message = _refused(robot, "load_yaml")
        assert "SECRET" not in message and "root:" not in message


def test_a_symlink_out_of_the_package_is_refused(tmp_path) -> None:
    secret = _secret(tmp_path)
    robot = _robot(tmp_path, "<link name=\"${xacro.load_yaml('dims.yaml')['key']}\"/>")
    (robot.parent / "dims.yaml").symlink_to(secret)
    message = _refused(robot, "outside the robot's package")
    assert "SECRET" not in message


def test_an_include_outside_the_package_is_refused(tmp_path) -> None:
    outside = tmp_path / "other.xacro"
    outside.write_text(_HEAD + '<link name="STOLEN"/></robot>\n')
    robot = _robot(tmp_path, f'<xacro:include filename="{outside}"/>')
    _refused(robot, "<xacro:include>", "outside the robot's package")


def test_load_yaml_and_includes_inside_the_package_work(tmp_path) -> None:
    robot = _robot(
        tmp_path,
        '<xacro:include filename="parts/tip.xacro"/>\n'
        '<xacro:property name="d" value="${xacro.load_yaml(\'../config.yaml\')}"/>\n'
        '<link name="${d.name}"/>\n',
    )
    (robot.parent / "parts").mkdir()
    (robot.parent / "parts" / "tip.xacro").write_text(_HEAD + '<link name="tip"/></robot>\n')
    (robot.parent.parent / "config.yaml").write_text("name: from_yaml\n")
    xacro_file = robot.parent / "h.urdf.xacro"
    text = expand(xacro_file, {}, xacro_roots(xacro_file, []), [])
    assert '<link name="from_yaml"/>' in text and '<link name="tip"/>' in text


def test_a_hostile_xacro_through_validate_is_exit_2_and_runs_nothing(tmp_path) -> None:
    robot = _robot(tmp_path, _VARS_GLOBALS)
    exp = robot.parents[2] / "experiments" / "e.yaml"
    exp.parent.mkdir()
    shutil.copytree(ROOT / "robots" / "five_bar", robot.parents[1] / "five_bar")
    text = (ROOT / "experiments" / "stable_grasp.yaml").read_text()
    exp.write_text(text.replace("../robots/planar_3r/robot.yaml", "../robots/h/robot.yaml"))
    assert "../robots/h/robot.yaml" in exp.read_text()
    proc = run_cli("validate", exp, cwd=ROOT)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "python.vars' is not allowed" in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "MARKER").exists()


def test_the_sandbox_leaves_xacro_as_it_found_it(tmp_path) -> None:
    import xacro

    before = (xacro.safe_eval, xacro.eval_extension, xacro.parse)
    with pytest.raises(XacroRefused):
        expand(_robot(tmp_path, _VARS_GLOBALS).parent / "h.urdf.xacro", {}, [tmp_path], [])
    assert (xacro.safe_eval, xacro.eval_extension, xacro.parse) == before
