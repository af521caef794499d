"""YAML to plain data, remembering where every key and value came from.

Scalars resolve by the YAML 1.2 core schema, not PyYAML's 1.1: `on`, `no`, `yes` stay strings
(a bool field still accepts them, as a user means) and `1e6` is a float. Duplicate keys are an
error. A string value under an include key (`spec:`) naming a .yaml file, or any scalar tagged
`!include`, is replaced by that file's content, resolved relative to the including file.

Hostile input ends in a located error after bounded work: files are regular, UTF-8 and at most
`MAX_FILE_BYTES`; nesting is at most `MAX_DEPTH` deep (checked while composing, so a 1000-deep
document is no RecursionError); aliases are expanded into at most `MAX_VALUES` values in all
(a billion-laughs document stops there), and an alias inside its own anchor is refused.
Each included file is read and parsed once (an alias of an `!include` reuses it), and the text
a document builds (scalars, includes and aliases expanded) is at most `MAX_TEXT_BYTES`.

Includes stay inside the experiment's project: its own folder, the nearest parent folder
holding a `robots/` folder (the shipped experiments include `../robots/...`), and the installed
description packages; `~`, other absolute paths and symlinks out of those roots are refused
unless the caller names another root (`--include-root DIR`; `include_roots=` in the API).
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from coopgrasp.config.base import LocatedStr
from coopgrasp.config.errors import ConfigError, Location, Problem, dotted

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

#: Largest config file read (bytes); experiment files are a few kB.
MAX_FILE_BYTES = 4 * 1024 * 1024
#: Deepest nesting of mappings and lists (an experiment needs about 8).
MAX_DEPTH = 64
#: Most values one document (with its includes and aliases expanded) may hold.
MAX_VALUES = 100_000
#: Most nested includes (a chain of files including each other).
MAX_INCLUDE_DEPTH = 16
#: Most text (characters of scalars, counted each time an alias or include builds them) one
#: document may build: an experiment is a few kB; 1000 aliases of a 4 MiB include are 4 GB.
MAX_TEXT_BYTES = 16 * 1024 * 1024

Path_ = tuple[str | int, ...]


def resolve_plain_scalar(text: str) -> Any:
    """The value of an untagged, unquoted YAML scalar under the YAML 1.2 core schema."""
    if _NULL.match(text):
        return None
    if text in _BOOL:
        return _BOOL[text]
    if _INT.match(text):
        if len(text.lstrip("+-")) > 4000:  # Python refuses longer int strings
            raise ValueError("integer has too many digits")
        return int(text)
    if _INT_HEX.match(text) or _INT_OCT.match(text):
        if len(text) > 4000:
            raise ValueError("integer has too many digits")
        return int(text[2:], 16 if text[1] == "x" else 8)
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
    include_roots: list[Path] = field(default_factory=list)  # folders includes may read below
    # a value typed on the command line (--set): its own `!include FILE` is the user's choice,
    # read wherever it is; what that file includes is confined to FILE's project
    typed: bool = False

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


class _TooMuch(Exception):
    """The document is over a limit: stop building (the problem is already recorded)."""


def read_config_text(path: Path) -> str:
    """The text of a config file; OSError-free: raises ValueError saying what is wrong.

    Only regular files are read (a FIFO would block for ever, /dev/zero never ends), at most
    `MAX_FILE_BYTES`, and only as UTF-8."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ValueError(f"cannot read: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise ValueError(f"cannot read {path}: {kind} (give a YAML file)")
    try:
        # O_NONBLOCK: should the name have become a FIFO since the stat, do not wait on it
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"cannot read {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"{path} is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB")
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ValueError(f"{path} is UTF-16 text; save it as UTF-8")
    if b"\x00" in raw:  # UTF-16 without a byte-order mark, or a binary file
        raise ValueError(
            f"{path} is not UTF-8 text (NUL byte at {raw.index(0)}: UTF-16 or a binary file?)"
        )
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path} is not UTF-8 text (byte {exc.start} is 0x{raw[exc.start]:02x}; a binary file?)"
        ) from None


