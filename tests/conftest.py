"""Shared fixtures: paths, a planned default result, and real MAVSDK peers on loopback."""

from __future__ import annotations

import atexit
import json
import os
import shutil
import socket
import sys
import tempfile
from pathlib import Path

import pytest


def _installed_packages() -> None:
    """Test the package as it is installed — compiled by a regular ``pip install``, as users run it — not the
    source tree beside the tests: ``python -m pytest`` puts the working directory first on ``sys.path``, and
    ``python -m uavplan`` in a test's subprocess would too.  An editable install maps to this same source."""
    root = Path(__file__).resolve().parents[1]

    def in_checkout(entry: str) -> bool:   # the checkout or a directory of it (benchmarks/ holds a sim.py)
        where = Path(entry or ".").resolve()
        return where == root or (root in where.parents and ".venv" not in where.parts)

    inside = [p for p in sys.path if in_checkout(p)]
    for p in inside:
        sys.path.remove(p)
    try:
        import mission_io  # noqa: F401
        import sim  # noqa: F401
        import uavplan  # noqa: F401
    except ImportError:           # not installed at all: the source tree it is (and for `python -m` too)
        return
    finally:
        sys.path[:0] = inside     # the tests package itself still imports from here
    os.environ["PYTHONSAFEPATH"] = "1"     # the same for `python -m uavplan` in a subprocess


_installed_packages()

FIXTURES = Path(__file__).parent / "fixtures"

LOCKSTEP_PATIENCE_S = 300.0
"""A lock-stepped vehicle in a test waits this long (wall) for the ground station's first TIMESYNC answer and for
each next one before its clock runs free: a liveness bound that a ground station that is only slow never reaches
(``fly`` computing a re-plan on a loaded machine: past sim-vehicle's default 3 s the clock ran free at x100 and the
flight's telemetry was lost while fly computed)."""
LIVENESS_WALL_S = 600.0
"""A wait whose end is the vehicle's (its clock, a waypoint, a message) gives up after this long of wall time: only a
vehicle that stopped reaches it.  No test budgets wall time for simulated work: a slower machine only waits longer."""


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto`` (pyproject.toml): twice the cores this process may use, at most cores + 4
    (PYTEST_XDIST_AUTO_NUM_WORKERS wins, as in xdist).  Part of the suite waits on sockets — lossy links, timeouts,
    a served vehicle paced by its speed-up — and the spare workers fill those waits: on 2 cores, the suite of
    2026-12-24 took 3 min 33 s with 3 workers, 3 min 09 s with 4 and 3 min 12 s with 5 (the same CPU time, 6 min
    04 s).  The closed-loop flights run in lock-step, so load does not change what they fly."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return int(os.environ["PYTEST_XDIST_AUTO_NUM_WORKERS"])
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(2 * cores, cores + 4)


def pytest_report_header(config) -> str:
    import uavplan

    where = Path(uavplan.__file__).resolve().parent
    built = "the source tree" if where == Path(__file__).resolve().parents[1] / "uavplan" else "installed"
    return (f"uavplan under test: {where} ({built}); after editing the source, `pip install .` again "
            "(or install with -e)")

# the envelope cache of this test run (and of the commands it starts): never the user's ~/.cache
if "UAVPLAN_CACHE_DIR" not in os.environ:
    os.environ["UAVPLAN_CACHE_DIR"] = _CACHE = tempfile.mkdtemp(prefix="uavplan-test-cache-")
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _planned(tmp_path_factory, scenario, name):
    from uavplan.optimise.planner import plan_scenario
    from uavplan.optimise.result import read_result, write_result

    out = tmp_path_factory.mktemp(name) / "result.json"
    outcome = plan_scenario(scenario)
    write_result(out, outcome.doc)
    return out, json.loads(out.read_text()), read_result(out)


@pytest.fixture(scope="session")
def default_result(tmp_path_factory):
    """(path to result.json, its document, PlanResult) of the default scenario on the seed paper's
    idealised model (``[flight] model = "paper"``), planned once."""
    from uavplan.model.scenario import PRESETS

    return _planned(tmp_path_factory, PRESETS["paper"].replace(**{"flight.model": "paper"}), "default")


@pytest.fixture(scope="session")
def flyable_result(tmp_path_factory):
    """The same for the default scenario as it is (the ``autopilot`` flight model)."""
    from uavplan.model.scenario import PRESETS

    return _planned(tmp_path_factory, PRESETS["paper"], "flyable")


@pytest.fixture(scope="session")
def mavsdk_mission_raw():
    """MAVSDK's MissionRaw plugin of a GCS connected over loopback UDP to a MAVSDK autopilot.

    Its ``import_qgroundcontrol_mission`` / ``import_mission_planner_mission`` are the
    third-party parsers our exports must satisfy.
    """
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionRaw

    port = free_udp_port()
    cfg = mavsdk.Configuration.create_with_component_type
    flavour = mavsdk.Mavsdk(cfg(mavsdk.ComponentType.AUTOPILOT))
    flavour.add_any_connection(f"udpin://127.0.0.1:{port}")
    gcs = mavsdk.Mavsdk(cfg(mavsdk.ComponentType.GROUND_STATION))
    gcs.add_any_connection(f"udpout://127.0.0.1:{port}")
    system = gcs.first_autopilot(10.0)
    assert system is not None, "MAVSDK GCS did not discover the MAVSDK autopilot on loopback"
    plugin = MissionRaw(system)
    yield plugin
    plugin.destroy()
    gcs.destroy()
    flavour.destroy()
