"""Validation errors map back to file:line:col with the dotted path, for every kind of mistake."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_any, load_experiment
from tests.conftest import ROOT

GOOD = """\
name: good
duration_s: 2
backend: {type: ideal}
object:
  position_m: [0, 0.25, 0.1]
robots:
  left:
    approach_axis: [1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory:
      type: waypoints
      points:
        - {t_s: 0, position_m: [-0.03, 0.25, 0.1]}
        - {t_s: 1, position_m: [-0.02, 0.25, 0.1]}
  right:
    approach_axis: [-1, 0, 0]
    controller: {type: optimal_admittance, gamma: 0.001}
    trajectory: {type: waypoints, points: [{t_s: 0, position_m: [0.02, 0.25, 0.1]}]}
events:
  - {type: push_object, t_s: 1.5, force_n: [-0.5, 0, 0], duration_s: 0.2}
"""

# (replace this, with that, expected "line:col: error: path: message" fragment)
MISTAKES = [
    (
        "gamma: 0.001}",
        "gama: 0.001}",
        ":9:44: error: robots.left.controller.gama: unknown key 'gama'; did you mean 'gamma'?",
    ),
    (
        "duration_s: 2",
        "duration_s: two",
        ":2:13: error: duration_s: expected a number, got the string 'two'",
    ),
    (
        "{type: optimal_admittance",
        "{type: optimal_admitance",
        ":9:24: error: robots.left.controller.type: unknown type 'optimal_admitance'; known types: optimal_admittance (did you mean 'optimal_admittance'?)",
    ),
    ("name: good\n", "", ":1:1: error: name: missing required field 'name'"),
    (
        "duration_s: 2\n",
        "duration_s: 2\nduration_s: 3\n",
        ":3:1: error: duration_s: duplicate key 'duration_s' (first defined at line 2)",
    ),
    ("backend: {type: ideal}", "backend: {type: ideal", ":4:7: error: <root>: YAML syntax"),
    (
        "force_n: [-0.5, 0, 0]",
        "force_n: [-0.5, 0]",
        ":20:44: error: events[0].force_n: too few items: item [2] is missing",
    ),
]


@pytest.mark.parametrize(("old", "new", "expected"), MISTAKES)
def test_each_mistake_is_reported_at_its_location(registries, write, old, new, expected) -> None:
    assert old in GOOD
    path = write("exp.yaml", GOOD.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_experiment(path, registries)
    lines = [str(p) for p in info.value.problems]
    assert any(line.startswith(str(path) + expected) for line in lines), lines


def test_the_good_file_validates(registries, write) -> None:
    exp = load_experiment(write("exp.yaml", GOOD), registries).model
    assert exp.robots["left"].controller.gamma == 0.001
    assert exp.robots["right"].approach_axis == (-1.0, 0.0, 0.0)


def test_set_override_is_validated_like_the_file(registries, write) -> None:
    path = write("exp.yaml", GOOD)
    exp = load_experiment(path, registries, ["robots.left.controller.gamma=2e-3"]).model
    assert exp.robots["left"].controller.gamma == 0.002
    with pytest.raises(ConfigError) as info:
        load_experiment(path, registries, ["robots.left.controller.gamma=-1"])
    assert str(info.value).startswith(
        "<--set>:1:30: error: robots.left.controller.gamma: Input should be greater than 0"
    )


def test_validate_cli_reports_every_problem_without_traceback(write) -> None:
    bad = GOOD.replace("gamma: 0.001}", "gama: 0.001}", 1).replace(
        "duration_s: 2", "duration_s: -1"
    )
    path = write("bad.yaml", bad)
    proc = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, lines
    assert all(line.startswith(f"{path}:") and ": error: " in line for line in lines)


@pytest.mark.slow
def test_validate_cli_accepts_the_shipped_experiments() -> None:
    files = sorted(str(p) for p in (ROOT / "experiments").glob("*.yaml"))
    assert files
    proc = subprocess.run(
        [sys.executable, "-m", "coopgrasp.cli", "validate", *files],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr


def _mutations(text: str) -> st.SearchStrategy[str]:
    lines = text.splitlines(keepends=True)
    idx = st.integers(0, len(lines) - 1)
    junk = st.sampled_from(
        [
            "",
            ":",
            "- ",
            "[",
            "}",
            "  ",
            "\t",
            "!foo ",
            "&a ",
            "*a",
            "on",
            "1e6",
            "'",
            '"',
            "#",
            "~",
            "x: y",
        ]
    )
    return st.one_of(
        st.tuples(idx).map(lambda t: "".join(lines[: t[0]] + lines[t[0] + 1 :])),  # drop a line
        st.tuples(idx, st.integers(0, 40), junk).map(
            lambda t: "".join(
                lines[: t[0]]
                + [lines[t[0]][: t[1]] + t[2] + lines[t[0]][t[1] :]]
                + lines[t[0] + 1 :]
            )
        ),
        st.tuples(idx, idx).map(
            lambda t: "".join(lines[: t[0]] + [lines[t[1]]] + lines[t[0] :])
        ),  # dup a line
    )


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(text=_mutations(GOOD))
def test_mutated_files_give_a_clean_error_or_success(registries, tmp_path, text) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    try:
        load_any(path, registries)
    except ConfigError as exc:
        assert exc.problems
        for p in exc.problems:
            assert p.location.line >= 1 and p.location.col >= 1
            assert str(p).count(": error: ") >= 1


_yaml_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False) | st.integers() | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4)
        | st.dictionaries(st.text(min_size=1, max_size=8), inner, max_size=4)
    ),
    max_leaves=20,
)


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    data=st.dictionaries(
        st.sampled_from(["name", "robots", "object", "backend", "events", "x"]), _yaml_values
    )
)
def test_random_documents_give_a_clean_error_or_success(registries, tmp_path, data) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(data))
    try:
        load_any(path, registries)
    except ConfigError as exc:
        assert exc.problems


@pytest.mark.parametrize(
    ("command", "file", "expected"),
    [
        (
            "run",
            "experiments/robustness_sweep.yaml",
            "this is a sweep file (it has `axes:`): use `coopgrasp sweep {path}`",
        ),
        (
            "sweep",
            "experiments/ideal_grasp.yaml",
            "this is an experiment file (it has `robots:`): use `coopgrasp run {path}`",
        ),
        (
            "run",
            "robots/five_bar/robot.yaml",
            "this is a robot file (it has `urdf:`): an experiment names it under a robot's "
            "`spec:` (experiment files need `robots:`)",
        ),
    ],
)
def test_the_wrong_kind_of_file_names_the_right_command(command, file, expected) -> None:
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    path = ROOT / file
    result = CliRunner().invoke(app, [command, str(path)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].endswith(expected.format(path=path)), lines[0]
    assert result.exception is None or isinstance(result.exception, SystemExit)


def test_set_backend_keys_apply_to_the_backend_that_backend_swaps_in() -> None:
    """`--backend mujoco --set backend.X=...`: set on MuJoCo's block, or an error located at the
    --set for a key MuJoCo lacks, never dropped in silence (issue 26)."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment

    registries = default_registries(plugins=False)
    path = ROOT / "experiments/stable_grasp.yaml"
    loaded = load_experiment(
        path, registries, ["duration_s=5", "backend.condim=6", "backend.floor=false"], "mujoco"
    )
    backend = loaded.model.backend
    assert backend.type == "mujoco" and backend.condim == 6 and backend.floor is False
    assert loaded.model.duration_s == 5
    with pytest.raises(ConfigError) as info:
        load_experiment(path, registries, ["duration_s=5", "backend.substeps=2"], "mujoco")
    assert str(info.value).startswith("<--set>:2:1: error: backend.substeps: unknown key")
