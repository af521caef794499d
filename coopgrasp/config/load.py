"""YAML file -> validated config model, with every mistake reported at its file:line:col."""

from __future__ import annotations

import difflib
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from coopgrasp.config.base import NotANumber
from coopgrasp.config.errors import ConfigError, Problem
from coopgrasp.config.schema import RobotSpec, experiment_model
from coopgrasp.config.yamldoc import LocatedDoc, Path_, apply_override, parse_file
from coopgrasp.registry import Registries


@dataclass(frozen=True)
class Loaded:
    """A validated model and the located document it came from (for later located errors)."""

    model: Any  # the validated pydantic model
    doc: LocatedDoc  # source locations of every key and value

    def problem(self, path: Path_, message: str) -> Problem:
        """A Problem at `path` in the source files (for checks after validation)."""
        return self.doc.problem(path, message)


def _fields_at(model: Any, loc: Sequence[str | int]) -> list[str] | None:
    """Field names of the model reached by following a pydantic error `loc` through `model`."""
    tp: Any = model
    for part in loc:
        tp = _strip(tp)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            if isinstance(part, str) and part in tp.model_fields:
                tp = tp.model_fields[part].annotation
                continue
            if "type" in tp.model_fields and typing.get_args(
                tp.model_fields["type"].annotation
            ) == (part,):
                continue  # the tag of a one-member union
            return None
        origin = typing.get_origin(tp)
        args = typing.get_args(tp)
        if origin is dict:
            tp = args[1]
        elif origin in (list, tuple):
            tp = args[0]
        elif origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
            tp = _union_member(args, part)
            if tp is None:
                return None
        else:
            return None
    tp = _strip(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return list(tp.model_fields)
    return None


def _strip(tp: Any) -> Any:
    while typing.get_origin(tp) is typing.Annotated:
        tp = typing.get_args(tp)[0]
    args = typing.get_args(tp)
    if typing.get_origin(tp) is typing.Union and type(None) in args and len(args) == 2:
        tp = next(a for a in args if a is not type(None))
    return tp


def _has_tag(cls: Any, tag: Any) -> bool:
    """Whether `cls` is a component model whose `type:` Literal is `tag`."""
    fields = getattr(cls, "model_fields", {})  # getattr-ok: any type of a union
    return "type" in fields and typing.get_args(fields["type"].annotation) == (tag,)


def _union_member(args: tuple[Any, ...], tag: Any) -> Any:
    return next((_strip(a) for a in args if _has_tag(_strip(a), tag)), None)


def problems_from_validation(exc: ValidationError, doc: LocatedDoc, model: Any) -> list[Problem]:
    """Map each pydantic error to the key or value it is about, with a fix where one is known."""
    problems: list[Problem] = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        kind = err["type"]
        msg = err["msg"]
        path = _data_path(doc.data, loc, keep_last=kind in ("missing", "extra_forbidden"))
        if kind == "missing":
            if isinstance(loc[-1], int):
                msg = f"too few items: item [{loc[-1]}] is missing"
            else:
                msg = f"missing required field '{loc[-1]}'"
            problems.append(doc.problem(path, msg))
            continue
        if kind == "extra_forbidden":
            options = _fields_at(model, loc[:-1]) or []
            hint = difflib.get_close_matches(str(loc[-1]), options, n=1)
            fix = (
                f"; did you mean '{hint[0]}'?"
                if hint
                else (f"; allowed: {', '.join(options)}" if options else "")
            )
            problems.append(doc.problem(path, f"unknown key '{loc[-1]}'{fix}", key=True))
            continue
        if kind in ("union_tag_invalid", "union_tag_not_found"):
            tag_path = (*path, "type")
            at = tag_path if tag_path in doc.values else path
            ctx = err.get("ctx", {})
            if kind == "union_tag_invalid":
                tags = [t.strip(" '") for t in str(ctx.get("expected_tags", "")).split(",")]
                hint = difflib.get_close_matches(str(ctx.get("tag")), tags, n=1)
                msg = f"unknown type '{ctx.get('tag')}'; known types: {', '.join(tags)}"
                if hint:
                    msg += f" (did you mean '{hint[0]}'?)"
            else:
                msg = "missing 'type:' (which kind of component this is)"
            problems.append(doc.problem(at, msg))
            continue
        if isinstance(err.get("input"), NotANumber):
            msg = err["input"].why
        elif msg == "Input should be a finite number":
            msg = "must be a finite number (not .inf or .nan)"
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, ") :]
        problems.append(doc.problem(path, msg))
    return _drop_explained_missing(problems)


def _drop_explained_missing(problems: list[Problem]) -> list[Problem]:
    """A misspelled key also makes its field missing; report only the misspelling."""
    meant = {
        (*p.path[:-1], p.message.split("did you mean '")[1].rstrip("'?"))
        for p in problems
        if "did you mean '" in p.message and p.message.startswith("unknown key")
    }
    return [
        p for p in problems if not (p.message.startswith("missing required") and p.path in meant)
    ]


def _data_path(data: Any, loc: tuple[Any, ...], *, keep_last: bool) -> Path_:
    """Follow an error `loc` through the data, skipping union tags and validator names.

    With `keep_last`, the last part is kept even if absent from the data (a missing field).
    """
    path: list[str | int] = []
    cur = data
    for part in loc:
        in_dict = isinstance(cur, dict) and part in cur
        in_list = isinstance(cur, list) and isinstance(part, int) and 0 <= part < len(cur)
        if in_dict or in_list:
            path.append(part)
            cur = cur[part]
        elif keep_last and part is loc[-1] and not isinstance(part, int):
            path.append(part)
    return tuple(path)


def validate_doc(doc: LocatedDoc, model: type[BaseModel]) -> Any:
    """Validate a located document against `model`; raise located ConfigError."""
    if not isinstance(doc.data, dict):
        raise ConfigError([doc.problem((), "expected a mapping of keys at the top of the file")])
    try:
        return model.model_validate(doc.data)
    except ValidationError as exc:
        raise ConfigError(problems_from_validation(exc, doc, model)) from None


#: An override: `path=value` from `--set`, or (source, `path=value`) from a named option such
#: as ("<--duration>", "duration_s=5"), so that its errors name that option.
Override = str | tuple[str, str]


def _experiment(
    doc: LocatedDoc,
    registries: Registries,
    overrides: Sequence[Override],
    backend: str | None = None,
) -> Loaded:
    n_set = 0
    later: list[tuple[str, int, str]] = []  # `--set backend.*` with --backend: after the swap
    for arg in overrides:
        text, source = (arg[1], arg[0]) if isinstance(arg, tuple) else (arg, "<--set>")
        if source == "<--set>":
            n_set += 1
        if backend is not None and _sets_backend(text):
            later.append((text, n_set, source))
        else:
            apply_override(doc, text, n_set, source=source)
    if backend is not None:
        swap_backend(doc, backend, registries)
        # applied to the new backend's block: a key it lacks is an error located at the --set
        for text, index, source in later:
            apply_override(doc, text, index, source=source)
    model = validate_doc(doc, experiment_model(registries))
    if model.n_ticks < 1:
        raise ConfigError(
            [
                doc.problem(
                    ("duration_s",),
                    f"{model.duration_s:g} s at rate_hz {model.rate_hz:g} is no control tick; "
                    f"run for at least one period ({model.dt_s:g} s)",
                )
            ]
        )
    loaded = Loaded(model, doc)
    _check_steps_per_tick(loaded)
    if backend is not None:
        _check_robot_models(loaded, backend)
    return loaded


def _sets_backend(arg: str) -> bool:
    """Does this `path=value` override write into the `backend:` block?"""
    key = arg.partition("=")[0].strip()
    return key == "backend" or key.startswith("backend.")


def _check_steps_per_tick(loaded: Loaded) -> None:
    """A physics step so fine that a control tick is more than MAX_STEPS_PER_TICK steps is
    refused at `backend.time_step_s`, naming both numbers."""
    from coopgrasp.config.components import (
        MAX_STEPS_PER_TICK,
        MujocoBackendConfig,
        PybulletBackendConfig,
    )

    exp = loaded.model
    if not isinstance(exp.backend, (PybulletBackendConfig, MujocoBackendConfig)):
        return
    step = exp.backend.time_step_s
    steps = exp.dt_s / step
    if steps > MAX_STEPS_PER_TICK * (1 + 1e-9):
        message = (
            f"time_step_s {step:g} s is {steps:.4g} physics steps per control tick of "
            f"{exp.dt_s:g} s (rate_hz {exp.rate_hz:g}); at most {MAX_STEPS_PER_TICK} are "
            f"allowed: use time_step_s >= {exp.dt_s / MAX_STEPS_PER_TICK:g} s"
        )
        raise ConfigError([loaded.problem(("backend", "time_step_s"), message)])


def swap_backend(doc: LocatedDoc, backend: str, registries: Registries) -> None:
    """Replace the document's `backend:` block by `{type: backend}`: that backend's defaults
    (`--backend NAME`)."""
    known = [entry.tag for entry in registries.backend]
    if backend not in known:
        hint = difflib.get_close_matches(backend, known, n=1)
        fix = f" (did you mean '{hint[0]}'?)" if hint else ""
        message = f"--backend: unknown backend '{backend}'; known: {', '.join(known)}{fix}"
        raise ConfigError([doc.problem(("backend",), message)])
    if not isinstance(doc.data, dict):
        return  # validation reports the malformed file
    doc.data["backend"] = {"type": backend}
    for table in (doc.values, doc.keys):
        for p in [p for p in table if p[:1] == ("backend",)]:
            del table[p]


def _check_robot_models(loaded: Loaded, backend: str) -> None:
    """A backend of robot models cannot run point fingers: refuse in one line."""
    from coopgrasp.config.components import RobotModelBackendConfig

    exp = loaded.model
    if not isinstance(exp.backend, RobotModelBackendConfig):
        return
    points = [name for name, entry in exp.robots.items() if entry.spec is None]
    if points:
        message = (
            f"--backend {backend}: robots {', '.join(points)} are point fingers (no spec:), "
            "which only the ideal backend simulates"
        )
        raise ConfigError([loaded.problem(("robots",), message)])


def file_kind(data: Any) -> str:
    """What a parsed YAML file is by its top-level keys: 'experiment', 'sweep' (has `axes:`) or
    'robot' (a robot.yaml: has `urdf:`)."""
    data = data if isinstance(data, dict) else {}
    if "robots" in data:
        return "experiment"
    if "axes" in data:
        return "sweep"
    if "urdf" in data:
        return "robot"
    return "experiment"


#: the command that takes each kind of file, and the key that gives the kind away
COMMAND_FOR = {
    "experiment": ("run", "robots:"),
    "sweep": ("sweep", "axes:"),
    "robot": ("", "urdf:"),
}


def wrong_kind(doc: LocatedDoc, path: Path, expected: str) -> ConfigError | None:
    """A one-line error if the file is not of the `expected` kind, naming the right command."""
    kind = file_kind(doc.data)
    if kind == expected:
        return None
    command, key = COMMAND_FOR[kind]
    fix = (
        f"use `coopgrasp {command} {path}`"
        if command
        else f"an experiment names it under a robot's `spec:` ({expected} files need "
        f"`{COMMAND_FOR[expected][1]}`)"
    )
    article = "an" if kind[0] in "aeiou" else "a"
    return ConfigError([doc.problem((), f"this is {article} {kind} file (it has `{key}`): {fix}")])


def load_experiment(
    path: str | Path,
    registries: Registries,
    overrides: Sequence[Override] = (),
    backend: str | None = None,
    include_roots: Sequence[str | Path] = (),
) -> Loaded:
    """Parse, override (`--set` strings) and validate an experiment file; `backend` swaps in
    that backend's defaults (`--backend NAME`). Includes read files below the experiment's
    project, installed description packages and `include_roots` (`--include-root DIR`)."""
    doc = parse_file(Path(path), [Path(r) for r in include_roots])
    err = wrong_kind(doc, Path(path), "experiment")
    if err is not None:
        raise err
    return _experiment(doc, registries, overrides, backend)


def load_robot_spec(path: str | Path, include_roots: Sequence[str | Path] = ()) -> Loaded:
    """Parse and validate a robot.yaml on its own (includes as in `load_experiment`)."""
    doc = parse_file(Path(path), [Path(r) for r in include_roots])
    return Loaded(validate_doc(doc, RobotSpec), doc)


def load_any(
    path: str | Path,
    registries: Registries,
    overrides: Sequence[Override] = (),
    backend: str | None = None,
    include_roots: Sequence[str | Path] = (),
) -> Loaded:
    """Validate a file as whatever it is: an experiment, a robot spec (has `urdf:`) or a sweep
    (has `axes:`); `backend` applies to experiments (`--backend NAME`); `include_roots` as in
    `load_experiment`."""
    doc = parse_file(Path(path), [Path(r) for r in include_roots])
    data = doc.data if isinstance(doc.data, dict) else {}
    if "urdf" in data and "robots" not in data:
        return Loaded(validate_doc(doc, RobotSpec), doc)
    if "axes" in data and "robots" not in data:
        from coopgrasp.config.sweep import SweepConfig

        return Loaded(validate_doc(doc, SweepConfig), doc)
    return _experiment(doc, registries, overrides, backend)
