"""Shared building blocks of every config model: the frozen base class and unit-named types."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict


class Config(BaseModel):
    """Inert, frozen config data; unknown keys are errors."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class LocatedStr(str):
    """A string from a YAML file that remembers which file it came from (for relative paths)."""

    source: Path | None = None

    def __new__(cls, value: str, source: Path | None = None) -> LocatedStr:
        obj = super().__new__(cls, value)
        obj.source = source
        return obj


def _resolve_path(value: Any) -> Any:
    """Resolve a relative path against the directory of the YAML file it was written in."""
    if isinstance(value, str) and not value.startswith("package://"):
        path = Path(value).expanduser()
        source = getattr(value, "source", None)  # getattr-ok: a str from YAML may carry its file
        if not path.is_absolute() and source is not None:
            path = source.parent / path
        return path
    return value


#: A filesystem path; relative paths are relative to the YAML file that holds them.
FilePath = Annotated[Path, BeforeValidator(_resolve_path)]


def _finite(values: tuple[float, ...]) -> tuple[float, ...]:
    if not all(np.isfinite(values)):
        raise ValueError("all components must be finite numbers")
    return values


def _unit(values: tuple[float, ...]) -> tuple[float, ...]:
    n = float(np.linalg.norm(values))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError("must be a non-zero direction vector")
    return tuple(float(v) / n for v in values)


#: A 3-vector [x, y, z] of finite floats.
Vec3 = Annotated[tuple[float, float, float], AfterValidator(_finite)]
#: A unit direction [x, y, z]; normalised on load.
Direction = Annotated[tuple[float, float, float], AfterValidator(_unit)]
