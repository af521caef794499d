"""The emulator's serve loop (one process, both boards) against real host drivers on ptys."""

from __future__ import annotations

import threading
import time

import numpy as np

from coopgrasp.builtins import default_registries
from coopgrasp.config.load import load_experiment
from coopgrasp.emulate.server import Emulator
from tests.backends.hardware.conftest import HW
from tests.backends.hardware.test_serial_driver import make_driver

#: a slow rate: the emulator holds the shared world for a late board's command up to a period
RATE = ["rate_hz=50"]


def test_a_command_waiting_for_the_other_boards_sleeps_instead_of_spinning(tmp_path) -> None:
    """One board's command waits (up to a period) for the other's before the shared world
    steps: the serve loop sleeps until that command or that horizon, it does not poll the ptys
    in a busy loop that would take a core from the host's control loop."""
    registries = default_registries(plugins=False)
    exp = load_experiment(HW, registries, RATE).model
    ports = {r: str(tmp_path / f"{r}.tty") for r in exp.robots}
    emu = Emulator(exp, registries, ports=ports, watchdog_ms=5000)
    emu.open()
    stop: list[int] = []
    server = threading.Thread(target=emu.serve, kwargs={"should_stop": lambda: bool(stop)})
    server.start()
    drivers = [make_driver(r, ports[r], None, *RATE)[0] for r in exp.robots]
    try:
        for d in drivers:
            d.open()
        for d in drivers:  # both boards commanded once: the emulator is command-synchronous
            d.command(np.zeros(d.n))
        for d in drivers:
            assert d.wait_state(5.0)
        steps, wakeups = emu.steps, emu.wakeups
        drivers[0].command(np.zeros(drivers[0].n))  # the other board's command never comes
        time.sleep(0.1)  # five periods: the world steps once, after one period, without it
        assert emu.steps == steps + 1
        # waking for the command, the horizon, the answer's wire time: a handful, not the
        # thousands of passes of a loop that polls while it waits
        assert emu.wakeups - wakeups < 20, emu.wakeups - wakeups
    finally:
        stop.append(1)
        server.join(10)
        for d in drivers:
            d.close()
        emu.close()


def test_serving_freezes_what_was_built_out_of_the_garbage_collector(tmp_path) -> None:
    """While it serves, the emulator's objects built before (physics, models, configs) are
    frozen: a full collection of them would stall the board past the host's link timeout."""
    import gc

    registries = default_registries(plugins=False)
    exp = load_experiment(HW, registries).model
    emu = Emulator(exp, registries, robots=["parallel"], ports={"parallel": str(tmp_path / "p")})
    emu.open()
    frozen: list[int] = []
    try:
        emu.serve(should_stop=lambda: frozen.append(gc.get_freeze_count()) or len(frozen) > 2)
    finally:
        emu.close()
    assert min(frozen) > 10_000, frozen  # the whole built heap, not a few objects
    assert gc.get_freeze_count() == 0  # and given back to the collector afterwards
