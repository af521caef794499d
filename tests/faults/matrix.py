"""The fault matrix: each fault on each backend, the action it must cause and the exit code.

`tests/faults/test_fault_matrix.py` runs every row through the CLI; `python -m
tests.faults.matrix` writes the table into docs/safety.md (between its fault-matrix markers),
and a test checks the doc shows this table, so the doc says what the tests check.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass

from tests.conftest import ROOT

DOC = ROOT / "docs" / "safety.md"
BEGIN, END = "<!-- fault-matrix: begin -->", "<!-- fault-matrix: end -->"


@dataclass(frozen=True)
class Row:
    fault: str  # what happens, for the doc
    backend: str  # ideal / pybullet
    experiment: str  # experiments/<name>.yaml
    duration_s: float
    sets: tuple[str, ...]  # --set overrides that declare the fault
    action: str  # SAFE_STOP / HOLD / CLAMP / (none)
    code: str  # the supervisor's code, or the event / verdict
    exit: int  # coopgrasp run's exit code


def _fault(robot: str, kind: str, t_s: float, **extra: float) -> str:
    more = "".join(f", {k}: {v}" for k, v in extra.items())
    return f"events=[{{type: sensor_fault, robot: {robot}, fault: {kind}, t_s: {t_s}{more}}}]"


FLEXI = "robots.serial.sensor={type: flexiforce_a201, full_scale_n: 10.0}"
FIXED = "backend.object_fixed=true"
LOSS = "events=[{type: contact_loss, t_s: 12, offset_m: [0, 0, 0.2]}]"

ROWS: tuple[Row, ...] = (
    Row("NaN sample", "ideal", "ideal_grasp", 14, (_fault("serial", "nan", 12),), "SAFE_STOP", "force.not_finite", 1),
    Row("NaN for one tick", "ideal", "ideal_grasp", 14, (_fault("serial", "nan", 12, duration_s=0.001),), "SAFE_STOP", "force.not_finite", 1),
    Row("spike +20 N", "ideal", "ideal_grasp", 14, (_fault("serial", "spike", 12, magnitude_n=20),), "SAFE_STOP", "force.over_limit", 1),
    Row("negative reading (spike -50 N)", "ideal", "ideal_grasp", 8, (FIXED, _fault("parallel", "spike", 4, magnitude_n=-50)), "SAFE_STOP", "force.negative", 1),
    Row("saturation (FlexiForce full scale)", "ideal", "ideal_grasp", 14, (FLEXI, _fault("serial", "saturation", 12)), "SAFE_STOP", "force.saturated", 1),
    Row("stuck after contact", "ideal", "ideal_grasp", 10, (_fault("parallel", "stuck", 1.5),), "SAFE_STOP", "sensor.stuck", 1),
    Row("stuck at zero from t = 0", "ideal", "ideal_grasp", 4, (_fault("serial", "stuck", 0),), "(none)", "never touched (cannot be told from no contact)", 1),
    Row("dropout 30 ms", "ideal", "ideal_grasp", 14, (_fault("parallel", "dropout", 12, duration_s=0.03),), "HOLD", "sensor.stale", 0),
    Row("dropout 1 s", "ideal", "ideal_grasp", 14, (_fault("parallel", "dropout", 12, duration_s=1.0),), "SAFE_STOP", "sensor.stale", 1),
    Row("contact loss", "ideal", "ideal_grasp", 14, (LOSS, "safety.max_offset_m=0.005"), "CLAMP", "offset.limit, grasp.lost", 1),
    Row("true force above max_force_n (negative check off)", "ideal", "ideal_grasp", 8, (FIXED, "safety.negative_force_n=100", _fault("parallel", "spike", 4, magnitude_n=-50)), "(none)", "truth.force_limit", 1),
    Row("NaN sample", "pybullet", "stable_grasp", 13, (_fault("serial", "nan", 12),), "SAFE_STOP", "force.not_finite", 1),
    Row("spike +20 N", "pybullet", "stable_grasp", 13, (_fault("serial", "spike", 12, magnitude_n=20),), "SAFE_STOP", "force.saturated", 1),
    Row("negative reading (spike -50 N)", "pybullet", "stable_grasp", 13, (_fault("parallel", "spike", 12, magnitude_n=-50),), "SAFE_STOP", "force.negative", 1),
    Row("stuck after contact", "pybullet", "stable_grasp", 8, (_fault("serial", "stuck", 2.5),), "SAFE_STOP", "sensor.stuck", 1),
)  # fmt: skip


def markdown() -> str:
    """The matrix as a Markdown table, grouped by fault."""
    lines = [
        "| fault | backend | action | code / event | exit |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(ROWS, key=lambda r: (r.fault, r.backend)):
        lines.append(f"| {r.fault} | {r.backend} | {r.action} | `{r.code}` | {r.exit} |")
    return "\n".join(lines)


def block() -> str:
    """What stands between the markers in docs/safety.md."""
    return f"{BEGIN}\n{markdown()}\n{END}"


def main() -> None:
    text = DOC.read_text()
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        sys.exit(f"{DOC}: no {BEGIN} ... {END} block")
    DOC.write_text(pattern.sub(lambda _: block(), text))
    print(f"{DOC}: fault matrix of {len(ROWS)} rows")


if __name__ == "__main__":
    main()
