"""Includes stay inside the experiment's project and cost bounded work (issue 25)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from coopgrasp.config import yamldoc
from coopgrasp.config.errors import ConfigError
from coopgrasp.config.load import load_experiment
from coopgrasp.config.yamldoc import parse_file
from tests.conftest import ROOT, run_cli

IDEAL = ROOT / "experiments" / "ideal_grasp.yaml"


def _project(tmp_path: Path, line: str) -> Path:
    """project/{robots/, experiments/e.yaml}: the ideal experiment with `line` appended."""
    (tmp_path / "project" / "robots" / "r").mkdir(parents=True)
    exp = tmp_path / "project" / "experiments" / "e.yaml"
    exp.parent.mkdir()
    exp.write_text(IDEAL.read_text() + line + "\n")
    return exp


def _secret(folder: Path, name: str = "secret.yaml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    secret = folder / name
    secret.write_text('"SECRET-KEY-MATERIAL"\n')
    return secret


def _refused(exp: Path, needle: str, **kwargs: object) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        parse_file(exp, **kwargs)
    (p,) = info.value.problems
    assert p.location.file == str(exp) and p.location.line == len(exp.read_text().splitlines())
    assert p.path == ("description",)
    assert "cannot include" in p.message and needle in p.message, p.message
    assert "SECRET" not in str(info.value)
    return info.value


def test_a_home_folder_include_is_refused(tmp_path, monkeypatch) -> None:
    home = tmp_path / "home"
    _secret(home / ".ssh", "id_ed25519")
    monkeypatch.setenv("HOME", str(home))
    exp = _project(tmp_path, "description: !include ~/.ssh/id_ed25519")
    _refused(exp, "a home folder ('~')")


def test_an_absolute_path_outside_the_project_is_refused_unless_a_root_names_it(tmp_path) -> None:
    secret = _secret(tmp_path / "elsewhere")
    exp = _project(tmp_path, f"description: !include {secret}")
    _refused(exp, "an absolute path outside the experiment's project", include_roots=())
    doc = parse_file(exp, include_roots=[tmp_path / "elsewhere"])
    assert doc.data["description"] == "SECRET-KEY-MATERIAL"


@pytest.mark.parametrize("written", ["../../elsewhere/secret.yaml", "link.yaml", "/etc/passwd"])
def test_escapes_by_dot_dot_symlink_or_system_file_are_refused(tmp_path, written) -> None:
    secret = _secret(tmp_path / "elsewhere")
    exp = _project(tmp_path, f"description: !include {written}")
    (exp.parent / "link.yaml").symlink_to(secret)
    _refused(exp, "outside the experiment's project")


def test_the_project_and_the_shipped_robots_are_inside(tmp_path) -> None:
    """The experiment's folder, the parent holding robots/ (`../robots/...`) and the robots
    coopgrasp ships (absolute, as tests and notebooks write them) may be included."""
    exp = _project(tmp_path, "description: !include ../robots/r/text.yaml")
    _secret(tmp_path / "project" / "robots" / "r", "text.yaml")
    assert parse_file(exp).data["description"] == "SECRET-KEY-MATERIAL"
    text = exp.read_text().replace("../robots/r/text.yaml", "here.yaml")
    exp.write_text(text + f"extra:\n  spec: {ROOT / 'robots' / 'planar_3r' / 'robot.yaml'}\n")
    _secret(exp.parent, "here.yaml")
    doc = parse_file(exp)
    assert doc.data["extra"]["spec"]["urdf"]


def test_every_shipped_experiment_still_loads(registries) -> None:
    for exp in sorted((ROOT / "experiments").glob("*.yaml")):
        if "axes:" in exp.read_text():
            continue  # a sweep
        load_experiment(exp, registries)


def test_the_cli_refuses_with_a_located_error_and_include_root_allows(tmp_path) -> None:
    secret = _secret(tmp_path / "elsewhere")
    exp = _project(tmp_path, f"description: !include {secret}")
    res = run_cli("validate", exp, cwd=ROOT)
    assert res.returncode == 2, res.stdout + res.stderr
    line = len(exp.read_text().splitlines())
    assert res.stderr.startswith(f"{exp}:{line}:14: error: description: cannot include"), res.stderr
    assert "--include-root" in res.stderr and "SECRET" not in res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    res = run_cli("validate", exp, "--include-root", tmp_path / "elsewhere", cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


def test_the_api_takes_include_roots(tmp_path) -> None:
    from coopgrasp import api

    secret = _secret(tmp_path / "elsewhere")
    exp = _project(tmp_path, f"description: !include {secret}")
    with pytest.raises(ConfigError):
        api.load(exp)
    loaded = api.load(exp, include_roots=[tmp_path / "elsewhere"])
    assert loaded.config.description == "SECRET-KEY-MATERIAL"
    again = loaded.with_overrides({"seed": 3})
    assert again.config.seed == 3


# --- include bombs ---------------------------------------------------------------------------


class _Reads:
    """Counts read_config_text calls; more than `limit` is the unbounded re-reading."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, limit: int = 10) -> None:
        self.n, self.limit = 0, limit
        self.real = yamldoc.read_config_text
        monkeypatch.setattr(yamldoc, "read_config_text", self)

    def __call__(self, path: Path) -> str:
        self.n += 1
        if self.n > self.limit:
            raise RuntimeError(f"{path} read {self.n} times: includes are not cached")
        return self.real(path)


