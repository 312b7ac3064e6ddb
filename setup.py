"""Build hook: the flight model compiled with mypyc, or plain Python where it cannot be.

The autopilot flight model (``uavplan/arduplane``: the TECS and L1 laws, the aircraft's step, the
mission runner, the leg timing, and the vehicle's parameters) is flown for every plan — the envelope's
probe flights, the exporter's timing, the check — about a million 50 Hz steps a plan.  A regular install
(``pip install .``) compiles exactly these modules, unchanged, to C with mypyc (the compiler shipped with
mypy, a build-time dependency only): the same source, the same numbers to the bit
(``tests/uavplan/arduplane/test_compiled.py``), 4-6x faster.  The compiled modules sit next to their
sources, which stay the model's one definition.

Plain Python, the same results, when:

* the install is editable (``pip install -e .``): a developer's edit of a source takes effect at once,
  never shadowed by a stale compiled copy;
* ``UAVPLAN_PURE_PYTHON=1`` is set at install time;
* mypyc or a C compiler is missing or fails: a warning (``pip install -v`` shows it: pip hides a build's
  output), then the pure-Python package.  ``python benchmarks/sim.py`` says which one is installed.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

COMPILED = [
    "uavplan/arduplane/tecs.py",
    "uavplan/arduplane/l1.py",
    "uavplan/arduplane/takeoff.py",
    "uavplan/arduplane/aircraft.py",
    "uavplan/arduplane/flight.py",
    "uavplan/arduplane/timing.py",
    "uavplan/model/vehicle.py",
]


def _warn(message: str) -> None:
    print(f"uavplan: {message}; the flight model stays plain Python (same results, slower)", file=sys.stderr)


def _pure_requested() -> bool:
    return os.environ.get("UAVPLAN_PURE_PYTHON", "").strip().lower() in ("1", "true", "yes", "on")


def _editable() -> bool:
    return any(arg in ("editable_wheel", "develop") for arg in sys.argv) or "--editable" in sys.argv


class OptionalBuildExt(build_ext):
    """build_ext that never fails the install: all compiled modules or none (they share one runtime library)."""

    def run(self) -> None:
        if getattr(self, "editable_mode", False) or self.inplace:
            return  # editable: the sources themselves run
        try:
            super().run()
        except Exception as exc:  # noqa: BLE001 — a missing compiler, headers, or a compiler error
            _warn(f"compiling the flight model failed ({exc})")
            _drop_stale_compiled()   # all or none: the modules share one runtime library


def _building() -> bool:
    """Whether this run builds (pip also runs setup.py for the metadata alone: no need to translate then)."""
    return any(arg in ("bdist_wheel", "build", "build_ext", "install") for arg in sys.argv)


def _drop_stale_compiled() -> None:
    """Remove the compiled modules in build/lib*: before every build (a module no longer compiled, or renamed,
    must not ship an earlier build's .so) and after a failed compile (none of its half)."""
    for lib in Path("build").glob("lib*"):
        for path in [*lib.glob("*__mypyc*"), *lib.glob("uavplan/**/*.so"), *lib.glob("uavplan/**/*.pyd")]:
            path.unlink()


def _extensions() -> list:
    if _building():
        _drop_stale_compiled()
    if _pure_requested() or _editable() or not _building():
        return []
    try:
        from mypyc.build import mypycify

        # numpy and pyproj are not in the isolated build environment (they install after this wheel is built):
        # their calls stay dynamic either way; the project's other modules are read for their types, not checked
        return mypycify(["--ignore-missing-imports", "--follow-imports=silent", *COMPILED], opt_level="3",
                        verbose=False)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 — mypy absent, or a type error it reports by exiting
        _warn(f"mypyc could not translate the flight model ({exc!r})")
        return []


setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt})
