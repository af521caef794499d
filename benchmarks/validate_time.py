"""Where `coopgrasp validate EXPERIMENT` spends its time: imports against the rest (loading,
building every component, the simulated sensor calibration, the checks).

A first child process runs the command once and lists every module it imported; each timed
child then imports exactly those modules (in the same order: "imports") and runs the command
in-process ("own": what validate spends after its imports). Twice per repeat: with an empty
calibration cache (the first build of a sensor configuration runs its calibration procedure)
and with the cache the first filled. Prints the median of N repeats, in ms.

    /work/bin/cgenv python benchmarks/validate_time.py [experiments/stable_grasp.yaml] [N]
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile

LIST = r"""
import contextlib, io, json, sys
before = set(sys.modules)
from coopgrasp.cli import app
with contextlib.redirect_stdout(io.StringIO()):
    try:
        app(["validate", sys.argv[1]], standalone_mode=False)
    except SystemExit:
        pass
print(json.dumps([m for m in sys.modules if m not in before]))
"""

TIMED = r"""
import contextlib, importlib, io, json, sys, time
modules = json.loads(sys.argv[2])
t0 = time.perf_counter()
for m in modules:
    try:
        importlib.import_module(m)
    except Exception:
        pass
from coopgrasp.cli import app
t1 = time.perf_counter()
out = io.StringIO()
with contextlib.redirect_stdout(out):
    app(["validate", sys.argv[1]], standalone_mode=False)
t2 = time.perf_counter()
assert ": ok" in out.getvalue(), out.getvalue()
print(json.dumps({"imports": t1 - t0, "own": t2 - t1}))
"""


def _child(code: str, args: list[str], cache: str) -> str:
    env = {**os.environ, "COOPGRASP_CACHE_DIR": cache}
    done = subprocess.run(
        [sys.executable, "-c", code, *args], check=True, capture_output=True, text=True, env=env
    )
    return done.stdout.strip().splitlines()[-1]


def main() -> None:
    path = sys.argv[1] if len(sys.argv) > 1 else "experiments/stable_grasp.yaml"
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 7
    with tempfile.TemporaryDirectory() as scratch:
        modules = _child(LIST, [path], os.path.join(scratch, "list"))
        figures: dict[str, list[dict[str, float]]] = {"cold": [], "warm": []}
        for k in range(n):
            cache = os.path.join(scratch, f"cache{k}")
            for kind in ("cold", "warm"):  # the warm run reads what the cold one wrote
                figures[kind].append(json.loads(_child(TIMED, [path, modules], cache)))
    print(f"coopgrasp validate {path} ({len(json.loads(modules))} modules, n={n}, median):")
    for kind, runs in figures.items():
        imports = statistics.median(r["imports"] for r in runs) * 1e3
        own = [r["own"] * 1e3 for r in runs]
        mid = statistics.median(own)
        print(
            f"  calibration cache {kind}: imports {imports:.0f} ms, own {mid:.0f} ms"
            f" (min {min(own):.0f}, max {max(own):.0f})"
        )


if __name__ == "__main__":
    main()
