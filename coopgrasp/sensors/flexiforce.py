"""FlexiForce A201 force sensor model: what the controller really measures.

The chain, in order, each stage from the Tekscan A201 data sheet or the conditioning circuit
the paper used (op-amp and analog filter, section 5.2):

1. rated range: the sensing element saturates at `range_n`;
2. linearity error: a bow of up to `linearity_error_fs` of the range, zero at 0 and at the range;
3. hysteresis: up to +-hysteresis/2 of the reading (a play operator whose band scales with the
   load). The data sheet's hysteresis is the gap between the loading and the unloading curve;
   the loop lags, as a viscoelastic element does: the output is LOW while the force rises and
   HIGH while it falls (the unloading curve lies above the loading one);
4. drift: the output creeps up by `drift_per_decade` per decade of time under load;
5. amplifier noise (white, `noise_n`), then a first-order RC low-pass at `cutoff_hz`;
6. ADC: 0..V_ref over 0..`full_scale_n`, clipped, quantised to `adc_bits`;
7. latency: the reading is `latency_s` old.

The data sheet gives bounds, and the defaults are those bounds. A lab calibrates its sensors
before it uses them: with a `calibration:` block (config SensorCalibrationConfig) the shell
runs the lab's procedure on its own element before the run (known loads, from below and from
above, held as long as the run will load it; a polynomial fit; re-zeroing) and maps every
reading through the fit. Forces in N, times in s. A seeded generator makes the noise
reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, NamedTuple

import numpy as np

from coopgrasp.config.components import FlexiforceA201Config, SensorCalibrationConfig
from coopgrasp.core.errors import BuildError


class FlexiParams(NamedTuple):
    """Numbers of one sensor channel."""

    range_n: float
    full_scale_n: float
    linearity: float
    hysteresis: float
    drift: float
    noise_n: float
    cutoff_hz: float
    levels: int  # 2**bits - 1
    vref_v: float


class FlexiState(NamedTuple):
    """Internal state of the analog chain."""

    filtered_n: float = 0.0  # low-pass output, in force units
    play: float = 0.0  # hysteresis direction in [-1, 1]
    last_n: float = 0.0  # previous element force (for the loading direction)
    loaded_s: float = 0.0  # time under load (for drift)


def flexiforce_step(
    p: FlexiParams, s: FlexiState, true_force_n: float, noise: float, dt_s: float
) -> tuple[float, float, FlexiState]:
    """One sample: true force -> (reading in N, ADC counts, new state). `noise` ~ N(0, 1)."""
    # unpacked once: a named field read costs as much as the arithmetic it feeds
    range_n, full_scale_n, linearity, hysteresis, drift, noise_n, cutoff_hz, levels, vref_v = p
    filtered_n, play, last_n, loaded_s = s
    f = min(max(true_force_n, 0.0), range_n)
    x = f / range_n
    f = f + linearity * range_n * 4.0 * x * (1.0 - x)
    band = 0.1 * max(f, 0.01 * range_n)  # loading change that flips the direction fully
    play = min(1.0, max(-1.0, play + (f - last_n) / band))
    element = f
    f = f * (1.0 - 0.5 * hysteresis * play)  # rising (play > 0) reads low: a lagging loop
    loaded = loaded_s + dt_s if element > 1e-3 * range_n else 0.0
    f = f * (1.0 + drift * math.log10(1.0 + loaded))
    f = f + noise_n * noise
    blend = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)
    filtered = filtered_n + blend * (f - filtered_n)
    volts = min(max(filtered / full_scale_n * vref_v, 0.0), vref_v)
    counts = float(round(volts / vref_v * levels))
    reading = counts / levels * full_scale_n
    return reading, counts, FlexiState(filtered, play, element, loaded)


#: Longest latency line (readings) a sensor keeps: 10 s at 1 kHz, far beyond any real sensor.
MAX_LATENCY_SAMPLES = 10_000


class Calibration(NamedTuple):
    """A fitted calibration: load = polyval(reading) - offset (N)."""

    coefficients: tuple[float, ...]  # polynomial in the raw reading, lowest degree first
    offset_n: float  # the re-zeroing offset (the fit's value at the unloaded reading)
    readings_n: tuple[float, ...]  # the raw readings at the known loads (mean of both branches)
    loads_n: tuple[float, ...]  # the known loads


def calibrated(cal: Calibration, reading_n: float) -> float:
    """The calibrated force (N) of a raw reading (N)."""
    y = 0.0
    for c in reversed(cal.coefficients):  # Horner: a few multiply-adds per tick
        y = y * reading_n + c
    return y - cal.offset_n


def _drive(p: FlexiParams, forces: np.ndarray, noise: np.ndarray, dt_s: float) -> np.ndarray:
    """Raw readings of a fresh (unloaded) element driven by a force profile (N)."""
    s = FlexiState()
    out = np.empty(forces.size)
    for k, f in enumerate(forces.tolist()):
        out[k], _, s = flexiforce_step(p, s, f, float(noise[k]), dt_s)
    return out


def calibrate(
    p: FlexiParams, cal: SensorCalibrationConfig, dt_s: float, rng: np.random.Generator
) -> Calibration:
    """The lab's calibration of one element: each known load approached from below and from
    above (preload to (1 + overload_fraction) x load) and held, so that `hold_s` under load
    has passed when it is read (mean of the last `read_s`); the two branches' mean (the
    hysteresis loop's middle) against the load, fitted by a polynomial; then the unloaded
    reading re-zeroed."""
    ramp = max(dt_s, min(0.5, cal.hold_s / 4.0))
    n_ramp = int(round(ramp / dt_s))
    n_read = max(1, int(round(cal.read_s / dt_s)))
    readings = []
    for load in cal.loads_n:
        up = np.concatenate(
            (np.linspace(0.0, load, n_ramp), np.full(int(round((cal.hold_s - ramp) / dt_s)), load))
        )
        peak = load * (1.0 + cal.overload_fraction)
        down = np.concatenate(
            (
                np.linspace(0.0, peak, n_ramp),
                np.linspace(peak, load, n_ramp),
                np.full(max(n_read, int(round((cal.hold_s - 2 * ramp) / dt_s))), load),
            )
        )
        branches = [
            _drive(p, profile, rng.standard_normal(profile.size), dt_s)[-n_read:].mean()
            for profile in (up, down)
        ]
        readings.append(0.5 * (branches[0] + branches[1]))
    coeffs = np.polynomial.polynomial.polyfit(readings, cal.loads_n, cal.degree)
    fit = Calibration(
        tuple(float(c) for c in coeffs), 0.0, tuple(float(r) for r in readings), tuple(cal.loads_n)
    )
    offset = 0.0
    if cal.rezero:  # the unloaded element's reading, just before the run
        zero = _drive(p, np.zeros(n_read), rng.standard_normal(n_read), dt_s).mean()
        offset = calibrated(fit, float(zero))
    return fit._replace(offset_n=offset)


class FlexiforceA201:
    """Stateful shell: seeded noise and the latency line around `flexiforce_step`."""

    def __init__(self, config: FlexiforceA201Config, ctx: Any) -> None:
        self.params = FlexiParams(
            config.range_n,
            config.full_scale_n or config.range_n,
            config.linearity_error_fs,
            config.hysteresis_fs,
            config.drift_per_decade,
            config.noise_n,
            config.cutoff_hz,
            2**config.adc_bits - 1,
            config.vref_v,
        )
        # what the saturated chain reads: the ADC's full scale (the supervisor's limit)
        self.range_n = self.params.full_scale_n
        self.dt_s = ctx.dt_s
        delay = round(config.latency_s / ctx.dt_s)
        if delay > MAX_LATENCY_SAMPLES:  # the latency line holds one reading per period
            raise BuildError(
                (*ctx.path, "latency_s"),
                f"latency_s {config.latency_s:g} s is {delay:.3g} control periods at "
                f"{1.0 / ctx.dt_s:g} Hz; the latency line holds at most {MAX_LATENCY_SAMPLES} "
                f"readings ({MAX_LATENCY_SAMPLES * ctx.dt_s:g} s at this rate)",
            )
        self.delay = int(delay)
        self.rng: np.random.Generator = ctx.rng
        self._seed_state = self.rng.bit_generator.state
        self.calibration: Calibration | None = None
        if config.calibration is not None:  # the lab's procedure, on a noise stream of its own
            own = np.random.default_rng(self.rng.bit_generator.seed_seq.spawn(1)[0])
            self.calibration = calibrate(self.params, config.calibration, ctx.dt_s, own)
        self.reset()

    def reset(self) -> None:
        """Back to the unloaded state; the noise sequence restarts."""
        self.rng.bit_generator.state = self._seed_state
        self.state = FlexiState()
        self.counts = 0.0
        self.line: deque[float] = deque([0.0] * self.delay, maxlen=self.delay + 1)
        self._noise: list[float] = []

    def _next_noise(self) -> float:
        if not self._noise:  # draw in blocks: one generator call per 1024 samples
            self._noise = self.rng.standard_normal(1024).tolist()[::-1]
        return self._noise.pop()

    def read(self, t_s: float, true_force_n: float) -> float:
        """The reading (N) at time t for the true compressive force (N)."""
        reading, self.counts, self.state = flexiforce_step(
            self.params, self.state, true_force_n, self._next_noise(), self.dt_s
        )
        if self.calibration is not None:
            reading = calibrated(self.calibration, reading)
        self.line.append(reading)
        return self.line.popleft() if self.delay else reading