class _Builder:
    """Builds plain data from a composed YAML node tree, collecting located problems.

    Counts every value it builds (aliases expanded) against `MAX_VALUES` and the nesting
    against `MAX_DEPTH`; a node met again inside itself (a recursive alias) is refused."""

    def __init__(self, doc: LocatedDoc, problems: list[Problem]) -> None:
        self.doc = doc
        self.problems = problems
        self.built = 0  # values built so far, aliases expanded
        self.text_bytes = 0  # bytes of scalar text built so far, aliases expanded
        self.open_nodes: set[int] = set()  # ids of the collection nodes being built
        self.included: dict[Path, str | ValueError] = {}  # each included file, read once
        self.composed: dict[tuple[str, int, int], tuple[str, list[Any]]] = {}  # parsed once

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
            key = (name, line_offset, col_offset)
            cached = self.composed.get(key)
            if cached is not None and cached[0] is text:
                nodes = cached[1]
            else:
                nodes = list(yaml.compose_all(text, Loader=_Loader))
                self.composed[key] = (text, nodes)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            loc = _loc(mark, name, line_offset, col_offset) if mark else Location(name, 1, 1)
            what = " ".join(s for s in (exc.context, exc.problem) if s)
            prefix_ = "" if isinstance(exc, _LimitError) else "YAML syntax: "
            plain = None if isinstance(exc, _LimitError) else indentation_slip(exc, text)
            self.problems.append(Problem(loc, prefix, plain or f"{prefix_}{what}"))
            return None
        except yaml.reader.ReaderError as exc:  # a character YAML does not allow
            before = text[: exc.position]
            line = before.count("\n")
            col = exc.position - (before.rfind("\n") + 1)
            loc = Location(name, line + 1 + line_offset, col + 1 + col_offset)
            char = exc.character if isinstance(exc.character, int) else ord(exc.character)
            what = f"character {char:#06x} is not allowed in YAML text"
            self.problems.append(Problem(loc, prefix, what))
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
        if stack:  # an include: limits are the including document's
            return self.node(nodes[0], prefix, ctx)
        try:
            return self.node(nodes[0], prefix, ctx)
        except _TooMuch:
            return None

    def _count(self, node: yaml.Node, path: Path_, ctx: tuple[Any, ...]) -> Location:
        name, _, _, line_offset, col_offset = ctx
        here = _loc(node.start_mark, name, line_offset, col_offset)
        self.built += 1
        if self.built > MAX_VALUES:
            self.problems.append(
                Problem(
                    here,
                    path,
                    f"the document expands to more than {MAX_VALUES} values (aliases "
                    "expanded): a config this large is a mistake or an alias bomb",
                )
            )
            raise _TooMuch
        if len(path) > MAX_DEPTH:
            self.problems.append(
                Problem(here, path[:MAX_DEPTH], f"nested more than {MAX_DEPTH} levels deep")
            )
            raise _TooMuch
        return here

    def _spend(self, n: int, here: Location, path: Path_, what: str) -> None:
        """Count `n` bytes of built text against MAX_TEXT_BYTES."""
        self.text_bytes += n
        if self.text_bytes > MAX_TEXT_BYTES:
            self.problems.append(
                Problem(
                    here,
                    path,
                    f"the document grows past {MAX_TEXT_BYTES // (1024 * 1024)} MiB of text with "
                    f"{what} (includes and aliases expanded): a config this large is a mistake "
                    "or an include bomb",
                )
            )
            raise _TooMuch

    def node(self, node: yaml.Node, path: Path_, ctx: tuple[Any, ...]) -> Any:
        here = self._count(node, path, ctx)
        self.doc.values[path] = here
        if isinstance(node, yaml.ScalarNode):
            return self.scalar(node, path, ctx)
        if node.tag.startswith("!") and node.tag != "!":  # e.g. `!foo {a: 1}`: no such type
            self.problems.append(Problem(here, path, f"unknown YAML tag {node.tag!r}"))
            return None
        if id(node) in self.open_nodes:
            self.problems.append(
                Problem(here, path, "recursive alias: an anchor is used inside itself")
            )
            raise _TooMuch
        self.open_nodes.add(id(node))
        try:
            if isinstance(node, yaml.SequenceNode):
                return [self.node(item, (*path, i), ctx) for i, item in enumerate(node.value)]
            if isinstance(node, yaml.MappingNode):
                return self.mapping(node, path, ctx)
        finally:
            self.open_nodes.discard(id(node))
        return None  # pragma: no cover - yaml has no other node kinds

    def scalar(self, node: yaml.ScalarNode, path: Path_, ctx: tuple[Any, ...]) -> Any:
        name, source, *_ = ctx
        if node.tag == INCLUDE_TAG:
            return self.include(node, path, ctx)
        # text counted each time it is built: an included file's too (it is parsed once)
        self._spend(len(node.value), self.doc.values[path], path, f"{Path(name).name}'s text")
        if not node.tag.startswith(_STD_TAG) and node.tag != "!":
            self.problems.append(
                Problem(self.doc.values[path], path, f"unknown YAML tag {node.tag!r}")
            )
            return None
        if node.style is None:  # plain scalar: YAML 1.2 core resolution
            try:
                value = resolve_plain_scalar(node.value)
            except ValueError as exc:
                self.problems.append(Problem(self.doc.values[path], path, str(exc)))
                return None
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
            if key == "<<" and key_node.style is None:  # YAML merge: entries already written win
                self.merge(value_node, path, ctx, out)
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
                self._count(value_node, sub, ctx)
                self.doc.values[sub] = _loc(value_node.start_mark, name, line_offset, col_offset)
                out[key] = self.include(value_node, sub, ctx)
            else:
                out[key] = self.node(value_node, sub, ctx)
        return out

    def merge(
        self, value_node: yaml.Node, path: Path_, ctx: tuple[Any, ...], out: dict[str, Any]
    ) -> None:
        """`<<: *base` or `<<: [*a, *b]`: a mapping, or a list of mappings, and nothing else."""
        name, _, _, line_offset, col_offset = ctx
        items = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
        for item in items:
            if not isinstance(item, yaml.MappingNode):
                loc = _loc(item.start_mark, name, line_offset, col_offset)
                self.problems.append(
                    Problem(
                        loc,
                        path,
                        "'<<' merges a mapping or a list of mappings (an alias "
                        "such as *base), not a scalar or a list of those",
                    )
                )
                continue
            here = self.doc.values[path]
            merged = self.node(item, path, ctx)
            self.doc.values[path] = here  # the mapping stays where it is written
            for k, v in merged.items():
                out.setdefault(k, v)

    def include(self, node: yaml.ScalarNode, path: Path_, ctx: tuple[Any, ...]) -> Any:
        name, source, stack, *_ = ctx
        target = Path(node.value).expanduser()
        if not target.is_absolute():
            target = (source.parent if source else Path.cwd()) / target
        here = self.doc.values[path]
        typed = self.doc.typed and not stack  # named by the user on the command line
        refused = include_refusal(node.value, target, self.doc.include_roots, typed=typed)
        if typed and refused is None:
            self.doc.include_roots.extend(project_roots(target))
        if refused is not None:
            self.problems.append(Problem(here, path, f"cannot include {node.value}: {refused}"))
            return None
        if not target.exists():
            self.problems.append(Problem(here, path, f"included file not found: {target}"))
            return None
        target = target.resolve()
        if target in stack:
            self.problems.append(Problem(here, path, f"include cycle through {target}"))
            return None
        if len(stack) >= MAX_INCLUDE_DEPTH:
            self.problems.append(
                Problem(here, path, f"includes nested more than {MAX_INCLUDE_DEPTH} deep")
            )
            return None
        if target not in self.included:  # read once: aliases of this include reuse it
            try:
                self.included[target] = read_config_text(target)
            except ValueError as exc:
                self.included[target] = exc
        text = self.included[target]
        if isinstance(text, ValueError):
            self.problems.append(Problem(here, path, f"cannot include: {text}"))
            return None
        if target not in self.doc.files:
            self.doc.files.append(target)
        try:
            return self.parse(text, str(target), target, path, stack=(*stack, target))
        except _TooMuch:
            # over a budget inside the included file: blame the include that brought it in
            last = self.problems[-1]
            if last.location.file == str(target):
                self.problems[-1] = Problem(here, path, last.message)
            raise


