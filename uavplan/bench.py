"""Solver benchmark: the paper's bisection method vs the fast reformulation, side by side.

Each row solves the paper preset at a given slot count T (dt = 600 s / T, so the service
time stays 600 s) with both methods in the same process and prints wall time, min SNR,
iterations and solver calls, and the speed ratio paper/fast.  Times exclude the baselines,
which both methods compute identically.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from .channel import link_model
from .scenario import PRESETS
from .solve import solve_fast, solve_paper
from .units import lin_to_db

__all__ = ["bench_solvers", "format_solver_bench"]


@dataclass(frozen=True)
class SolverRow:
    slots: int
    variant: str
    time_s: float
    min_snr_db: float
    iterations: int
    solver_calls: int


VARIANTS = {
    "paper": lambda m: solve_paper(m),
    "fast": lambda m: solve_fast(m),
    "fast, 1 start": lambda m: solve_fast(m, single_start=True),
    "fast, fixed-power step, 1 start": lambda m: solve_fast(m, trajectory_step="fixed_power", single_start=True),
}


def bench_solvers(slot_counts=(10, 100, 600), *, paper_max_slots: int = 600, repeats: int = 1,
                  scenario=None, progress=print) -> list[SolverRow]:
    """Run every variant at every T; the paper method only up to ``paper_max_slots``."""
    base = scenario or PRESETS["paper"]
    rows = []
    for n in slot_counts:
        sc = base.replace(**{"time.slots": n, "time.slot_s": base.duration_s / n})
        model = link_model(sc)
        for name, fn in VARIANTS.items():
            if name == "paper" and n > paper_max_slots:
                continue
            best = None
            for _ in range(repeats):
                t0 = time.perf_counter()
                plan = fn(model)
                wall = time.perf_counter() - t0
                t = min(plan.solve_time_s, wall)
                if best is None or t < best[0]:
                    best = (t, plan)
            t, plan = best
            rows.append(SolverRow(n, name, t, float(lin_to_db(plan.best.min_snr)), plan.best.iterations,
                                  plan.solver_calls))
            if progress:
                progress(f"  T = {n:4d}  {name:<32s} {t:8.3f} s")
    return rows


def format_solver_bench(rows: list[SolverRow]) -> str:
    lines = [f"{'T':>5s} {'method':<32s} {'time [s]':>9s} {'min SNR [dB]':>13s} {'iters':>6s} {'calls':>6s} "
             f"{'paper/this':>11s}"]
    for r in rows:
        paper = next((p for p in rows if p.slots == r.slots and p.variant == "paper"), None)
        ratio = f"{paper.time_s / r.time_s:10.1f}x" if paper else "         --"
        lines.append(f"{r.slots:5d} {r.variant:<32s} {r.time_s:9.3f} {r.min_snr_db:13.3f} {r.iterations:6d} "
                     f"{r.solver_calls:6d} {ratio}")
    return "\n".join(lines)
