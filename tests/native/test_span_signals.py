"""A signal is honoured inside a span (src/span.c checks between ticks and every 1024 physics
steps): with backend.time_step_s = 1e-6 (the finest step allowed at 1 kHz) a tick is 1000
MuJoCo steps and a span would run a whole flush period (250 ticks, 250 000 steps, seconds)
before Python saw a Ctrl-C."""

from __future__ import annotations

import signal

import pytest

from coopgrasp import native
from coopgrasp.config.load import load_experiment
from coopgrasp.pipeline.build import build
from coopgrasp.pipeline.runner import run
from tests.conftest import ROOT

pytestmark = pytest.mark.skipif(not native.available(), reason=native.unavailable_reason())


def test_a_signal_ends_a_span_within_its_first_flush_period(registries) -> None:
    path = ROOT / "experiments" / "stable_grasp.yaml"
    loaded = load_experiment(path, registries, ["backend={type: mujoco, time_step_s: 1e-6}"])
    runtime = build(loaded, registries)

    def interrupt(signum, frame):  # what Ctrl-C does
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        result = run(runtime)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert runtime.span is not None  # the ticks went in spans
    assert result.status == "interrupted" and result.signal == 2
    # the first span (ticks 0 to 249, up to its flush; about 15 ms of wall time a tick here)
    # was ended by the signal: its last row was never written (without the check the span ran
    # to its end, seconds later, and Python saw the signal only then)
    assert runtime.history.t_ns[249] == 0
    assert runtime.history.t_ns[1] > 0  # while the span's first ticks were