def installed_package_dirs() -> list[Path]:
    """Package roots from the environment: $ROS_PACKAGE_PATH, then the description packages
    installed in this Python environment (their share/ folders, e.g. example-robot-data's)."""
    import site
    import sys

    dirs = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    for sp in [*site.getsitepackages(), site.getusersitepackages()]:
        share = Path(sp) / "cmeel.prefix" / "share"  # pip wheels of ROS/robotpkg packages
        if share.is_dir():
            dirs.append(share)
    share = Path(sys.prefix) / "share"
    if share.is_dir():
        dirs.append(share)
    return dirs


def shipped_robots_dir() -> Path | None:
    """The `robots/` folder coopgrasp ships beside its package (a checkout or an editable
    install), or None: the robots the documentation's experiments use, wherever they live."""
    shipped = Path(__file__).resolve().parents[2] / "robots"
    return shipped if shipped.is_dir() else None


def project_roots(path: Path) -> list[Path]:
    """The folders a config file's includes may read below: its own folder and the nearest
    parent folder holding a `robots/` folder (its project: experiments include
    `../robots/NAME/robot.yaml`), then the robots coopgrasp ships and the installed
    description packages."""
    folder = Path(path).resolve().parent
    roots = [folder]
    for parent in [folder, *folder.parents]:
        if (parent / "robots").is_dir():
            if parent != folder:
                roots.append(parent)
            break
    shipped = shipped_robots_dir()
    return [*roots, *([shipped] if shipped else []), *installed_package_dirs()]


