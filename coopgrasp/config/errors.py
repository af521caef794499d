"""Config errors that point at the file, line and column of the mistake."""

from __future__ import annotations

from dataclasses import dataclass


def dotted(path: tuple[str | int, ...]) -> str:
    """('robots', 'left', 'events', 1, 't_s') -> 'robots.left.events[1].t_s'."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out or "<root>"


@dataclass(frozen=True)
class Location:
    """A position in a source file; line and column are 1-based."""

    file: str  # file name as given (or '<--set>')
    line: int  # 1-based line
    col: int  # 1-based column

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True)
class Problem:
    """One mistake in a config, with where it is and what to do about it."""

    location: Location  # where the offending key or value is
    path: tuple[str | int, ...]  # data path, e.g. ('robots', 'left', 'controller', 'gamma')
    message: str  # what is wrong and, where possible, the fix

    def __str__(self) -> str:
        return f"{self.location}: error: {dotted(self.path)}: {self.message}"


class ConfigError(Exception):
    """One or more located problems in the user's config files."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))
