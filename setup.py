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
* mypyc or a working C compiler is missing (probed before translating: a one-line C file that includes
  ``Python.h``, built with the compiler setuptools would use, ``CC`` included), or the compile fails: a
  warning (``pip install -v`` shows it: pip hides a build's output), then the pure-Python package — a
  ``py3-none-any`` wheel when the probe failed, never a platform wheel holding no compiled module.

Every non-editable build records its outcome in the package (``uavplan/_build.txt``: ``compiled``,
``plain: requested`` or ``plain: failed: <why>``): ``uavplan --version`` says which, and after a failed
compile every command that flies the model says so on stderr, where a user sees it.

mypyc's own C flags include ``-Werror``: a warning from a newer compiler would fail the compile and quietly give
the slow build.  It is removed; warnings stay warnings.  mypy (mypyc) is a build requirement only of a build
that compiles (``build_backend.py`` asks for it; an editable or ``UAVPLAN_PURE_PYTHON`` build does not).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

COMPILED = [
    "uavplan/arduplane/tecs.py",
    "uavplan/arduplane/l1.py",
    "uavplan/arduplane/takeoff.py",
    "uavplan/arduplane/aircraft.py",
    "uavplan/arduplane/flight.py",
    "uavplan/arduplane/timing.py",
    "uavplan/model/vehicle.py",
]


BUILD_NOTE = "uavplan/_build.txt"
"""The build's outcome, installed with the package (read by ``uavplan.app.cli.build_note``)."""
_outcome = {"note": "compiled"}


def _warn(message: str) -> None:
    print(f"uavplan: {message}; the flight model stays plain Python (same results, slower)", file=sys.stderr)
    _outcome["note"] = f"plain: failed: {message}"


def _write_note(build_lib: str) -> None:
    path = Path(build_lib) / BUILD_NOTE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_outcome["note"] + "\n", encoding="utf-8")


def _pure_requested() -> bool:
    return os.environ.get("UAVPLAN_PURE_PYTHON", "").strip().lower() in ("1", "true", "yes", "on")


def _editable() -> bool:
    return any(arg in ("editable_wheel", "develop") for arg in sys.argv) or "--editable" in sys.argv


class NotedBuildPy(build_py):
    """build_py that records the build's outcome so far (build_ext, which runs after it, records a failure)."""

    def run(self) -> None:
        super().run()
        if not getattr(self, "editable_mode", False):
            _write_note(self.build_lib)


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
            _write_note(self.build_lib)


def _building() -> bool:
    """Whether this run builds (pip also runs setup.py for the metadata alone: no need to translate then)."""
    return any(arg in ("bdist_wheel", "build", "build_ext", "install") for arg in sys.argv)


def _drop_stale_compiled() -> None:
    """Remove the compiled modules in build/lib*: before every build (a module no longer compiled, or renamed,
    must not ship an earlier build's .so) and after a failed compile (none of its half)."""
    for lib in Path("build").glob("lib*"):
        for path in [*lib.glob("*__mypyc*"), *lib.glob("uavplan/**/*.so"), *lib.glob("uavplan/**/*.pyd")]:
            path.unlink()


def _compiler_problem() -> str | None:
    """Why no C extension can be built here (None: one can): a one-line C file including ``Python.h``, compiled
    with the compiler build_ext would use (``CC``, ``CFLAGS`` honoured)."""
    import sysconfig
    import tempfile

    from setuptools._distutils.ccompiler import new_compiler
    from setuptools._distutils.sysconfig import customize_compiler

    compiler = new_compiler()
    try:
        customize_compiler(compiler)
        with tempfile.TemporaryDirectory() as tmp:
            source = Path(tmp) / "probe.c"
            source.write_text("#include <Python.h>\nint uavplan_probe(void) { return 0; }\n", encoding="utf-8")
            compiler.compile([str(source)], output_dir=tmp, include_dirs=[sysconfig.get_paths()["include"]])
    except Exception as exc:  # noqa: BLE001 — CompileError, a missing executable, anything: no compile here
        cc = (getattr(compiler, "compiler_so", None) or ["the C compiler"])[0]
        return f"no working C compiler ({cc} could not compile a test file including Python.h: {type(exc).__name__})"
    return None


def _extensions() -> list:
    if _building():
        _drop_stale_compiled()
    if _pure_requested():
        _outcome["note"] = "plain: requested (UAVPLAN_PURE_PYTHON)"
        return []
    if _editable() or not _building():
        return []
    problem = _compiler_problem()
    if problem is not None:
        _warn(problem)
        return []
    try:
        from mypyc.build import mypycify

        # numpy and pyproj are not in the isolated build environment (they install after this wheel is built):
        # their calls stay dynamic either way; the project's other modules are read for their types, not checked
        extensions = mypycify(["--ignore-missing-imports", "--follow-imports=silent", *COMPILED], opt_level="3",
                              verbose=False)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 — mypy absent, or a type error it reports by exiting
        _warn(f"mypyc could not translate the flight model ({exc!r})")
        return []
    for ext in extensions:      # a new compiler's new warning must not turn into the slow build
        ext.extra_compile_args = [a for a in ext.extra_compile_args if a != "-Werror"]
    return extensions


if __name__ == "__main__":     # setuptools runs this file as __main__; a test imports it for its functions
    setup(ext_modules=_extensions(), cmdclass={"build_ext": OptionalBuildExt, "build_py": NotedBuildPy})