def _big(tmp_path: Path) -> Path:
    big = tmp_path / "big.yaml"
    big.write_text('"' + "x" * (4 * 1024 * 1024 - 16) + '"\n')
    return big


def test_an_alias_bomb_of_one_include_is_refused_after_one_read(tmp_path, monkeypatch) -> None:
    _big(tmp_path)
    main = tmp_path / "main.yaml"
    main.write_text("a: &a !include big.yaml\nb: [" + ", ".join(["*a"] * 1000) + "]\n")
    assert len(main.read_bytes()) < 4200
    reads = _Reads(monkeypatch)
    with pytest.raises(ConfigError) as info:
        parse_file(main)
    assert reads.n == 2  # main.yaml and big.yaml, once
    (p,) = info.value.problems
    # an alias is located at its anchor, the include; the path says which alias
    assert p.location.file == str(main) and p.location.line == 1 and p.path[0] == "b"
    assert "grows past 16 MiB of text" in p.message and "include bomb" in p.message


def test_many_plain_includes_of_one_file_are_refused_after_one_read(tmp_path, monkeypatch) -> None:
    _big(tmp_path)
    main = tmp_path / "main.yaml"
    main.write_text("".join(f"k{i}: !include big.yaml\n" for i in range(200)))
    assert len(main.read_bytes()) < 5000
    reads = _Reads(monkeypatch)
    with pytest.raises(ConfigError) as info:
        parse_file(main)
    assert reads.n == 2
    (p,) = info.value.problems
    assert p.location.line == 5  # the fifth 4 MiB include passes 16 MiB
    assert "grows past 16 MiB" in p.message


def test_an_inline_alias_bomb_of_text_is_refused(tmp_path) -> None:
    main = tmp_path / "main.yaml"
    main.write_text('a: &a "' + "y" * 1_000_000 + '"\nb: [' + ", ".join(["*a"] * 100) + "]\n")
    with pytest.raises(ConfigError) as info:
        parse_file(main)
    assert "grows past 16 MiB" in str(info.value)


def test_an_include_used_twice_is_the_same_data(tmp_path, monkeypatch) -> None:
    (tmp_path / "part.yaml").write_text("k: [1, 2, {x: 3}]\n")
    main = tmp_path / "main.yaml"
    main.write_text(
        "a: !include part.yaml\nb: !include part.yaml\nc: &c !include part.yaml\nd: *c\n"
    )
    reads = _Reads(monkeypatch)
    doc = parse_file(main)
    assert reads.n == 2
    assert (
        doc.data["a"] == doc.data["b"] == doc.data["c"] == doc.data["d"] == {"k": [1, 2, {"x": 3}]}
    )
    # each use keeps its own locations in part.yaml
    assert doc.values[("b", "k", 2, "x")].file.endswith("part.yaml")
    assert doc.values[("d", "k", 2, "x")].line == 1


def test_devices_stay_refused_inside_a_named_root(tmp_path) -> None:
    main = tmp_path / "main.yaml"
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    main.write_text(f"a: !include /dev/zero\nb: !include {fifo}\n")
    with pytest.raises(ConfigError) as info:
        parse_file(main, include_roots=[Path("/dev")])
    messages = [p.message for p in info.value.problems]
    assert len(messages) == 2 and all("not a regular file" in m for m in messages), messages


def test_an_include_typed_on_the_command_line_reads_where_the_user_points(tmp_path) -> None:
    """`--set robots.serial.spec=!include /elsewhere/robot.yaml`: the user's own choice on the
    command line is read; an include inside that file stays confined to its project."""
    import shutil

    from coopgrasp.builtins import default_registries
    from coopgrasp.config.errors import ConfigError
    from coopgrasp.config.load import load_experiment

    robot_dir = ROOT / "robots" / "planar_3r"
    copy = tmp_path / "planar_3r"
    shutil.copytree(robot_dir, copy)
    registries = default_registries(plugins=False)
    exp = ROOT / "experiments" / "stable_grasp.yaml"
    spec = f"robots.serial.spec=!include {copy / 'robot.yaml'}"
    loaded = load_experiment(exp, registries, ["duration_s=1", spec])
    assert str(copy) in repr(loaded.model.robots["serial"].spec)  # the copy's URDF path
    secret = tmp_path / "secret.yaml"
    secret.write_text("name: stolen\n")
    (copy / "robot.yaml").write_text(
        (copy / "robot.yaml").read_text() + f"\nnotes: !include {secret.parent.parent}/x.yaml\n"
    )
    with pytest.raises(ConfigError) as info:
        load_experiment(exp, registries, ["duration_s=1", spec])
    assert "outside the experiment's project" in str(info.value)
