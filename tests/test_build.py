"""The build as pip runs it (setup.py, build_backend.py): what a machine without a compiler gets and is told, a
compiler's warnings not turning into the slow build, and mypy asked for only where a compile is attempted.

The wheels are built by pip from a copy of the sources (pip's own isolated build environment, as a user's
``pip install .``), and the pure wheel is run to read what it says.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("uavplan", "sim", "mission_io", "setup.py", "pyproject.toml", "build_backend.py", "README.md",
           "MANIFEST.in")


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _wheel(tmp_path: Path, compiled: list[str] | None = None, **env) -> tuple[Path, str]:
    """pip wheel of a copy of the sources with ``env`` (and, given ``compiled``, setup.py compiling only those
    modules); the wheel and pip's verbose output."""
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.pyd"))
        else:
            shutil.copy2(ROOT / name, src / name)
    if compiled is not None:
        text = (src / "setup.py").read_text(encoding="utf-8")
        edited = re.sub(r"(?ms)^COMPILED = \[.*?^\]", "COMPILED = " + repr(compiled), text, count=1)
        assert edited != text
        (src / "setup.py").write_text(edited, encoding="utf-8")
    run_env = {k: v for k, v in os.environ.items() if k not in ("UAVPLAN_PURE_PYTHON", "CC", "CFLAGS")}
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", str(tmp_path / "dist"),
                           str(src)], capture_output=True, text=True, env={**run_env, **env}, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    return wheel, done.stdout + done.stderr


def test_the_backend_asks_for_mypy_only_for_a_build_that_compiles(monkeypatch):
    backend = _load("uavplan_build_backend", ROOT / "build_backend.py")
    for hook in ("wheel", "editable", "sdist"):        # setuptools' own (it runs setup.py): what it asks, unchanged
        monkeypatch.setattr(backend._setuptools, f"get_requires_for_build_{hook}", lambda config_settings=None: ["x"])
    monkeypatch.delenv("UAVPLAN_PURE_PYTHON", raising=False)
    assert backend.get_requires_for_build_wheel() == ["x", backend.MYPY]
    assert backend.get_requires_for_build_editable() == ["x"] == backend.get_requires_for_build_sdist()
    monkeypatch.setenv("UAVPLAN_PURE_PYTHON", "1")
    assert backend.get_requires_for_build_wheel() == ["x"]


def test_mypycs_flags_lose_only_werror(monkeypatch, tmp_path):
    """mypyc passes -Werror to the C compiler (mypyc/build.py); setup.py drops it and keeps every other flag."""
    from setuptools import Extension

    flags = ["-O3", "-fvisibility=hidden", "-Werror", "-Wno-unused-function"]
    fake = type(sys)("mypyc.build")
    fake.mypycify = lambda *a, **kw: [Extension("m", ["m.c"], extra_compile_args=list(flags))]
    monkeypatch.setitem(sys.modules, "mypyc", type(sys)("mypyc"))
    monkeypatch.setitem(sys.modules, "mypyc.build", fake)
    setup_py = _load("uavplan_setup", ROOT / "setup.py")
    monkeypatch.setattr(setup_py, "_compiler_problem", lambda: None)
    monkeypatch.setattr(sys, "argv", ["setup.py", "bdist_wheel"])
    monkeypatch.delenv("UAVPLAN_PURE_PYTHON", raising=False)
    monkeypatch.chdir(tmp_path)
    (ext,) = setup_py._extensions()
    assert ext.extra_compile_args == ["-O3", "-fvisibility=hidden", "-Wno-unused-function"]


@pytest.mark.slow
def test_no_compiler_gives_a_pure_wheel_that_says_so(tmp_path):
    """CC=/bin/false: a py3-none-any wheel with no compiled module (not a platform wheel holding none), the
    reason in pip's output and in the package, and every command that flies the model says it on stderr."""
    wheel, log = _wheel(tmp_path, CC="/bin/false")
    assert wheel.name.endswith("-py3-none-any.whl")
    with zipfile.ZipFile(wheel) as z:
        assert not [n for n in z.namelist() if n.endswith((".so", ".pyd"))]
        note = z.read("uavplan/_build.txt").decode().strip()
        z.extractall(tmp_path / "site")
    assert note.startswith("plain: failed: no working C compiler (/bin/false could not compile")
    assert "uavplan: no working C compiler" in log
    run = [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(tmp_path / 'site')!r}); "
           "from uavplan.app.cli import main; sys.exit(main(sys.argv[1:]))"]
    version = subprocess.run(run + ["--version"], capture_output=True, text=True, timeout=120)
    assert "flight model plain Python (failed: no working C compiler" in version.stdout
    assert "note:" not in version.stderr     # --version says it in its own words, once
    check = subprocess.run(run + ["plan", str(tmp_path / "absent.toml")], capture_output=True, text=True,
                           timeout=120)
    assert check.returncode != 0
    assert check.stderr.splitlines()[0].startswith("uavplan: note: the flight model runs as plain Python, 4-6x "
                                                   "slower: its compile failed at install (no working C compiler")


@pytest.mark.slow
def test_compiler_warnings_do_not_give_the_slow_build(tmp_path):
    """CFLAGS=-Wpedantic: gcc and clang warn on mypyc's runtime (function/object pointer casts); with mypyc's
    -Werror that failed the compile and quietly installed plain Python.  The wheel is compiled.  One module
    (l1.py, which imports only math) meets the runtime's warnings: 7 s here, where the seven modules took 26 s;
    every install compiles all seven (CI's own, and tests/uavplan/arduplane/test_compiled.py flies them)."""
    if shutil.which(os.environ.get("CC", "cc")) is None:
        pytest.skip("no C compiler here")
    wheel, log = _wheel(tmp_path, compiled=["uavplan/arduplane/l1.py"], CFLAGS="-Wpedantic")
    assert "warning:" in log                  # the compiler did warn
    assert not wheel.name.endswith("-none-any.whl")
    with zipfile.ZipFile(wheel) as z:
        assert z.read("uavplan/_build.txt").decode().strip() == "compiled"
        assert any(n.startswith("uavplan/arduplane/l1.") and n.endswith(".so") for n in z.namelist())
