"""Reference traces: every tick of the shipped experiments, kept in tests/data/reference.

A trace holds, per robot and tick, the measured and true force, the admittance offset X_r, the
measured joints q, the motion's target q_d and the applied torques, plus every event (time and
name). `python -m tests.reference_traces` re-records them with the installed code; the test in
tests/pipeline/test_reference_traces.py reproduces them. Re-record only in a commit that says
which metrics changed and why.
"""

from __future__ import annotations

import json
import lzma
import sys
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "reference"
#: the experiments traced (all at their own seed, 7)
EXPERIMENTS = ("stable_grasp", "transport", "ideal_grasp")
#: the packages whose versions decide the numbers bit for bit
PACKAGES = ("numpy", "pin", "pybullet", "eigenpy")


def versions() -> dict[str, str]:
    """The installed versions of the packages that decide a trace's numbers."""
    return {p: version(p) for p in PACKAGES}


def trace(name: str) -> dict[str, np.ndarray]:
    """Run experiments/<name>.yaml unrecorded and return its trace arrays."""
    from coopgrasp.builtins import default_registries
    from coopgrasp.config.load import load_experiment
    from coopgrasp.pipeline.build import build
    from coopgrasp.pipeline.runner import run

    registries = default_registries(plugins=False)
    loaded = load_experiment(ROOT / "experiments" / f"{name}.yaml", registries, overrides=[])
    # the Python reference path: the traces keep its numbers bit for bit; the native path is
    # held to it to 1e-9 by tests/native/test_loop.py
    runtime = build(loaded, registries, native=False)
    result = run(runtime)
    h = runtime.history
    k = h.count
    out: dict[str, np.ndarray] = {"t_ns": h.t_ns[:k].copy()}
    for i, robot in enumerate(h.robot_names):
        out[f"{robot}.force"] = h.force[:k, i].copy()
        out[f"{robot}.force_true"] = h.force_true[:k, i].copy()
        out[f"{robot}.x_r"] = h.x_r[:k, i].copy()
        out[f"{robot}.q"] = h.q[i][:k].copy()
        out[f"{robot}.q_d"] = h.q_d[i][:k].copy()
        out[f"{robot}.tau"] = h.tau[i][:k].copy()
    out["object"] = h.object[:k].copy()
    events = [[round(e.t_s, 9), e.name] for e in result.events]
    out["events"] = np.array(json.dumps({"status": result.status, "events": events}))
    return out


def path_of(name: str) -> Path:
    """Where the trace of an experiment is kept."""
    return DATA / f"{name}.npz.xz"


def save(name: str, arrays: dict[str, np.ndarray]) -> None:
    """Write a trace (npz in xz: floats of a smooth run compress well under LZMA)."""
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path_of(name).write_bytes(lzma.compress(buf.getvalue(), preset=9))


def load(name: str) -> dict[str, np.ndarray]:
    """Read a kept trace."""
    import io

    with np.load(io.BytesIO(lzma.decompress(path_of(name).read_bytes()))) as z:
        return {k: z[k] for k in z.files}


def recorded_versions() -> dict[str, str]:
    """The package versions the kept traces were made with."""
    return json.loads((DATA / "versions.json").read_text())


def main(names: list[str]) -> None:
    DATA.mkdir(parents=True, exist_ok=True)
    for name in names or EXPERIMENTS:
        arrays = trace(name)
        save(name, arrays)
        print(f"{name}: {arrays['t_ns'].size} ticks -> {path_of(name)}")
    (DATA / "versions.json").write_text(json.dumps(versions(), indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
