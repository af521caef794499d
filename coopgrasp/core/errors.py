"""Errors every layer may raise."""

from __future__ import annotations


class BuildError(Exception):
    """A config that validates but cannot be built; `path` locates it in the YAML."""

    def __init__(self, path: tuple[str | int, ...], message: str) -> None:
        self.path = path
        self.message = message
        super().__init__(message)


class Signalled(KeyboardInterrupt):
    """SIGINT or SIGTERM during a run (the CLI's handler raises it): the log is finalised and
    the process exits 128 + signum."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum
