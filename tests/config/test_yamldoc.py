"""YAML parsing: 1.2 scalars, duplicate keys, includes and --set, all with locations."""

from __future__ import annotations

import math

import pytest

from coopgrasp.config.errors import ConfigError
from coopgrasp.config.yamldoc import apply_override, parse_file, parse_text, split_path


def test_yaml_1_2_scalars_parse_as_a_user_means() -> None:
    doc = parse_text("a: on\nb: no\nc: 1e6\nd: true\ne: 0x10\nf: .inf\ng: ~\nh: '1e6'\ni: 010\n")
    assert doc.data == {
        "a": "on",
        "b": "no",
        "c": 1e6,
        "d": True,
        "e": 16,
        "f": math.inf,
        "g": None,
        "h": "1e6",
        "i": 10,
    }
    assert isinstance(doc.data["c"], float)


def test_locations_are_one_based_line_and_column() -> None:
    doc = parse_text("top:\n  inner: [1, 2]\n", name="f.yaml")
    assert str(doc.values[("top", "inner")]) == "f.yaml:2:10"
    assert str(doc.keys[("top", "inner")]) == "f.yaml:2:3"
    assert str(doc.values[("top", "inner", 1)]) == "f.yaml:2:14"


def test_duplicate_keys_are_errors_at_the_second_key() -> None:
    with pytest.raises(ConfigError) as info:
        parse_text("a: 1\nb:\n  c: 2\n  c: 3\n", name="d.yaml")
    (problem,) = info.value.problems
    assert str(problem).startswith(
        "d.yaml:4:3: error: b.c: duplicate key 'c' (first defined at line 3)"
    )


def test_syntax_error_is_located() -> None:
    with pytest.raises(ConfigError) as info:
        parse_text("a: [1, 2\nb: 3\n", name="s.yaml")
    (problem,) = info.value.problems
    assert problem.location.file == "s.yaml"
    assert problem.location.line == 2
    assert "YAML syntax" in problem.message


def test_include_by_spec_key_and_tag_keeps_the_included_files_locations(tmp_path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "robot.yaml").write_text("urdf: r.urdf\nee_frame: tip\n")
    (tmp_path / "extra.yaml").write_text("value: 3\n")
    main = tmp_path / "main.yaml"
    main.write_text("robot:\n  spec: sub/robot.yaml\nother: !include extra.yaml\n")
    doc = parse_file(main)
    assert doc.data["robot"]["spec"]["ee_frame"] == "tip"
    assert doc.data["other"] == {"value": 3}
    loc = doc.values[("robot", "spec", "ee_frame")]
    assert loc.file.endswith("sub/robot.yaml") and loc.line == 2
    # a relative path inside the included file remembers that file
    assert doc.data["robot"]["spec"]["urdf"].source == (tmp_path / "sub" / "robot.yaml").resolve()


def test_missing_include_and_cycles_are_located(tmp_path) -> None:
    a = tmp_path / "a.yaml"
    a.write_text("x: !include a.yaml\ny:\n  spec: nope.yaml\n")
    with pytest.raises(ConfigError) as info:
        parse_file(a)
    messages = [str(p) for p in info.value.problems]
    assert any("include cycle" in m and ":1:4:" in m for m in messages)
    assert any("included file not found" in m and ":3:9:" in m for m in messages)


def test_set_overrides_create_replace_and_are_located() -> None:
    doc = parse_text("a:\n  b: 1\nl: [1, 2]\n", name="f.yaml")
    apply_override(doc, "a.b=2.5")
    apply_override(doc, "a.c.d=[1, 2]", index=2)
    apply_override(doc, "l[1]=7", index=3)
    assert doc.data == {"a": {"b": 2.5, "c": {"d": [1, 2]}}, "l": [1, 7]}
    assert str(doc.values[("a", "b")]) == "<--set>:1:5"
    assert str(doc.values[("a", "c", "d", 1)]) == "<--set>:2:11"
    with pytest.raises(ConfigError):
        apply_override(doc, "novalue")
    with pytest.raises(ConfigError):
        apply_override(doc, "l[5]=1")


def test_split_path_accepts_dots_and_brackets() -> None:
    assert split_path("events[1].t_s") == ("events", 1, "t_s")
    assert split_path("events.1.t_s") == ("events", 1, "t_s")
    with pytest.raises(ValueError):
        split_path("a..b[")


@pytest.mark.parametrize(
    ("text", "line", "expected"),
    [
        (
            "object:\n  position_m: [0, 0, 0]\n   mass_kg: 0.03\n",
            3,
            "indentation slip: this line is indented 3 spaces, which lines up with no line "
            "above it (they are indented 0, 2); indent it like the keys it belongs with",
        ),
        (
            "object:\n  position_m: [0, 0, 0]\n mass_kg: 0.03\nname: x\n",
            3,
            "indentation slip: this line is indented 1 space, which lines up with no line "
            "above it (they are indented 0, 2); indent it like the keys it belongs with",
        ),
        (
            "events:\n  - type: push\n   t_s: 2\n",
            3,
            "indentation slip: this line is indented 3 spaces, which lines up with no line "
            "above it (they are indented 0, 2, 4); indent it like the keys it belongs with",
        ),
        (
            "object:\n  mass_kg: 0.03\n    friction: 0.5\n",
            3,
            "indentation slip: this line is indented deeper (4 spaces) than the key above it "
            "(2), which already has a value; line them up, or, to nest it, leave the value of "
            "the key above empty",
        ),
        (
            "object:\n\tmass_kg: 0.03\n",
            2,
            "a tab in the indentation: YAML indents with spaces only",
        ),
    ],
)
def test_an_indentation_slip_is_said_in_plain_words(text, line, expected) -> None:
    with pytest.raises(ConfigError) as info:
        parse_text(text, name="i.yaml")
    (problem,) = info.value.problems
    assert problem.location.line == line
    assert problem.message == expected
    assert "block end" not in str(problem) and "YAML syntax" not in str(problem)
