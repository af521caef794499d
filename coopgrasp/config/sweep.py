"""A sweep file: a base experiment and axes over any config path (run by analysis.sweep)."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from coopgrasp.config.base import Config, FilePath


class Linspace(Config):
    """Evenly spaced values."""

    start: float  # first value
    stop: float  # last value (included)
    num: int = Field(ge=1, le=100_000)  # how many


class Uniform(Config):
    """Random values, uniform in [low, high], from the sweep's seed."""

    low: float  # lower bound
    high: float  # upper bound
    n: int = Field(ge=1, le=100_000)  # how many


class Axis(Config):
    """One swept config path and its values."""

    path: str  # dotted config path, list items as [i]: object.position_m[0]
    values: list[Any] | None = None  # explicit values ...
    linspace: Linspace | None = None  # ... or evenly spaced ...
    uniform: Uniform | None = None  # ... or random
    scale: float = 1.0  # every value is multiplied by this (e.g. 800 for "x nominal stiffness")
    label: str | None = None  # column name in the summary (default: the path)

    @model_validator(mode="after")
    def _one(self) -> Axis:
        given = [x is not None for x in (self.values, self.linspace, self.uniform)]
        if sum(given) != 1:
            raise ValueError("give exactly one of values, linspace or uniform")
        return self


class SweepConfig(Config):
    """A sweep file."""

    name: str = Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*$")  # sweep name (output folder)
    base: FilePath  # the experiment every point starts from (relative to this file)
    overrides: list[str] = []  # `path=value` applied to every point
    axes: list[Axis] = Field(min_length=1)  # the swept paths
    mode: Literal["grid", "zip"] = "grid"  # every combination, or the axes side by side
    seed: int = Field(0, ge=0, lt=2**63)  # seed of uniform axes
    keep_logs: bool = False  # write an MCAP log per point (off: large sweeps)
