"""A force channel's calibration as a lab does it (Tekscan's FlexiForce guide), on a bench or on
the sensor model.

The procedure (config CalibrationProcedureConfig): condition the sensor (load it to 110 % of the
largest calibration load a few times), rest unloaded, then press each known load on its own,
first from below (ascending), then from above (descending, each brought down from the
conditioning peak), each held a stated time and read as the mean of the end of its hold; the
two branches' mean per load is the hysteresis loop's middle; a polynomial of the load in the
reading is fitted; finally the unloaded reading's shift over the series is re-zeroed. Nothing
in it depends on the run it calibrates for (its length, its rate).

`run_procedure` drives any `Bench` through the steps: `ModelBench` is the sensor model at the
procedure's own sample rate; the CLI's terminal bench asks a person to place each load and
reads a real force channel. The simulated result is cached on disk by a hash of everything it
depends on (the channel's numbers, the procedure, the noise stream's seed and this model's
source), so a build pays for it once. Forces in N, times in s.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np

from coopgrasp.config.components import CalibrationProcedureConfig


class Calibration(NamedTuple):
    """A fitted calibration: load = polyval(reading) - offset (N)."""

    coefficients: tuple[float, ...]  # polynomial in the raw reading, lowest degree first
    offset_n: float  # the re-zeroing offset (the fit's value at the unloaded reading)
    readings_n: tuple[float, ...] = ()  # raw readings at the known loads (mean of both branches)
    loads_n: tuple[float, ...] = ()  # the known loads


def calibrated(cal: Calibration, reading_n: float) -> float:
    """The calibrated force (N) of a raw reading (N)."""
    y = 0.0
    for c in reversed(cal.coefficients):  # Horner: a few multiply-adds per tick
        y = y * reading_n + c
    return y - cal.offset_n


class Step(NamedTuple):
    """One step of the procedure: bring the load to `load_n` (over the ramp), hold `hold_s`;
    `read` names what the end of the hold measures: '' nothing, 'up' or 'down' a load's branch,
    'base' the unloaded reading before the series, 'zero' the one after it."""

    load_n: float
    hold_s: float
    read: str
    what: str  # what a person at the bench is told


def steps(proc: CalibrationProcedureConfig) -> list[Step]:
    """The procedure's steps in order: conditioning, then each load pressed on its own (the
    sensor unloaded and rested between presses, so every reading has the same time under
    load, `hold_s`), first from below (ascending), then from above (descending, each press
    brought down from the conditioning peak); last the unloaded reading for the re-zeroing."""
    loads = sorted(set(proc.loads_n))
    peak = proc.conditioning_fraction * loads[-1]
    out: list[Step] = []
    for k in range(proc.conditioning_cycles):
        tag = f"conditioning {k + 1}/{proc.conditioning_cycles}"
        out.append(Step(peak, proc.conditioning_hold_s, "", f"{tag}: place {peak:g} N"))
        out.append(Step(0.0, proc.conditioning_hold_s, "", f"{tag}: take the load off"))
    out.append(Step(0.0, proc.rest_s, "base", "rest unloaded"))
    for load in loads:
        out.append(Step(load, proc.hold_s, "up", f"from below: place {load:g} N"))
        out.append(Step(0.0, proc.rest_s, "", "take the load off"))
    for load in reversed(loads):
        out.append(Step(peak, 0.0, "", f"from above: place {peak:g} N"))
        out.append(Step(load, proc.hold_s, "down", f"from above: bring it down to {load:g} N"))
        out.append(Step(0.0, proc.rest_s, "zero" if load == loads[0] else "", "take it off"))
    if not proc.rezero:
        out[-1] = out[-1]._replace(read="")
    return out


def lab_seconds(proc: CalibrationProcedureConfig) -> float:
    """How long the procedure takes at the bench (s)."""
    return sum(proc.ramp_s + s.hold_s for s in steps(proc))


class Bench(Protocol):
    """Where a procedure runs: the sensor model, or a person placing loads on a real sensor."""

    def place(self, step: Step) -> None:
        """The load goes to `step.load_n` now (taking the procedure's ramp_s)."""
        ...

    def record(self, n: int) -> np.ndarray:
        """The next `n` raw readings (N), one every 1 / sample_hz."""
        ...


def run_procedure(proc: CalibrationProcedureConfig, bench: Bench) -> Calibration:
    """Run the procedure on a bench and fit the calibration."""
    per_s = proc.sample_hz
    n_read = max(1, round(proc.read_s * per_s))
    up: dict[float, float] = {}
    down: dict[float, float] = {}
    zero = base = 0.0
    for step in steps(proc):
        bench.place(step)
        n = max(n_read, round((proc.ramp_s + step.hold_s) * per_s))
        mean = float(bench.record(n)[-n_read:].mean())
        if step.read == "up":
            up[step.load_n] = mean
        elif step.read == "down":
            down[step.load_n] = mean
        elif step.read == "zero":
            zero = mean
        elif step.read == "base":
            base = mean
    loads = sorted(up)
    readings = [0.5 * (up[w] + down[w]) for w in loads]
    coeffs = np.polynomial.polynomial.polyfit(readings, loads, proc.degree)
    fit = Calibration(
        tuple(float(c) for c in coeffs), 0.0, tuple(float(r) for r in readings), tuple(loads)
    )
    # re-zeroing removes how far the unloaded reading moved during the series (the fit's own
    # value at zero load is no offset: the polynomial is fitted near the working force)
    offset = calibrated(fit, zero) - calibrated(fit, base) if proc.rezero else 0.0
    return fit._replace(offset_n=offset)


class ModelBench:
    """The procedure on a sensor model at the procedure's own sample rate, each load change a
    linear ramp of ramp_s: `step(state, force, noise, dt) -> (reading, state)` drives the
    ramps, `hold(state, force, noises, dt) -> (readings, state)` (the same model, vectorised)
    the constant loads."""

    def __init__(
        self,
        model_step: Callable[[object, float, float, float], tuple[float, object]],
        model_hold: Callable[[object, float, np.ndarray, float], tuple[np.ndarray, object]],
        state: object,
        proc: CalibrationProcedureConfig,
        rng: np.random.Generator,
    ) -> None:
        self.model_step, self.model_hold = model_step, model_hold
        self.state, self.rng = state, rng
        self.dt_s = 1.0 / proc.sample_hz
        self.n_ramp = max(1, round(proc.ramp_s * proc.sample_hz))
        self.load_n = 0.0
        self.ramp: list[float] = []

    def place(self, step: Step) -> None:
        """Queue the ramp from the present load to the step's."""
        a, b = self.load_n, step.load_n
        self.ramp = [a + (b - a) * (k + 1) / self.n_ramp for k in range(self.n_ramp)]
        self.load_n = b

    def record(self, n: int) -> np.ndarray:
        """Drive the model n samples (the queued ramp first) and return its raw readings."""
        ramp, self.ramp = self.ramp[:n], self.ramp[n:]
        noise = self.rng.standard_normal(n)
        out = np.empty(n)
        model_step, dt, state = self.model_step, self.dt_s, self.state
        for k, f in enumerate(ramp):
            out[k], state = model_step(state, f, float(noise[k]), dt)
        out[len(ramp) :], self.state = self.model_hold(state, self.load_n, noise[len(ramp) :], dt)
        return out


# --- the on-disk cache of simulated calibrations -----------------------------------------------


def cache_dir() -> Path:
    """Where simulated calibrations are kept: $COOPGRASP_CACHE_DIR, else the user's cache."""
    root = os.environ.get("COOPGRASP_CACHE_DIR")
    if root:
        return Path(root) / "calibrations"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "coopgrasp" / "calibrations"


def _source_hash(files: Sequence[Path]) -> str:
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


def cache_key(parts: Sequence[object], sources: Sequence[Path]) -> str:
    """A hash of everything a simulated calibration depends on: its inputs and its code."""
    text = json.dumps([repr(p) for p in parts], sort_keys=True)
    return hashlib.sha256((text + _source_hash(sources)).encode()).hexdigest()[:32]


def cached(key: str, compute: Callable[[], Calibration]) -> Calibration:
    """The calibration stored under `key`, computed and stored when it is not there (a
    cache that cannot be written is no error: the result is still returned)."""
    path = cache_dir() / f"{key}.json"
    try:
        data = json.loads(path.read_text())
        return Calibration(
            tuple(data["coefficients"]),
            float(data["offset_n"]),
            tuple(data["readings_n"]),
            tuple(data["loads_n"]),
        )
    except (OSError, ValueError, KeyError, TypeError):
        pass
    cal = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(cal._asdict()))
        os.replace(tmp, path)  # atomic: a concurrent build reads the old file or the new one
    except OSError:
        pass
    return cal
