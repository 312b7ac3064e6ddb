"""One place that calls cvxpy's solve: statuses are checked by the callers, not warnings.

cvxpy warns "Solution may be inaccurate" for OPTIMAL_INACCURATE; every caller in uavplan
checks the status and verifies the solution itself (kinematic residuals, true constraints
through the closed-form power step), so the warning is silenced here and the status is
returned instead.  A solver crash becomes the status ``"solver_error"``.
"""

from __future__ import annotations

import warnings

from uavplan.optimise._cvxpy import cp

__all__ = ["solve_problem", "USABLE"]

USABLE = ("optimal", "optimal_inaccurate")   # cvxpy.OPTIMAL, cvxpy.OPTIMAL_INACCURATE


def solve_problem(prob: cp.Problem, opts: dict) -> str:
    """Solve ``prob`` with ``opts``; return its status (``"solver_error"`` on a crash)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        warnings.filterwarnings("ignore", message="The problem includes expressions that don't support")
        warnings.filterwarnings("ignore", message="Power atom with exponent")
        try:
            prob.solve(**opts)
        except cp.error.SolverError:
            return "solver_error"
    return prob.status
