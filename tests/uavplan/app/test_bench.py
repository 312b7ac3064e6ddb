"""Smoke test of the benchmark functions (they are run by hand; here only their output shape)."""

import pytest

from uavplan.app.bench import bench_rate, bench_sim, bench_solvers, format_solver_bench


@pytest.mark.slow
def test_benchmarks_produce_their_tables():
    rows = bench_solvers((10,), repeats=1, progress=None)
    assert {r.variant for r in rows} == {"paper", "fast", "fast, 1 start", "fast, fixed-power step, 1 start"}
    assert "paper/this" in format_solver_bench(rows)
    names = [r[0] for r in bench_rate(40)]
    assert names[0].startswith("series") and len(names) == 3
    ((label, sim_s, steps, wall),) = bench_sim()
    assert sim_s > 600 and steps > 30_000 and wall > 0
