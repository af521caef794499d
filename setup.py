"""The optional native extension (coopgrasp/native/src): built when a C compiler is present.

Without one, the install goes on and coopgrasp runs its Python path (it says so once at run
time). The build's hash (of the C sources) is compiled in, so a stale build is detected.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SRC = Path("coopgrasp") / "native" / "src"
SOURCES = [SRC / "kernel.c", SRC / "span.c", SRC / "module.c"]
WARNINGS = ["-Wall", "-Wextra", *(["-Werror"] if os.environ.get("COOPGRASP_WERROR") else [])]


def source_hash() -> str:
    """sha256 over the C sources and header, in a fixed order (the same as native/__init__)."""
    h = hashlib.sha256()
    for path in sorted(SRC.glob("*.[ch]")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


class OptionalBuildExt(build_ext):
    """build_ext that warns instead of failing: the package works without its native part."""

    def run(self) -> None:
        try:
            super().run()
        except Exception as exc:  # no compiler at all (setuptools raises several kinds)
            self._warn(exc)

    def build_extension(self, ext: Extension) -> None:
        try:
            super().build_extension(ext)
        except Exception as exc:  # the compiler failed
            self._warn(exc)

    @staticmethod
    def _warn(exc: BaseException) -> None:
        print(
            f"WARNING: coopgrasp's native control path was not built ({exc}); "
            "coopgrasp will run its Python path. Install a C compiler and reinstall for speed.",
            file=sys.stderr,
        )


setup(
    ext_modules=[
        Extension(
            "coopgrasp.native._core",
            sources=[str(s) for s in SOURCES],
            depends=[str(SRC / "kernel.h"), str(SRC / "span.h")],
            define_macros=[("CG_BUILD_HASH", f'"{source_hash()}"')],
            # the same rounding as the Python reference: no fused multiply-add, no fast math;
            # every warning on, and fatal where COOPGRASP_WERROR is set (CI and the sanitizer
            # build): a user's compiler that warns differently must not fail the install
            extra_compile_args=["-O2", "-ffp-contract=off", "-fno-fast-math", *WARNINGS],
            libraries=["m"],
        )
    ],
    cmdclass={"build_ext": OptionalBuildExt},
)
