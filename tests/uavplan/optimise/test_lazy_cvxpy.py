"""cvxpy is imported only where a plan uses it: an autopilot-model plan solves its steps with Clarabel directly."""

import subprocess
import sys

import cvxpy
import pytest

from uavplan.optimise import conic, solve
from uavplan.optimise._cvxpy import cp

PLAN = """
import os, sys
os.environ["UAVPLAN_CACHE_DIR"] = "off"
import uavplan.app.cli, uavplan.app.pipeline, mission_io.export, sim.check
from uavplan.model.scenario import PRESETS
from uavplan.optimise.planner import plan_scenario
sc = PRESETS["paper"].replace(**{"time.slots": 5, "flight.model": sys.argv[1]})
out = plan_scenario(sc)
print(out.solution.best.min_snr > 0, "cvxpy" in sys.modules)
"""


def _plan(model: str) -> str:
    done = subprocess.run([sys.executable, "-c", PLAN, model], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout.split()


@pytest.mark.slow
def test_an_autopilot_plan_never_imports_cvxpy_and_a_paper_plan_does():
    assert _plan("autopilot") == ["True", "False"]
    assert _plan("paper") == ["True", "True"]


def test_the_stand_in_is_cvxpy_and_the_constants_are_cvxpys():
    assert cp.Variable is cvxpy.Variable and cp.Problem is cvxpy.Problem
    assert solve.SOLVER_OPTS["solver"] == cvxpy.CLARABEL
    assert conic.USABLE == (cvxpy.OPTIMAL, cvxpy.OPTIMAL_INACCURATE)
