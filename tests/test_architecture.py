"""The house plan, checked: imports read with ``ast`` from the source of the three packages.

Layers, lowest first (README, *Architecture*); a module imports only from its own layer or below:

    foundation (uavplan.errors, .units, .frames, .output, .parallel) <- uavplan.voyage <- uavplan.model
        <- uavplan.arduplane <- uavplan.optimise <- uavplan.fleet <- mission_io <- sim <- uavplan.app

So only the application layer (and tests, benchmarks) imports ``mission_io`` or ``sim``; no
import of another of the three packages hides inside a function; no module cycle.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("uavplan", "mission_io", "sim")
LAYERS = (
    ("foundation", ("uavplan", "uavplan.errors", "uavplan.units", "uavplan.frames", "uavplan.output",
                    "uavplan.parallel")),
    ("voyage", ("uavplan.voyage",)),
    ("model", ("uavplan.model",)),
    ("arduplane", ("uavplan.arduplane",)),
    ("optimise", ("uavplan.optimise",)),
    ("fleet", ("uavplan.fleet",)),
    ("mission_io", ("mission_io",)),
    ("sim", ("sim",)),
    ("app", ("uavplan.app", "uavplan.__main__")),
)
LONG_FUNCTION_LINES = 80
LONG_FUNCTIONS_ALLOWED = 3


def _modules() -> dict[str, Path]:
    mods = {}
    for top in PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def _layer(module: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    assert rank is not None, f"{module} belongs to no layer: add it to LAYERS and to the README"
    return rank


def _imports(module: str):
    """(target module, line, inside a function) of every import of a project module in ``module``."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            assert node.level == 0, f"{path}:{node.lineno}: relative import; the house uses absolute ones"
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        inside, up = False, node
        while up in parents:
            up = parents[up]
            inside = inside or isinstance(up, (ast.FunctionDef, ast.AsyncFunctionDef))
        for name in names:
            if name.split(".")[0] not in PACKAGES:
                continue
            target = max((m for m in MODULES if name == m or name.startswith(m + ".")), key=len, default=None)
            if target and target != module:
                yield target, node.lineno, inside


@pytest.mark.slow
def test_every_import_runs_down_the_layers():
    upward = [f"{MODULES[m].relative_to(ROOT)}:{line} ({LAYERS[_layer(m)][0]}) imports {t} ({LAYERS[_layer(t)][0]})"
              for m in MODULES for t, line, _ in _imports(m) if _layer(t) > _layer(m)]
    assert not upward, "imports up the layers:\n" + "\n".join(upward)


def test_only_the_application_imports_mission_io_or_sim():
    app = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["uavplan"].split(":")[0]
    app_pkg = app.rsplit(".", 1)[0]
    bad = []
    for m in MODULES:
        top = m.split(".")[0]
        in_app = m == app_pkg or m.startswith(app_pkg + ".") or m == "uavplan.__main__"
        for t, line, _ in _imports(m):
            tt = t.split(".")[0]
            if not in_app and ((top == "uavplan" and tt in ("mission_io", "sim"))
                               or (top == "mission_io" and tt == "sim")):
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line} -> {t}")
    assert app_pkg == "uavplan.app"
    assert not bad, "\n".join(bad)


def test_no_cross_package_import_inside_a_function():
    hidden = [f"{MODULES[m].relative_to(ROOT)}:{line} -> {t}" for m in MODULES for t, line, inside in _imports(m)
              if inside and t.split(".")[0] != m.split(".")[0]]
    assert not hidden, "imports hidden in functions:\n" + "\n".join(hidden)


def test_no_module_cycle():
    edges = {m: {t for t, _, _ in _imports(m) if not MODULES[t].name == "__init__.py"} for m in MODULES}
    state: dict[str, int] = {}
    cycles = []

    def visit(v, path):
        state[v] = 1
        path.append(v)
        for w in sorted(edges[v]):
            if state.get(w) == 1:
                cycles.append(" -> ".join(path[path.index(w):] + [w]))
            elif w not in state:
                visit(w, path)
        path.pop()
        state[v] = 2

    for v in MODULES:
        if v not in state:
            visit(v, [])
    assert not cycles, "\n".join(cycles)


def test_functions_a_reader_can_hold():
    long_functions = []
    for m, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > LONG_FUNCTION_LINES:
                    long_functions.append(f"{path.relative_to(ROOT)}:{node.name} {n} lines")
    assert len(long_functions) <= LONG_FUNCTIONS_ALLOWED, "\n".join(sorted(long_functions))


APP_MODULE_LINES = 400


def test_the_application_modules_stay_small():
    """The application layer dispatches and writes: a module of it past APP_MODULE_LINES holds a concept that
    belongs in a layer below (the campaign's arithmetic in uavplan.fleet, the flight model's timing in
    uavplan.arduplane)."""
    big = [f"{path.relative_to(ROOT)}: {len(path.read_text().splitlines())} lines" for m, path in MODULES.items()
           if m.startswith("uavplan.app") and len(path.read_text().splitlines()) > APP_MODULE_LINES]
    assert not big, "\n".join(big)


def test_every_layer_is_in_the_readme():
    """README's layer diagram names every layer of LAYERS (the package names at the left of its lines)."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    diagram = readme[readme.index("## Architecture"):].split("```")[1]
    named = {line.split()[0] for line in diagram.splitlines() if line.strip() and not line.startswith(" " * 6)}
    want = {"foundation" if name == "foundation" else prefixes[0] for name, prefixes in LAYERS}
    assert want <= named, want - named
