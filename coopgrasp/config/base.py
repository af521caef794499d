"""Shared building blocks of every config model: the frozen base class and unit-named types."""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    model_validator,
)


class Config(BaseModel):
    """Inert, frozen config data; unknown keys are errors, every float is finite and a number
    field takes numbers only (not `true`, not the string "1e-3")."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_numbers(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        fields = cls.model_fields
        return {
            k: _mark_non_numbers(v, fields[k].annotation) if k in fields else v
            for k, v in data.items()
        }


class NotANumber:
    """Stands in for a bool or string given where a number belongs, so that the field's own
    validation fails at the right location; `problems_from_validation` reads `why`."""

    def __init__(self, value: Any, integer: bool) -> None:
        what = f"the string {str(value)!r}" if isinstance(value, str) else str(value).lower()
        fix = " (write numbers without quotes)" if isinstance(value, str) else ""
        kind = "an integer" if integer else "a number"
        self.why = f"expected {kind}, got {what}{fix}"

    def __repr__(self) -> str:
        return self.why


def _accepts_text(tp: Any) -> bool:
    """Whether a type can rightly take a string or a bool (then lax parsing is meant)."""
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        return any(_accepts_text(a) for a in typing.get_args(tp))
    return not (tp in (float, int) or tp is type(None) or origin in (list, tuple, dict))


def _mark_non_numbers(value: Any, tp: Any) -> Any:
    """`value` with every bool or string that stands where `tp` wants a number replaced by a
    NotANumber (pydantic's lax mode would read `true` as 1 and "1e-3" as 0.001)."""
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Union or origin is types.UnionType:
        if _accepts_text(tp):
            return value
        members = [a for a in args if a is not type(None)]
        return _mark_non_numbers(value, members[0]) if len(members) == 1 else value
    if tp in (float, int):
        return NotANumber(value, tp is int) if isinstance(value, (bool, str)) else value
    if origin in (list, tuple) and isinstance(value, list):
        homogeneous = origin is list or (len(args) == 2 and args[1] is ...)
        return (
            [
                _mark_non_numbers(v, args[0] if homogeneous else args[i])
                if i < len(args) or homogeneous
                else v
                for i, v in enumerate(value)
            ]
            if args
            else value
        )
    if origin is dict and isinstance(value, dict) and len(args) == 2:
        return {k: _mark_non_numbers(v, args[1]) for k, v in value.items()}
    return value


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
