"""Faults an emulated board can be told to have: `KIND[:ROBOT]@START[+DURATION][%PERCENT]`.

Times in seconds since the device's first ENABLE (the host's run time): disconnect (the pty
closes, like a pulled cable), stall (the firmware hangs: nothing in or out), drop (STATE frames
lost), crc (STATE frames corrupted on the wire), stuck (the ADC repeats one value).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

FAULT_KINDS = ("disconnect", "stall", "drop", "crc", "stuck")
_FAULT = re.compile(
    r"^(?P<kind>[a-z]+)(:(?P<robot>[\w-]+))?@(?P<start>[\d.]+)"
    r"(\+(?P<duration>[\d.]+))?(%(?P<percent>[\d.]+))?$"
)


@dataclass(frozen=True)
class EmulatorFault:
    """One injected fault."""

    kind: str  # one of FAULT_KINDS
    robot: str | None  # which device (None: every device)
    start_s: float  # seconds after the device's first ENABLE
    duration_s: float = math.inf  # how long it lasts (disconnect: forever)
    fraction: float = 1.0  # drop / crc: the share of frames hit

    def active(self, t_s: float) -> bool:
        """Is the fault on at device time t_s?"""
        return self.start_s <= t_s < self.start_s + self.duration_s


def parse_fault(text: str) -> EmulatorFault:
    """`KIND[:ROBOT]@START[+DURATION][%PERCENT]`, e.g. `crc:serial@5+1%20`; ValueError if not."""
    m = _FAULT.match(text.strip())
    if m is None or m["kind"] not in FAULT_KINDS:
        raise ValueError(
            f"bad fault {text!r}: write KIND[:ROBOT]@START[+DURATION][%PERCENT] with KIND one of "
            f"{', '.join(FAULT_KINDS)}, e.g. disconnect:serial@12 or crc@5+1%20"
        )
    return EmulatorFault(
        kind=m["kind"],
        robot=m["robot"],
        start_s=float(m["start"]),
        duration_s=float(m["duration"]) if m["duration"] else math.inf,
        fraction=float(m["percent"]) / 100 if m["percent"] else 1.0,
    )
