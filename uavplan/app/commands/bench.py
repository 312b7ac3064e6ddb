"""``uavplan bench``: the solvers, the ergodic-rate evaluator and the simulator, side by side."""

from __future__ import annotations

import sys

from uavplan.app.bench import run_all


def run(args) -> int:
    print(run_all(quick=args.quick, progress=lambda s: print(s, file=sys.stderr)))
    return 0
