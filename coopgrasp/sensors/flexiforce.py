"""FlexiForce A201 force sensor model: what the controller really measures.

The chain, in order, each stage from the Tekscan A201 data sheet or the conditioning circuit
the paper used (op-amp and analog filter, section 5.2):

1. rated range: the sensing element saturates at `range_n`;
2. linearity error: a bow of up to `linearity_error_fs` of the range, zero at 0 and at the range;
3. hysteresis: up to +-hysteresis/2 of the reading (a play operator whose band scales with the
   load). The data sheet's hysteresis is the gap between the loading and the unloading curve;
   the loop lags, as a viscoelastic element does: the output is LOW while the force rises and
   HIGH while it falls (the unloading curve lies above the loading one);
4. drift: the output creeps up by `drift_per_decade` per decade of time under load; the time
   under load (the drift's memory) decays with `drift_recovery_s` while the element is
   unloaded, instead of resetting on one 0 N sample;
5. sensitivity: this unit's factor (within +-`unit_spread_fraction`, drawn from the seed) times
   this session's repeatability factor (within +-`repeatability_fs` / 2: a calibration and a
   run are two sessions, and differ by up to the data sheet's +-2.5 %);
6. amplifier noise (white, `noise_n`), then a first-order RC low-pass at `cutoff_hz`;
7. ADC: 0..V_ref over 0..`full_scale_n`, clipped, quantised to `adc_bits`;
8. latency: the reading is `latency_s` old.

The data sheet gives bounds, and the defaults are those bounds. A lab calibrates its sensors
before it uses them: with a `calibration:` block (config SensorCalibrationConfig) every reading
is mapped through a fit, either the numbers the block gives (`fit:`, what `coopgrasp calibrate`
measured) or the lab's procedure (sensors/calibration.py: conditioning, known loads up and
down with a stated hold, a polynomial fit, re-zeroing) run once on this element and cached.
The calibrated chain saturates where the fit maps the ADC's full scale: that is the `range_n`
the supervisor's saturation check uses. Forces in N, times in s. A seeded generator makes the
noise reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from coopgrasp.config.components import CalibrationProcedureConfig, FlexiforceA201Config
from coopgrasp.core.errors import BuildError
from coopgrasp.sensors import calibration as calibration_mod
from coopgrasp.sensors.calibration import (
    Calibration,
    ModelBench,
    cache_key,
    cached,
    calibrated,
    run_procedure,
)

__all__ = ["Calibration", "FlexiforceA201", "calibrated", "flexiforce_step"]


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
    gain: float = 1.0  # this unit's sensitivity x this session's repeatability factor
    recovery_s: float = 30.0  # unloaded, the drift's memory decays with this time constant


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
    range_n, full_scale_n, linearity, hysteresis, drift, noise_n, cutoff_hz, levels, vref_v = p[:9]
    gain, recovery_s = p[9], p[10]
    filtered_n, play, last_n, loaded_s = s
    f = min(max(true_force_n, 0.0), range_n)
    x = f / range_n
    f = f + linearity * range_n * 4.0 * x * (1.0 - x)
    band = 0.1 * max(f, 0.01 * range_n)  # loading change that flips the direction fully
    play = min(1.0, max(-1.0, play + (f - last_n) / band))
    element = f
    f = f * (1.0 - 0.5 * hysteresis * play)  # rising (play > 0) reads low: a lagging loop
    # the drift's memory: the time under load grows while loaded and, unloaded, decays (creep
    # recovers over seconds, not in one 0 N sample)
    if element > 1e-3 * range_n:
        loaded = loaded_s + dt_s
    else:
        loaded = loaded_s * math.exp(-dt_s / recovery_s)
    f = f * (1.0 + drift * math.log10(1.0 + loaded))
    f = f * gain + noise_n * noise
    blend = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)
    filtered = filtered_n + blend * (f - filtered_n)
    volts = min(max(filtered / full_scale_n * vref_v, 0.0), vref_v)
    counts = float(round(volts / vref_v * levels))
    reading = counts / levels * full_scale_n
    return reading, counts, FlexiState(filtered, play, element, loaded)


def flexiforce_hold(
    p: FlexiParams, s: FlexiState, force_n: float, noise: np.ndarray, dt_s: float
) -> tuple[np.ndarray, FlexiState]:
    """`noise.size` samples of `flexiforce_step` under a constant true force, vectorised (the
    calibration bench's holds): the first sample steps as usual, after it the element, the
    hysteresis direction and the loading are constant, the drift a function of the time under
    load and the low-pass a convolution with its (truncated, below 1e-17) impulse response.
    Equal to the stepped readings up to rounding (an ADC count may differ where the stepped
    value sits within 1e-12 of a count's edge). Returns (raw readings in N, state)."""
    n = noise.size
    out = np.empty(n)
    if n == 0:
        return out, s
    out[0], _, s = flexiforce_step(p, s, force_n, float(noise[0]), dt_s)
    m = n - 1
    blend = 1.0 - math.exp(-2.0 * math.pi * p.cutoff_hz * dt_s)
    a = 1.0 - blend
    taps = 1 if a <= 0.0 else int(math.ceil(math.log(1e-17) / math.log(a))) + 1
    if m == 0 or taps > 4 * m:  # a filter memory longer than the hold: step it
        for k in range(1, n):
            out[k], _, s = flexiforce_step(p, s, force_n, float(noise[k]), dt_s)
        return out, s
    filtered0, play, element, loaded0 = s
    f = element * (1.0 - 0.5 * p.hysteresis * play)
    k = np.arange(1, m + 1)
    if element > 1e-3 * p.range_n:
        loaded = loaded0 + dt_s * k
    else:
        loaded = loaded0 * math.exp(-dt_s / p.recovery_s) ** k
    x = f * (1.0 + p.drift * np.log10(1.0 + loaded)) * p.gain + p.noise_n * noise[1:]
    # y_k = a y_(k-1) + blend x_k: the free response of y_0 plus the convolution of x
    powers = a ** np.arange(1, min(taps, m) + 1)
    y = blend * np.convolve(x, np.concatenate(([1.0], powers[:-1])))[:m]
    free = np.zeros(m)
    free[: powers.size] = powers * filtered0
    y = y + free
    volts = np.clip(y / p.full_scale_n * p.vref_v, 0.0, p.vref_v)
    counts = np.round(volts / p.vref_v * p.levels)
    out[1:] = counts / p.levels * p.full_scale_n
    return out, FlexiState(float(y[-1]), play, element, float(loaded[-1]))


#: Longest latency line (readings) a sensor keeps: 10 s at 1 kHz, far beyond any real sensor.
MAX_LATENCY_SAMPLES = 10_000


def bench_model(p: FlexiParams) -> tuple[Any, Any]:
    """`flexiforce_step` as a calibration bench drives it: (state, force, noise, dt) ->
    (raw reading, state), and its vectorised hold (state, force, noises, dt) -> (readings,
    state)."""

    def step(s: Any, f: float, noise: float, dt_s: float) -> tuple[float, Any]:
        reading, _, s = flexiforce_step(p, s, f, noise, dt_s)
        return reading, s

    def hold(s: Any, f: float, noise: np.ndarray, dt_s: float) -> tuple[np.ndarray, Any]:
        return flexiforce_hold(p, s, f, noise, dt_s)

    return step, hold


#: what a simulated calibration's result depends on besides its inputs: the model's code
_SOURCES = (Path(__file__), Path(calibration_mod.__file__))


def simulated_calibration(
    p: FlexiParams, proc: CalibrationProcedureConfig, seed: np.random.SeedSequence
) -> Calibration:
    """The lab's procedure run on this element at the procedure's own sample rate, on the noise
    stream `seed`; cached on disk by a hash of the element, the procedure, the seed and the
    model's source (the first build pays a few tens of ms, later ones read a file)."""
    key = cache_key(
        (tuple(p), proc.model_dump_json(), seed.entropy, tuple(seed.spawn_key)), _SOURCES
    )

    def compute() -> Calibration:
        step, hold = bench_model(p)
        bench = ModelBench(step, hold, FlexiState(), proc, np.random.default_rng(seed))
        return run_procedure(proc, bench)

    return cached(key, compute)


class FlexiforceA201:
    """Stateful shell: seeded noise and the latency line around `flexiforce_step`."""

    def __init__(self, config: FlexiforceA201Config, ctx: Any) -> None:
        # this unit and this session, drawn from the sensor's own seed: children 0 (the
        # calibration's noise), 1 (the unit's sensitivity), 2 (the sessions' repeatability)
        self.rng: np.random.Generator = ctx.rng
        cal_noise, unit_seed, session_seed = self.rng.bit_generator.seed_seq.spawn(3)
        unit = 1.0 + config.unit_spread_fraction * np.random.default_rng(unit_seed).uniform(-1, 1)
        sessions = np.random.default_rng(session_seed).uniform(-0.5, 0.5, 2)
        run_gain, cal_gain = unit * (1.0 + config.repeatability_fs * sessions)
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
            float(run_gain),
            config.drift_recovery_s,
        )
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
        self._seed_state = self.rng.bit_generator.state
        self.calibration: Calibration | None = None
        cal = config.calibration
        if cal is not None and cal.fit is not None:  # the numbers a calibration produced
            self.calibration = Calibration(tuple(cal.fit.coefficients), cal.fit.offset_n)
        elif cal is not None:  # the lab's procedure on this unit in its own session, on a
            # noise stream of its own
            at_bench = self.params._replace(gain=float(cal_gain))
            self.calibration = simulated_calibration(at_bench, cal.procedure, cal_noise)
        # what the saturated chain reads (the supervisor's saturation limit follows it): the
        # ADC's full scale, through the calibration when there is one
        self.range_n = self.params.full_scale_n
        if self.calibration is not None:
            self.range_n = calibrated(self.calibration, self.params.full_scale_n)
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
