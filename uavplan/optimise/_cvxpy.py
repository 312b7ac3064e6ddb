"""cvxpy, imported when first used.

The paper's algorithm, the fast reformulation and the power subproblems are written in cvxpy; a plan on the
autopilot flight model solves its steps with Clarabel directly (:mod:`uavplan.optimise.legstep`) and never
touches cvxpy, whose import alone takes a third of a second.  ``from uavplan.optimise._cvxpy import cp`` gives a
stand-in for ``import cvxpy as cp`` that imports cvxpy at the first attribute looked up on it.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["cp"]


class _LazyCvxpy:
    __slots__ = ()

    def __getattr__(self, name: str) -> Any:
        return getattr(importlib.import_module("cvxpy"), name)

    def __repr__(self) -> str:
        return "<cvxpy, imported on first use>"


cp: Any = _LazyCvxpy()
