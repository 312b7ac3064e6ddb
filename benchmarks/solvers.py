"""Benchmark: paper (bisection) vs fast (reformulation) at T = 10, 100, 600 — one run, side by side.

    python benchmarks/solvers.py [--slots 10 100 600] [--paper-max-slots 600] [--repeats 3]
"""

import argparse
import os
import platform

from uavplan.app.bench import bench_solvers, format_solver_bench

parser = argparse.ArgumentParser()
parser.add_argument("--slots", type=int, nargs="+", default=[10, 100, 600])
parser.add_argument("--paper-max-slots", type=int, default=600)
parser.add_argument("--repeats", type=int, default=3, help="best of N runs per cell")
args = parser.parse_args()
print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
      f"Python {platform.python_version()}")
rows = bench_solvers(args.slots, paper_max_slots=args.paper_max_slots, repeats=args.repeats)
print(format_solver_bench(rows))
