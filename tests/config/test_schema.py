"""`coopgrasp schema`: what an editor checks files against accepts every shipped file as written
(robot `spec:` paths, `!include` blocks) and still catches mistakes."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from coopgrasp.cli import app
from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_experiment
from tests.conftest import ROOT


class EditorLoader(yaml.SafeLoader):
    """YAML as an editor with `yaml.customTags: ["!include scalar"]` sees it: the tag's value is
    a plain string (the language server does not follow includes)."""


EditorLoader.add_constructor("!include", lambda loader, node: loader.construct_scalar(node))


@functools.cache
def _schema_text(*flags: str) -> str:
    result = CliRunner().invoke(app, ["schema", *flags])
    assert result.exit_code == 0, result.output
    return result.stdout


def _schema(*flags: str) -> dict:
    return json.loads(_schema_text(*flags))


@pytest.fixture(scope="module")
def validators() -> dict[str, jsonschema.Draft7Validator]:
    out = {}
    for kind, flags in (("experiment", ()), ("sweep", ("--sweep",)), ("robot", ("--robot",))):
        schema = _schema(*flags)
        jsonschema.Draft7Validator.check_schema(schema)
        out[kind] = jsonschema.Draft7Validator(schema)
    return out


def _kind(doc: dict) -> str:
    return "sweep" if "axes" in doc else "experiment"


def _problems(validator: jsonschema.Draft7Validator, doc: object) -> list[str]:
    """Each error at the place an editor underlines: inside a block that could also have been
    an !include, the deepest error of the alternatives (the mapping's own, not "not a string")."""
    out = []
    for error in validator.iter_errors(doc):
        while error.context:
            error = max(error.context, key=lambda e: len(e.absolute_path))
        out.append(f"{'.'.join(map(str, error.absolute_path))}: {error.message}")
    return out


SHIPPED = sorted((ROOT / "experiments").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_experiment_validates_as_written(validators, path: Path) -> None:
    doc = yaml.load(path.read_text(), Loader=EditorLoader)
    assert _problems(validators[_kind(doc)], doc) == []


def test_the_shipped_files_cover_both_kinds_and_robot_paths() -> None:
    docs = [yaml.load(p.read_text(), Loader=EditorLoader) for p in SHIPPED]
    assert {_kind(d) for d in docs} == {"experiment", "sweep"}
    specs = [r.get("spec") for d in docs for r in d.get("robots", {}).values()]
    assert any(isinstance(s, str) for s in specs)  # spec: ../robots/x/robot.yaml is in there


@pytest.mark.parametrize("path", sorted((ROOT / "robots").glob("*/robot.yaml")))
def test_every_robot_yaml_validates(validators, path: Path) -> None:
    assert _problems(validators["robot"], yaml.safe_load(path.read_text())) == []


def test_include_tags_and_spec_paths_are_accepted_and_mistakes_still_caught(validators) -> None:
    text = (ROOT / "experiments/stable_grasp.yaml").read_text()
    v = validators["experiment"]
    included = text.replace(
        "safety: {max_force_n: 10.0, max_offset_m: 0.02}", "safety: !include safety.yaml"
    )
    assert included != text
    assert _problems(v, yaml.load(included, Loader=EditorLoader)) == []
    # mistakes an editor must underline
    typo = yaml.load(text.replace("mass_kg: 0.03", "mass_kgs: 0.03"), Loader=EditorLoader)
    assert any("mass_kgs" in p for p in _problems(v, typo))
    negative = yaml.load(text.replace("mass_kg: 0.03", "mass_kg: -1"), Loader=EditorLoader)
    assert any(p.startswith("object.mass_kg") for p in _problems(v, negative))
    not_yaml = yaml.load(
        text.replace("spec: ../robots/five_bar/robot.yaml", "spec: ../robots/five_bar/robot.urdf"),
        Loader=EditorLoader,
    )
    assert any(p.startswith("robots.parallel.spec") for p in _problems(v, not_yaml))
    backend = yaml.load(text.replace("type: pybullet", "type: pybulet"), Loader=EditorLoader)
    assert any(p.startswith("backend") for p in _problems(v, backend))


def test_sweep_schema_catches_a_wrong_key(validators) -> None:
    doc = yaml.safe_load((ROOT / "experiments/robustness_sweep.yaml").read_text())
    doc["axes"][0]["linspace"]["count"] = doc["axes"][0]["linspace"].pop("num")
    problems = _problems(validators["sweep"], doc)
    assert any("count" in p for p in problems), problems


def test_tuples_are_checked_in_draft_7_form(validators) -> None:
    doc = yaml.safe_load((ROOT / "experiments/ideal_grasp.yaml").read_text())
    doc["object"]["position_m"] = [0, 0.25]
    assert any(p.startswith("object.position_m") for p in _problems(validators["experiment"], doc))
    doc["object"]["position_m"] = [0, 0.25, 0.1, 7]
    assert any(p.startswith("object.position_m") for p in _problems(validators["experiment"], doc))
    assert "prefixItems" not in json.dumps(_schema())


def test_fields_carry_their_comment_as_description() -> None:
    schema = _schema()
    props = schema["$defs"]["ObjectConfig"]["properties"]
    assert props["stiffness_n_per_m"]["description"].startswith("true contact stiffness K_o")
    assert schema["properties"]["duration_s"]["description"] == "simulated (or real) run time"
    assert schema["title"] == "coopgrasp experiment file"


@pytest.mark.parametrize("backend", ["pybullet", "mujoco"])
@given(rate_hz=st.sampled_from([10.0, 100.0, 1000.0]), exponent=st.floats(-9.5, -2))
@settings(max_examples=40, deadline=None)
def test_a_physics_step_finer_than_the_tick_allows_is_a_located_error(
    backend, rate_hz, exponent
) -> None:
    """At most MAX_STEPS_PER_TICK physics steps per control tick (issue 25: time_step_s 1e-7
    ran ~10^6 steps a tick): refused at backend.time_step_s naming both numbers, else loaded."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.components import MAX_STEPS_PER_TICK

    step = 10.0**exponent
    dt = 1.0 / rate_hz
    path = ROOT / "experiments" / "stable_grasp.yaml"
    sets = [f"backend={{type: {backend}, time_step_s: {step!r}}}", f"rate_hz={rate_hz!r}"]
    try:
        load_experiment(path, default_registries(plugins=False), sets)
    except ConfigError as exc:
        texts = [p.message for p in exc.problems if p.path == ("backend", "time_step_s")]
        if dt / step <= MAX_STEPS_PER_TICK:
            assert not texts, texts  # refused for another reason (e.g. > 0.01 s)
            return
        (text,) = texts
        assert f"time_step_s {step:g} s" in text and f"{dt:g} s" in text, text
        assert f"at most {MAX_STEPS_PER_TICK}" in text
        return
    assert dt / step <= MAX_STEPS_PER_TICK * (1 + 1e-9)