def include_refusal(
    written: str, target: Path, roots: list[Path], *, typed: bool = False
) -> str | None:
    """Why an include of `target` (written as `written`) is refused, or None: a home folder
    (`~`), or a file (symlinks followed) outside every root; `typed`: named on the command line
    by the user, who may name any file (never a device)."""
    fix = "; name another root with --include-root DIR (include_roots= in the Python API)"
    if typed:
        return None
    if written.startswith("~"):
        return f"a home folder ('~') is outside the experiment's project{fix}"
    real = target.resolve()
    if any(real.is_relative_to(root.resolve()) for root in roots):
        return None
    kind = "an absolute path" if Path(written).is_absolute() else "a path"
    via = f" (a symlink to {real})" if target.is_symlink() or real != target.absolute() else ""
    where = ", ".join(str(r) for r in roots[:3]) + (", ..." if len(roots) > 3 else "")
    return f"{kind} outside the experiment's project{via}: includes are read below {where}{fix}"


def _levels(lines: list[str]) -> list[int]:
    """Indentations (spaces) at which the given lines start keys or list items."""
    found: set[int] = set()
    for line in lines:
        body = line.lstrip(" ")
        if not body or body.startswith("#"):
            continue
        indent = len(line) - len(body)
        found.add(indent)
        while body.startswith("- "):  # a list item: its mapping's keys start after the dash
            indent += 2 + len(body[2:]) - len(body[2:].lstrip(" "))
            body = body[2:].lstrip(" ")
            if body and not body.startswith("#"):
                found.add(indent)
    return sorted(found)


def indentation_slip(exc: yaml.MarkedYAMLError, text: str) -> str | None:
    """PyYAML's report of an indentation mistake in plain words (None: not one)."""
    mark = exc.problem_mark
    if mark is None:
        return None
    lines = text.splitlines()
    here = lines[mark.line] if mark.line < len(lines) else ""
    indent = len(here) - len(here.lstrip(" "))
    problem = exc.problem or ""
    if "found character '\\t'" in problem:
        return "a tab in the indentation: YAML indents with spaces only"
    if problem.startswith("expected <block end>, but found"):
        levels = [n for n in _levels(lines[: mark.line]) if n != indent]
        above = ", ".join(str(n) for n in levels) or "0"
        return (
            f"indentation slip: this line is indented {indent} space{'s' if indent != 1 else ''}, "
            "which lines up with no "
            f"line above it (they are indented {above}); indent it like the keys it belongs with"
        )
    if problem == "mapping values are not allowed here":
        previous = next((ln for ln in reversed(lines[: mark.line]) if ln.strip()), "")
        prev_indent = len(previous) - len(previous.lstrip(" "))
        prev_value = previous.split("#")[0].partition(":")[2].strip()
        if indent > prev_indent and prev_value and mark.line < len(lines):
            return (
                f"indentation slip: this line is indented deeper ({indent} spaces) than the key "
                f"above it ({prev_indent}), which already has a value; line them up, or, to "
                "nest it, leave the value of the key above empty"
            )
        return "a ': ' inside a value: quote the value ('...') or remove the second colon"
    return None


class _LimitError(yaml.MarkedYAMLError):
    """Nesting deeper than MAX_DEPTH, found while composing."""


