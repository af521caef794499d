"""The compiled per-tick control path of the built-in components (C, built at install time).

`pip install -e .` compiles `src/kernel.c` and `src/module.c` into `coopgrasp.native._core`
when a C compiler is present (setup.py; a failed build only warns). Without it, when the build
is stale (its compiled-in hash differs from the sources beside it), or when the environment
sets COOPGRASP_NO_NATIVE (the CI's fallback step), `available()` is False and coopgrasp runs
the Python reference classes, saying so once (`note_fallback`).

The Python classes (sensors/, control/, robots/kinematics.py) stay the readable reference of
the science: the native path follows them operation by operation and its tests hold it to them.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Any

_SRC = Path(__file__).resolve().parent / "src"
_state: dict[str, Any] = {}


def source_hash() -> str:
    """sha256 (16 hex digits) of the C sources beside this file (as setup.py computes it)."""
    h = hashlib.sha256()
    for path in sorted(_SRC.glob("*.[ch]")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _load() -> tuple[Any, str]:
    """(the extension module or None, why it is not usable)."""
    if "core" not in _state:
        core, why = None, ""
        if os.environ.get("COOPGRASP_NO_NATIVE"):
            _state["core"], _state["why"] = None, "COOPGRASP_NO_NATIVE is set"
            return None, _state["why"]
        try:
            from coopgrasp.native import _core as core  # type: ignore[attr-defined]
        except ImportError as exc:
            why = f"the native extension is not built ({exc})"
        if core is not None and _SRC.is_dir() and core.build_hash() != source_hash():
            why = (
                f"the native extension is stale (built from {core.build_hash()}, sources are "
                f"{source_hash()}): reinstall with `pip install -e .`"
            )
            core = None
        _state["core"], _state["why"] = core, why
    return _state["core"], _state["why"]


def available() -> bool:
    """True if the compiled path can run here."""
    return _load()[0] is not None


def core() -> Any:
    """The extension module (raises ImportError when it is not available)."""
    mod, why = _load()
    if mod is None:
        raise ImportError(why)
    return mod


def build_hash() -> str:
    """The hash of the sources the loaded extension was built from ('' when not available)."""
    mod = _load()[0]
    return mod.build_hash() if mod is not None else ""


def unavailable_reason() -> str:
    """Why the native path cannot run ('' when it can)."""
    return _load()[1]


def note_fallback() -> None:
    """Say once per process that the Python path runs because the native one cannot."""
    if not _state.get("noted") and not available():
        _state["noted"] = True
        print(
            f"coopgrasp: running the Python control path: {unavailable_reason()} "
            "(a C compiler at install time builds the faster native path)",
            file=sys.stderr,
        )
