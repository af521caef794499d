"""Hostile and odd config files: every one ends in a located ConfigError or a valid model after
bounded work (alias bombs, deep nesting, recursive aliases, files that are not YAML text),
numbers are finite numbers, and --set / --duration mistakes are blamed on the option."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coopgrasp.config import yamldoc
from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_any, load_experiment
from coopgrasp.config.yamldoc import parse_file, parse_text
from tests.conftest import ROOT

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"
STABLE = ROOT / "experiments" / "stable_grasp.yaml"
CLI = [sys.executable, "-m", "coopgrasp.cli"]
HANG_GUARD_S = 120  # a hang guard only: each of these takes about a second
FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _located(exc: ConfigError, file: str | None = None) -> None:
    """Every problem has a real location (and, if given, in `file`) and prints as one line."""
    assert exc.problems
    for p in exc.problems:
        assert p.location.line >= 1 and p.location.col >= 1
        assert "\n" not in str(p) and ": error: " in str(p)
        if file is not None:
            assert p.location.file == file, str(p)


def _cli(*args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [*CLI, *args],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        cwd=ROOT,
        env=env,
        input=stdin,
    )


def _bomb(levels: int, fanout: int) -> str:
    """A billion-laughs document: `levels` anchors, each a list of `fanout` aliases of the one
    before, so the last expands to fanout**levels scalars."""
    lines = ['l0: &l0 "lol"']
    for i in range(1, levels + 1):
        lines.append(f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * fanout) + "]")
    return "\n".join(lines) + "\n"


# --- bounded work: alias bombs, depth, recursion -------------------------------------------


@FUZZ
@given(levels=st.integers(2, 12), fanout=st.integers(2, 10), flow=st.booleans())
def test_alias_bombs_stop_at_the_value_limit(monkeypatch, levels, fanout, flow) -> None:
    """A small limit makes each example cheap; the limit is the same code path as the real."""
    monkeypatch.setattr(yamldoc, "MAX_VALUES", 500)
    built = []
    count = yamldoc._Builder._count

    def counted(self, node, path, ctx):  # the work done: one call per value built
        built.append(1)
        return count(self, node, path, ctx)

    monkeypatch.setattr(yamldoc._Builder, "_count", counted)
    text = _bomb(levels, fanout)
    if not flow:
        text = text.replace("[", "{").replace("]", "}")
        text = text.replace("*l", "k: *l")  # duplicate keys are then the error, not a bomb
    expanded = sum(fanout**i for i in range(levels + 1)) + levels + 1
    try:
        doc = parse_text(text, name="bomb.yaml")
    except ConfigError as exc:
        _located(exc, "bomb.yaml")
        assert len(built) <= 501  # bounded work: it stopped at the limit, not at fanout**levels
        return
    assert expanded <= 500 or not flow  # only a document within the limit may succeed
    assert doc.data is not None


@pytest.mark.parametrize("via", ["file", "set"])
def test_a_billion_laughs_is_a_located_error_through_the_cli(tmp_path, via) -> None:
    """9**9 = 387 million values if expanded; the limit stops it after 100 000."""
    bomb = _bomb(9, 9)
    if via == "file":
        path = tmp_path / "bomb.yaml"
        path.write_text(IDEAL.read_text() + "x_bomb:\n" + _indent(bomb))
        res = _cli("validate", str(path))
        where = str(path)
    else:
        flow = "{" + bomb.strip().replace("\n", ", ") + "}"
        res = _cli("validate", str(IDEAL), "--set", f"description={flow}")
        where = "<--set>"
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and "MemoryError" not in res.stderr
    assert res.stderr.startswith(where + ":"), res.stderr
    assert "expands to more than 100000 values" in res.stderr


def _indent(text: str) -> str:
    return "".join("  " + line + "\n" for line in text.splitlines())


@FUZZ
@given(
    depth=st.integers(yamldoc.MAX_DEPTH + 1, 1500),
    kind=st.sampled_from(["flow_seq", "flow_map", "block_map", "block_seq", "mixed"]),
)
def test_deep_nesting_is_a_located_error_not_a_recursion_error(depth, kind) -> None:
    text = _nested(depth, kind)
    with pytest.raises(ConfigError) as info:
        parse_text(text, name="deep.yaml")
    _located(info.value, "deep.yaml")
    assert any(f"nested more than {yamldoc.MAX_DEPTH}" in p.message for p in info.value.problems)


@given(depth=st.integers(1, yamldoc.MAX_DEPTH - 1), kind=st.sampled_from(["flow_seq", "mixed"]))
@settings(max_examples=20, deadline=None)
def test_nesting_within_the_limit_parses(depth, kind) -> None:
    doc = parse_text(_nested(depth, kind))
    assert doc.data is not None


def _nested(depth: int, kind: str) -> str:
    if kind == "flow_seq":
        return "a: " + "[" * depth + "1" + "]" * depth + "\n"
    if kind == "flow_map":
        return "a: " + "{b: " * depth + "1" + "}" * depth + "\n"
    if kind == "mixed":
        opens = "".join("[" if i % 2 else "{k: " for i in range(depth))
        closes = "".join("]" if i % 2 else "}" for i in reversed(range(depth)))
        return "a: " + opens + "1" + closes + "\n"
    step = "- " if kind == "block_seq" else "b:"
    lines = ["a:"]
    for i in range(depth):
        lines.append("  " * (i + 1) + (step if kind == "block_seq" else "b:"))
    lines[-1] += " 1"
    if kind == "block_seq":  # block sequences nest on one line: "- - - 1"
        lines = ["a:", "  " + "- " * depth + "1"]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text",
    [
        "a: &a [1, *a]",
        "a: &a {b: *a}",
        "a: &a {b: [1, {c: *a}]}",
        "a: &a [&b [*a], *b]",
        "a: &a {<<: *a}",
        "a: &a\n  b: *a\n",
    ],
)
def test_a_recursive_alias_is_a_located_error(text) -> None:
    with pytest.raises(ConfigError) as info:
        parse_text(text, name="r.yaml")
    _located(info.value, "r.yaml")
    assert "recursive alias" in str(info.value)


@FUZZ
@given(
    anchors=st.lists(st.sampled_from(["&a ", "&b ", ""]), min_size=3, max_size=3),
    aliases=st.lists(st.sampled_from(["*a", "*b", "1", "[*a]", "{k: *b}"]), min_size=3, max_size=3),
)
def test_random_anchor_and_alias_graphs_end_cleanly(anchors, aliases) -> None:
    """Anchors placed around aliases at random: undefined, forward, self and mutual references
    all end in a located error or plain data, never a RecursionError."""
    text = (
        f"x: {anchors[0]}[{aliases[0]}, {anchors[1]}{{k: {aliases[1]}}}, "
        f"{anchors[2]}[{aliases[2]}]]\n"
    )
    try:
        parse_text(text, name="g.yaml")
    except ConfigError as exc:
        _located(exc, "g.yaml")


_JUNK = st.sampled_from(
    [
        "&x ",
        "*x",
        "<<: 5",
        "<<: *x",
        "!!binary ",
        "!include /dev/zero",
        "!include /proc/self/mem",
        ".nan",
        "-.inf",
        "1e999",
        "9" * 5000,
        "0x" + "f" * 5000,
        "\x00",
        "\ufeff",
        "\x1b[31m",
        "{",
        "[",
        "? ",
        "%YAML 1.1",
        "---",
        "true",
        '"1e-3"',
        "\t",
    ]
)


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(at=st.integers(0, 2000), junk=_JUNK, registries_seed=st.just(0))
def test_random_mutations_of_a_real_file_end_cleanly(
    registries, tmp_path, at, junk, registries_seed
) -> None:
    """Hostile fragments spliced into a real experiment: a located error or a model whose
    every float is finite."""
    text = IDEAL.read_text()
    at = at % (len(text) + 1)
    path = tmp_path / "m.yaml"
    path.write_text(text[:at] + junk + text[at:], encoding="utf-8")
    try:
        loaded = load_any(path, registries)
    except ConfigError as exc:
        _located(exc)
        return
    _all_finite(loaded.model.model_dump())


def _all_finite(data: object) -> None:
    if isinstance(data, float):
        assert math.isfinite(data)
    elif isinstance(data, dict):
        for v in data.values():
            _all_finite(v)
    elif isinstance(data, (list, tuple)):
        for v in data:
            _all_finite(v)


# --- files that are not YAML text -----------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (bytes(range(256)) * 4, "not UTF-8 text"),
        ("a: 1\n".encode("utf-16"), "UTF-16"),
        ("a: 1\n".encode("utf-16-le"), "not UTF-8 text"),
        (b"a: \x01\x02\x03", "not allowed in YAML text"),
        (b"\x89PNG\r\n\x1a\n" + bytes(100), "not UTF-8"),
    ],
)
def test_including_a_binary_or_utf16_file_is_a_located_error(tmp_path, content, expect) -> None:
    (tmp_path / "bad.yaml").write_bytes(content)
    main = tmp_path / "main.yaml"
    main.write_text("x: 1\nrobot:\n  spec: bad.yaml\n")
    with pytest.raises(ConfigError) as info:
        parse_file(main)
    _located(info.value)
    assert expect in str(info.value), str(info.value)
    first = info.value.problems[0]
    if "not allowed" not in expect:  # the include itself is blamed, at its line in main.yaml
        assert first.location.file.endswith("main.yaml") and first.location.line == 3


@pytest.mark.parametrize("target", ["/dev/zero", "/dev/urandom", "/proc/self/mem", "DIR", "FIFO"])
def test_including_a_device_fifo_folder_or_unreadable_file_is_a_located_error(
    tmp_path, target
) -> None:
    """/proc/self/mem is a regular file that cannot be read (EIO); the others are not regular
    files (reading /dev/zero never ends, a FIFO blocks for ever)."""
    if target == "DIR":
        target = str(tmp_path)
    elif target == "FIFO":
        target = str(tmp_path / "fifo")
        os.mkfifo(target)
    main = tmp_path / "main.yaml"
    main.write_text(f"a: 1\nb: !include {target}\n")
    with pytest.raises(ConfigError) as info:
        parse_file(main)
    _located(info.value, str(main))
    assert info.value.problems[0].location.line == 2
    assert "cannot include" in str(info.value)


def test_a_fifo_or_a_folder_as_the_experiment_is_refused_without_waiting(tmp_path) -> None:
    fifo = tmp_path / "exp.yaml"
    os.mkfifo(fifo)
    for args in (["validate", str(fifo)], ["run", str(fifo)], ["validate", str(tmp_path)]):
        res = _cli(*args)  # a FIFO nobody writes to would block open() for ever
        assert res.returncode == 2, res.stderr
        assert "not a regular file" in res.stderr or "directory" in res.stderr
        assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_an_oversized_file_is_refused(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(yamldoc, "MAX_FILE_BYTES", 1000)
    path = tmp_path / "big.yaml"
    path.write_text("a: " + "x" * 2000 + "\n")
    with pytest.raises(ConfigError, match="larger than"):
        parse_file(path)


# --- numbers are finite numbers -------------------------------------------------------------


def _float_leaves(data: object, path: tuple = ()) -> list[tuple[tuple, object]]:
    """(path, value) of every float in a dumped model; list items as ints in the path."""
    out = []
    if isinstance(data, float) and not isinstance(data, bool):
        out.append((path, data))
    elif isinstance(data, dict):
        for k, v in data.items():
            out += _float_leaves(v, (*path, k))
    elif isinstance(data, (list, tuple)):
        for i, v in enumerate(data):
            out += _float_leaves(v, (*path, i))
    return out


def _override(dump: dict, path: tuple, text: str) -> str:
    """A --set putting YAML `text` at `path`; a list item replaces its whole list (so the
    list exists even where the file left it to its default)."""
    import json

    *head, last = path
    if isinstance(last, int):
        items = _get(dump, tuple(head))
        values = [json.dumps(v) for v in items]
        values[last] = text
        return f"{_dotted(tuple(head))}=[{', '.join(values)}]"
    return f"{_dotted(path)}={text}"


def _get(data, path):
    for p in path:
        data = data[p]
    return data


def _dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else ("." if out else "") + str(p)
    return out


def _leaf_cases() -> list[tuple[str, str]]:
    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    cases = []
    for exp in (IDEAL, STABLE):
        dump = load_experiment(exp, registries).model.model_dump()
        for path, value in _float_leaves(dump):
            if isinstance(value, float) and math.isfinite(value):
                cases.append((exp.name, _dotted(path)))
    return cases


LEAVES = _leaf_cases()


def test_the_leaf_list_covers_the_named_fields() -> None:
    names = {leaf for _, leaf in LEAVES}
    for must in (
        "object.mass_kg",
        "object.stiffness_n_per_m",
        "robots.parallel.controller.gamma",
        "robots.parallel.motion.kp[0]",
        "safety.max_force_n",
        "rate_hz",
        "robots.parallel.sensor.cutoff_hz",
    ):
        assert must in names, must
    assert len(LEAVES) > 80


@pytest.mark.parametrize(
    "bad",
    [
        ".nan",
        '"1e-3"',
        *(
            pytest.param(b, marks=pytest.mark.slow)
            for b in (".inf", "-.inf", "true", "false", "'2'")
        ),
    ],
)
@pytest.mark.slow
def test_no_float_field_takes_a_non_finite_or_non_number(registries, bad) -> None:
    """Every float in both shipped experiments (their defaults too), one bad value each:
    refused, located at the --set."""
    from coopgrasp.builtins import default_registries

    dumps = {
        e.name: load_experiment(e, default_registries(plugins=False)).model.model_dump()
        for e in (IDEAL, STABLE)
    }
    exps = {IDEAL.name: IDEAL, STABLE.name: STABLE}
    leaked = []
    for exp_name, leaf in LEAVES:
        path = yamldoc.split_path(leaf)
        arg = _override(dumps[exp_name], path, bad)
        try:
            load_experiment(exps[exp_name], registries, [arg])
        except ConfigError as exc:
            _located(exc, "<--set>")
            text = str(exc)
            assert (
                "finite" in text
                or "expected a number" in text
                or "greater" in text
                or ("less" in text)
            ), text
            continue
        leaked.append(arg)
    assert not leaked, leaked


def test_kp_nan_from_the_file_is_located_in_the_file(registries, tmp_path) -> None:
    text = STABLE.read_text().replace("kp: [100.0, 100.0]", "kp: [.nan, 100.0]")
    path = tmp_path / "stable_grasp.yaml"
    path.write_text(text.replace("../robots/", str(ROOT / "robots") + "/"))
    with pytest.raises(ConfigError) as info:
        load_experiment(path, registries)
    (p,) = info.value.problems
    line = next(k for k, ln in enumerate(text.splitlines(), 1) if "kp: [.nan" in ln)
    assert str(p).startswith(f"{path}:{line}:")
    assert "robots.parallel.motion.kp[0]: must be a finite number" in str(p)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("true", "expected a number, got true"),
        ('"1e-3"', "expected a number, got the string '1e-3' (write numbers without quotes)"),
        ("'0.001'", "got the string '0.001'"),
        ("[0.001]", "valid number"),
    ],
)
def test_gamma_must_be_a_number(registries, value, message) -> None:
    with pytest.raises(ConfigError) as info:
        load_experiment(IDEAL, registries, [f"robots.parallel.controller.gamma={value}"])
    assert str(info.value).startswith("<--set>:1:34: error: robots.parallel.controller.gamma: ")
    assert message in str(info.value)


@pytest.mark.parametrize("seed", ["-1", "-100", str(2**64), "1.5", "true", '"3"'])
def test_a_bad_seed_is_a_located_error(registries, seed) -> None:
    with pytest.raises(ConfigError) as info:
        load_experiment(IDEAL, registries, [f"seed={seed}"])
    _located(info.value, "<--set>")
    assert info.value.problems[0].path == ("seed",)


@given(
    rate=st.sampled_from([100.0, 1000.0, 5000.0]),
    fraction=st.floats(1e-12, 0.499, allow_nan=False),
)
@settings(max_examples=40, deadline=None)
def test_a_duration_giving_no_tick_is_refused(rate, fraction) -> None:
    from coopgrasp.builtins import default_registries

    registries = default_registries(plugins=False)
    duration = fraction / rate  # rounds to zero ticks
    with pytest.raises(ConfigError) as info:
        load_experiment(IDEAL, registries, [f"rate_hz={rate}", f"duration_s={duration!r}"])
    (p,) = info.value.problems
    assert p.path == ("duration_s",) and p.location.file == "<--set>"
    assert "no control tick" in p.message
    ok = load_experiment(IDEAL, registries, [f"rate_hz={rate}", f"duration_s={1.0 / rate!r}"])
    assert ok.model.n_ticks == 1


@pytest.mark.parametrize(
    "merge", ["<<: 5", "<<: [1, 2]", "<<: text", "<<: [*base, 5]", "<<: ~", "<<: [[1]]"]
)
def test_a_merge_key_takes_mappings_only(merge) -> None:
    text = f"base: &base {{a: 1}}\nuse:\n  {merge}\n  b: 2\n"
    with pytest.raises(ConfigError) as info:
        parse_text(text, name="m.yaml")
    _located(info.value, "m.yaml")
    assert "'<<' merges a mapping" in str(info.value)
    assert info.value.problems[0].location.line == 3


@pytest.mark.parametrize("text", ["a: !foo {b: 1}", "a: !python/object [1]", "a: !x 1"])
def test_an_unknown_tag_is_a_located_error(text) -> None:
    with pytest.raises(ConfigError, match="unknown YAML tag") as info:
        parse_text(text, name="t.yaml")
    _located(info.value, "t.yaml")


def test_a_merge_of_mappings_still_works() -> None:
    doc = parse_text("a: &a {x: 1, y: 1}\nb: &b {y: 2}\nc: {<<: [*b, *a], z: 3}\nd: {<<: *a}\n")
    assert doc.data["c"] == {"y": 2, "x": 1, "z": 3} and doc.data["d"] == {"x": 1, "y": 1}


# --- errors of an override are located at the override ---------------------------------------


@pytest.mark.parametrize(
    "arg",
    [
        "name.foo=1",
        "robots.ghost.x=1",
        "robots.ghost={}",
        "duration_s.x.y=3",
        "robots.parallel.controller.nope=1",
        "robots.parallel.ghost_block.x=1",
        "object.position_m.x=1",
        "backend.type=nonsense",
    ],
)
def test_set_errors_point_at_the_set(registries, arg) -> None:
    with pytest.raises(ConfigError) as info:
        load_experiment(IDEAL, registries, ["description=ok", arg])
    _located(info.value, "<--set>")
    assert all(p.location.line == 2 for p in info.value.problems)  # the second --set


_KEYS = st.sampled_from(
    ["name", "duration_s", "robots", "parallel", "controller", "gamma", "object", "mass_kg"]
)


@FUZZ
@given(
    stem=st.lists(_KEYS, min_size=1, max_size=4),
    ghost=st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=6),
    value=st.sampled_from(["1", "{}", "[1, 2]", "x", "{a: 1}", ".nan"]),
)
def test_an_override_under_a_ghost_key_is_blamed_on_the_override(
    registries, stem, ghost, value
) -> None:
    """Whatever existing path it starts from, a --set that adds an unknown key errs only at
    the --set (the file was valid before it)."""
    arg = ".".join([*stem, f"zz_{ghost}"]) + f"={value}"
    try:
        load_experiment(IDEAL, registries, [arg])
    except ConfigError as exc:
        _located(exc, "<--set>")
    else:
        pytest.fail(f"{arg} was accepted")


@pytest.mark.parametrize("value", ["-5", "0", "1e-9", "nan", "inf"])
def test_duration_option_errors_name_the_option(value) -> None:
    res = _cli("run", str(IDEAL), "--duration", value, "--no-log", "-q")
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("<--duration>:1:1: error: duration_s: "), res.stderr
    assert "<--set>" not in res.stderr and "Traceback" not in res.stderr


def test_duration_and_set_lines_count_only_the_sets(registries) -> None:
    with pytest.raises(ConfigError) as info:
        load_experiment(
            IDEAL,
            registries,
            [("<--duration>", "duration_s=-1"), "object.mass_kg=-1"],
        )
    where = sorted(str(p.location) for p in info.value.problems)
    assert where[0].startswith("<--duration>:1:") and where[1].startswith("<--set>:1:")


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    edits=st.lists(
        st.tuples(st.integers(0, 10_000), st.integers(0, 255), st.sampled_from("fid")),
        min_size=1,
        max_size=6,
    )
)
def test_random_byte_edits_of_a_real_file_end_cleanly(registries, tmp_path, edits) -> None:
    """Bytes flipped, inserted or deleted anywhere (invalid UTF-8 and control bytes too)."""
    data = bytearray(STABLE.read_bytes().replace(b"../robots/", str(ROOT / "robots/").encode()))
    for pos, byte, kind in edits:
        pos %= len(data) + (kind == "i")
        if kind == "f" and pos < len(data):
            data[pos] ^= byte or 1
        elif kind == "i":
            data[pos:pos] = bytes([byte])
        elif pos < len(data):
            del data[pos]
    path = tmp_path / "b.yaml"
    path.write_bytes(bytes(data))
    try:
        loaded = load_any(path, registries)
    except ConfigError as exc:
        _located(exc)
        return
    _all_finite(loaded.model.model_dump())