class _Loader(yaml.SafeLoader):
    """Composes nodes only; scalar resolution is ours (YAML 1.2 core).

    PyYAML's composer recurses once per nesting level, so depth is bounded here, before a
    1000-deep document can exhaust the interpreter's stack."""

    def __init__(self, stream: Any) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH + 1:
                mark = self.peek_event().start_mark
                raise _LimitError(None, None, f"nested more than {MAX_DEPTH} levels deep", mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def parse_file(path: Path, include_roots: Sequence[Path] = ()) -> LocatedDoc:
    """Parse a YAML file (and its includes) into a LocatedDoc; raises ConfigError.

    Includes are read below `project_roots(path)` and the extra `include_roots`."""
    path = Path(path)
    doc = LocatedDoc(data=None, include_roots=[*project_roots(path), *map(Path, include_roots)])
    problems: list[Problem] = []
    try:
        text = read_config_text(path)
    except ValueError as exc:
        raise ConfigError([Problem(Location(str(path), 1, 1), (), str(exc))]) from None
    doc.files.append(path.resolve())
    doc.data = _Builder(doc, problems).parse(text, str(path), path.resolve(), ())
    if problems:
        raise ConfigError(problems)
    return doc


def parse_text(
    text: str,
    name: str = "<string>",
    source: Path | None = None,
    include_roots: Sequence[Path] = (),
) -> LocatedDoc:
    """Parse YAML text into a LocatedDoc; relative includes resolve against `source` and are
    read below its project (or the working directory's) and `include_roots`."""
    base = project_roots(source) if source is not None else project_roots(Path.cwd() / "x")
    doc = LocatedDoc(data=None, include_roots=[*base, *map(Path, include_roots)])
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


def apply_override(doc: LocatedDoc, arg: str, index: int = 1, *, source: str = "<--set>") -> None:
    """Apply one `--set path.to.key=value` (value parsed as YAML) to `doc` in place.

    Everything the override writes, and every mapping it has to create on the way, is located
    at `source` (line `index`: the index-th `--set`), so errors about it point there, not into
    the file. Another `source` (e.g. `<--duration>`) names a command-line option that sets one
    key: its columns count in the value as typed."""
    name = source
    line = index if source == "<--set>" else 1
    key_text, eq, value_text = arg.partition("=")
    here = Location(name, line, 1)
    if not eq:
        raise ConfigError([Problem(here, (), f"--set needs path=value, got {arg!r}")])
    try:
        path = split_path(key_text.strip())
    except ValueError as exc:
        raise ConfigError([Problem(here, (), str(exc))]) from None
    problems: list[Problem] = []
    # typed by the user: its own include may read any file (what that file includes, only
    # below its project), and the working directory's files
    sub = LocatedDoc(data=None, include_roots=[*doc.include_roots, Path.cwd()], typed=True)
    value = _Builder(sub, problems).parse(
        value_text,
        name,
        Path.cwd() / "--set",
        path,
        line_offset=line - 1,
        col_offset=len(key_text) + 1 if source == "<--set>" else 0,
    )
    if problems:
        raise ConfigError(problems)
    if doc.data is None:
        doc.data = {}
    container = doc.data
    created: list[Path_] = []  # mappings and lists this override made: located at the --set
    for depth, part in enumerate(path[:-1]):
        nxt = path[depth + 1]
        at = path[: depth + 1]
        if isinstance(container, dict) and isinstance(part, str):
            current = container.get(part)
            if current is not None and not isinstance(current, (dict, list)):
                raise ConfigError(
                    [
                        Problem(
                            here,
                            path,
                            f"cannot set {dotted(path)}: {dotted(at)} is a value "
                            f"({current!r}), not a mapping",
                        )
                    ]
                )
            if current is None:
                container[part] = [] if isinstance(nxt, int) else {}
                created.append(at)
            container = container[part]
        elif isinstance(container, list) and isinstance(part, int) and part < len(container):
            container = container[part]
        else:
            raise ConfigError([Problem(here, at, "no such list item or key to set")])
    last = path[-1]
    if isinstance(container, dict):
        container[str(last)] = value
    elif isinstance(container, list) and isinstance(last, int) and last <= len(container):
        if last == len(container):
            container.append(value)
        else:
            container[last] = value
    else:
        raise ConfigError([Problem(here, path, "no such list item or key to set")])
    for table in (doc.values, doc.keys):
        for p in [p for p in table if p[: len(path)] == path]:
            del table[p]
    doc.values.update(sub.values)
    doc.keys[path] = here
    for p in created:
        doc.values[p] = doc.keys[p] = here
