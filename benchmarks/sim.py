"""Benchmark: the fixed-wing simulator — a 600 s timed mission at 50 Hz (as in `uavplan bench`),
and the default plan's whole flight (takeoff, 45 km transit, service, RTL) — wall time and
real-time factor, one run.

    python benchmarks/sim.py
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uavplan.app.bench import bench_sim  # noqa: E402
from uavplan.app.pipeline import run_pipeline  # noqa: E402
from uavplan.arduplane.flight import fly_mission  # noqa: E402
from uavplan.model.scenario import PRESETS  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402

rows = list(bench_sim())
sc = PRESETS["paper"]
exp = run_pipeline(sc, check=False).export
t0 = time.perf_counter()
track = fly_mission(exp.mission, sc.frame, params_for(sc), dt_s=0.02)
rows.append(("default plan, whole flight", float(track.t_s[-1]), track.steps, time.perf_counter() - t0))
print(f"{'flight':<42s} {'sim time [s]':>12s} {'steps':>8s} {'wall [s]':>9s} {'x real time':>12s} {'us/step':>8s}")
for label, sim_s, steps, wall in rows:
    print(f"{label:<42s} {sim_s:12.1f} {steps:8d} {wall:9.3f} {sim_s / wall:12.0f} {wall / steps * 1e6:8.2f}")
