"""YAML to plain data, remembering where every key and value came from.

Scalars resolve by the YAML 1.2 core schema, not PyYAML's 1.1: `on`, `no`, `yes` stay strings
(a bool field still accepts them, as a user means) and `1e6` is a float. Duplicate keys are an
error. A string value under an include key (`spec:`) naming a .yaml file, or any scalar tagged
`!include`, is replaced by that file's content, resolved relative to the including file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from coopgrasp.config.base import LocatedStr
from coopgrasp.config.errors import ConfigError, Location, Problem

#: Mapping keys whose string value, if it names a .yaml/.yml file, includes that file.
INCLUDE_KEYS = frozenset({"spec"})
INCLUDE_TAG = "!include"

_NULL = re.compile(r"^(?:~|null|Null|NULL|)$")
_BOOL = {"true": True, "True": True, "TRUE": True, "false": False, "False": False, "FALSE": False}
_INT = re.compile(r"^[-+]?[0-9]+$")
_INT_HEX = re.compile(r"^0x[0-9a-fA-F]+$")
_INT_OCT = re.compile(r"^0o[0-7]+$")
_FLOAT = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
_INF = re.compile(r"^[-+]?\.(?:inf|Inf|INF)$")
_NAN = re.compile(r"^\.(?:nan|NaN|NAN)$")
_STD_TAG = "tag:yaml.org,2002:"

Path_ = tuple[str | int, ...]


def resolve_plain_scalar(text: str) -> Any:
    """The value of an untagged, unquoted YAML scalar under the YAML 1.2 core schema."""
    if _NULL.match(text):
        return None
    if text in _BOOL:
        return _BOOL[text]
    if _INT.match(text):
        return int(text)
    if _INT_HEX.match(text):
        return int(text, 16)
    if _INT_OCT.match(text):
        return int(text[2:], 8)
    if _FLOAT.match(text):
        return float(text)
    if _INF.match(text):
        return float("-inf") if text.startswith("-") else float("inf")
    if _NAN.match(text):
        return float("nan")
    return text


@dataclass
class LocatedDoc:
    """Plain data (dicts, lists, scalars) plus the source location of every key and value."""

    data: Any
    values: dict[Path_, Location] = field(default_factory=dict)  # where each value starts
    keys: dict[Path_, Location] = field(default_factory=dict)  # where each mapping key is
    files: list[Path] = field(default_factory=list)  # every file read, the root first

    def locate(self, path: Path_, *, key: bool = False) -> Location:
        """The location of `path`, or of its nearest located ancestor."""
        table = self.keys if key else self.values
        for n in range(len(path), -1, -1):
            loc = table.get(path[:n]) if n or not key else None
            if loc is None and key:
                loc = self.values.get(path[:n])
            if loc is not None:
                return loc
        root = str(self.files[0]) if self.files else "<input>"
        return Location(root, 1, 1)

    def problem(self, path: Path_, message: str, *, key: bool = False) -> Problem:
        """A Problem located at `path`."""
        return Problem(self.locate(path, key=key), path, message)


def _loc(mark: yaml.Mark, name: str, line_offset: int = 0, col_offset: int = 0) -> Location:
    return Location(name, mark.line + 1 + line_offset, mark.column + 1 + col_offset)


class _Builder:
    """Builds plain data from a composed YAML node tree, collecting located problems."""

    def __init__(self, doc: LocatedDoc, problems: list[Problem]) -> None:
        self.doc = doc
        self.problems = problems

    def parse(
        self,
        text: str,
        name: str,
        source: Path | None,
        prefix: Path_,
        *,
        stack: tuple[Path, ...] = (),
        col_offset: int = 0,
        line_offset: int = 0,
    ) -> Any:
        try:
            nodes = list(yaml.compose_all(text, Loader=_Loader))
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            loc = _loc(mark, name, line_offset, col_offset) if mark else Location(name, 1, 1)
            what = " ".join(s for s in (exc.context, exc.problem) if s)
            self.problems.append(Problem(loc, prefix, f"YAML syntax: {what}"))
            return None
        except yaml.YAMLError as exc:
            self.problems.append(Problem(Location(name, 1, 1), prefix, f"YAML: {exc}"))
            return None
        if len(nodes) > 1:
            loc = _loc(nodes[1].start_mark, name, line_offset, col_offset)
            self.problems.append(Problem(loc, prefix, "one YAML document per file, found more"))
        if not nodes:
            self.doc.values.setdefault(prefix, Location(name, 1 + line_offset, 1 + col_offset))
            return None
        ctx = (name, source, stack, line_offset, col_offset)
        return self.node(nodes[0], prefix, ctx)

    def node(self, node: yaml.Node, path: Path_, ctx: tuple[Any, ...]) -> Any:
        name, source, stack, line_offset, col_offset = ctx
        self.doc.values[path] = _loc(node.start_mark, name, line_offset, col_offset)
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, path, ctx)
        if isinstance(node, yaml.SequenceNode):
            return [self.node(item, (*path, i), ctx) for i, item in enumerate(node.value)]
        if isinstance(node, yaml.MappingNode):
            return self.mapping(node, path, ctx)
        return None  # pragma: no cover - yaml has no other node kinds

    def scalar(self, node: yaml.ScalarNode, path: Path_, ctx: tuple[Any, ...]) -> Any:
        name, source, *_ = ctx
        if node.tag == INCLUDE_TAG:
            return self.include(node, path, ctx)
        if not node.tag.startswith(_STD_TAG) and node.tag != "!":
            self.problems.append(
                Problem(self.doc.values[path], path, f"unknown YAML tag {node.tag!r}")
            )
            return None
        if node.style is None:  # plain scalar: YAML 1.2 core resolution
            value = resolve_plain_scalar(node.value)
            return LocatedStr(value, source) if isinstance(value, str) else value
        return LocatedStr(node.value, source)

    def mapping(self, node: yaml.MappingNode, path: Path_, ctx: tuple[Any, ...]) -> dict:
        name, source, stack, line_offset, col_offset = ctx
        out: dict[str, Any] = {}
        seen: dict[str, Location] = {}
        for key_node, value_node in node.value:
            key_loc = _loc(key_node.start_mark, name, line_offset, col_offset)
            if not isinstance(key_node, yaml.ScalarNode):
                self.problems.append(Problem(key_loc, path, "mapping keys must be plain names"))
                continue
            key = str(key_node.value)
            if key == "<<":  # YAML merge key: entries already written win
                merged = self.node(value_node, path, ctx)
                for item in merged if isinstance(merged, list) else [merged]:
                    if isinstance(item, dict):
                        for k, v in item.items():
                            out.setdefault(k, v)
                continue
            sub = (*path, key)
            if key in seen:
                first = seen[key]
                self.problems.append(
                    Problem(
                        key_loc, sub, f"duplicate key '{key}' (first defined at line {first.line})"
                    )
                )
                continue
            seen[key] = key_loc
            self.doc.keys[sub] = key_loc
            if (
                key in INCLUDE_KEYS
                and isinstance(value_node, yaml.ScalarNode)
                and value_node.tag != INCLUDE_TAG
                and value_node.value.endswith((".yaml", ".yml"))
            ):
                self.doc.values[sub] = _loc(value_node.start_mark, name, line_offset, col_offset)
                out[key] = self.include(value_node, sub, ctx)
            else:
                out[key] = self.node(value_node, sub, ctx)
        return out

    def include(self, node: yaml.ScalarNode, path: Path_, ctx: tuple[Any, ...]) -> Any:
        name, source, stack, *_ = ctx
        target = Path(node.value).expanduser()
        if not target.is_absolute():
            target = (source.parent if source else Path.cwd()) / target
        here = self.doc.values[path]
        if not target.is_file():
            self.problems.append(Problem(here, path, f"included file not found: {target}"))
            return None
        target = target.resolve()
        if target in stack:
            self.problems.append(Problem(here, path, f"include cycle through {target}"))
            return None
        if target not in self.doc.files:
            self.doc.files.append(target)
        text = target.read_text(encoding="utf-8")
        return self.parse(text, str(target), target, path, stack=(*stack, target))


class _Loader(yaml.SafeLoader):
    """Composes nodes only; scalar resolution is ours (YAML 1.2 core)."""


def parse_file(path: Path) -> LocatedDoc:
    """Parse a YAML file (and its includes) into a LocatedDoc; raises ConfigError."""
    path = Path(path)
    doc = LocatedDoc(data=None)
    problems: list[Problem] = []
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(
            [Problem(Location(str(path), 1, 1), (), f"cannot read: {exc.strerror}")]
        ) from None
    except UnicodeDecodeError:
        raise ConfigError([Problem(Location(str(path), 1, 1), (), "not UTF-8 text")]) from None
    doc.files.append(path.resolve())
    doc.data = _Builder(doc, problems).parse(text, str(path), path.resolve(), ())
    if problems:
        raise ConfigError(problems)
    return doc


def parse_text(text: str, name: str = "<string>", source: Path | None = None) -> LocatedDoc:
    """Parse YAML text into a LocatedDoc; relative includes resolve against `source`."""
    doc = LocatedDoc(data=None)
    problems: list[Problem] = []
    doc.data = _Builder(doc, problems).parse(text, name, source, ())
    if problems:
        raise ConfigError(problems)
    return doc


_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def split_path(text: str) -> Path_:
    """'robots.left.events[1].t_s' or 'events.1.t_s' -> ('robots', 'left', 'events', 1, 't_s')."""
    parts: list[str | int] = []
    pos = 0
    for m in _PART.finditer(text):
        if text[pos : m.start()] not in ("", "."):
            raise ValueError(f"cannot parse path {text!r}")
        name, index = m.groups()
        parts.append(int(index) if index is not None else (int(name) if name.isdigit() else name))
        pos = m.end()
    if pos != len(text) or not parts:
        raise ValueError(f"cannot parse path {text!r}")
    return tuple(parts)


def apply_override(doc: LocatedDoc, arg: str, index: int = 1) -> None:
    """Apply one `--set path.to.key=value` (value parsed as YAML) to `doc` in place."""
    name = "<--set>"
    key_text, eq, value_text = arg.partition("=")
    if not eq:
        loc = Location(name, index, 1)
        raise ConfigError([Problem(loc, (), f"--set needs path=value, got {arg!r}")])
    try:
        path = split_path(key_text.strip())
    except ValueError as exc:
        raise ConfigError([Problem(Location(name, index, 1), (), str(exc))]) from None
    problems: list[Problem] = []
    sub = LocatedDoc(data=None)
    value = _Builder(sub, problems).parse(
        value_text,
        name,
        Path.cwd() / "--set",
        path,
        line_offset=index - 1,
        col_offset=len(key_text) + 1,
    )
    if problems:
        raise ConfigError(problems)
    if doc.data is None:
        doc.data = {}
    container = doc.data
    for depth, part in enumerate(path[:-1]):
        nxt = path[depth + 1]
        if isinstance(container, dict) and isinstance(part, str):
            if not isinstance(container.get(part), (dict, list)):
                container[part] = [] if isinstance(nxt, int) else {}
            container = container[part]
        elif isinstance(container, list) and isinstance(part, int) and part < len(container):
            container = container[part]
        else:
            loc = Location(name, index, 1)
            raise ConfigError([Problem(loc, path[: depth + 1], "no such list item or key to set")])
    last = path[-1]
    if isinstance(container, dict):
        container[str(last)] = value
    elif isinstance(container, list) and isinstance(last, int) and last <= len(container):
        if last == len(container):
            container.append(value)
        else:
            container[last] = value
    else:
        raise ConfigError(
            [Problem(Location(name, index, 1), path, "no such list item or key to set")]
        )
    for table in (doc.values, doc.keys):
        for p in [p for p in table if p[: len(path)] == path]:
            del table[p]
    doc.values.update(sub.values)
    doc.keys[path] = Location(name, index, 1)
