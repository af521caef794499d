"""FlexiForce A201 force sensor model: what the controller really measures.

The chain, in order, each stage from the Tekscan A201 data sheet or the conditioning circuit
the paper used (op-amp and analog filter, section 5.2):

1. rated range: the sensing element saturates at `range_n`;
2. linearity error: a bow of up to `linearity_error_fs` of the range, zero at 0 and at the range;
3. hysteresis: up to +-hysteresis/2 of the reading, the sign following the loading direction
   (a play operator whose band scales with the load);
4. drift: the output creeps up by `drift_per_decade` per decade of time under load;
5. amplifier noise (white, `noise_n`), then a first-order RC low-pass at `cutoff_hz`;
6. ADC: 0..V_ref over 0..`full_scale_n`, clipped, quantised to `adc_bits`;
7. latency: the reading is `latency_s` old.

Forces in N, times in s. A seeded generator makes the noise reproducible.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, NamedTuple

import numpy as np

from coopgrasp.config.components import FlexiforceA201Config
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
    f = f * (1.0 + 0.5 * hysteresis * play)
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
        self.line.append(reading)
        return self.line.popleft() if self.delay else reading
