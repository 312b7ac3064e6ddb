"""Benchmark: the fixed-wing simulator — a 600 s timed mission at 50 Hz, and the default plan's
whole flight (takeoff, 45 km transit, service, RTL) — wall time and real-time factor, one run.

    python benchmarks/sim.py
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_io.export import make_export  # noqa: E402
from mission_io.frames import LocalFrame  # noqa: E402
from sim.fly import fly_mission  # noqa: E402
from sim.params import params_for  # noqa: E402
from tests.sim.test_sim import _mission  # noqa: E402
from uavplan.planner import make_plan  # noqa: E402
from uavplan.result import read_result, write_result  # noqa: E402
from uavplan.scenario import PRESETS  # noqa: E402

sc = PRESETS["paper"]
frame = LocalFrame(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_amsl_m)
params = params_for(sc, overrides={"AIRSPEED_CRUISE": 30.0})
# 600 s of flight: 20 waypoints 900 m apart, flown at 30 m/s, starting on the first leg.
straight = _mission([(900.0 * (k + 1), 150.0 * (k % 2), 0.0) for k in range(20)], [30.0] + [None] * 19)
rows = []
for label, mission in (("600 s timed mission, 20 waypoints", straight),):
    best = None
    for _ in range(3):
        t0 = time.perf_counter()
        track = fly_mission(mission, frame, params, dt_s=0.02)
        wall = time.perf_counter() - t0
        best = wall if best is None else min(best, wall)
    rows.append((label, track.t_s[-1], track.steps, best))
tmp = Path(__import__("tempfile").mkdtemp())
out = make_plan(sc)
write_result(tmp / "r.json", out.doc)
exp = make_export(read_result(tmp / "r.json"))
t0 = time.perf_counter()
track = fly_mission(exp.mission, frame, params_for(sc), dt_s=0.02)
rows.append(("default plan, whole flight", track.t_s[-1], track.steps, time.perf_counter() - t0))
print(f"{'flight':<36s} {'sim time [s]':>12s} {'steps':>8s} {'wall [s]':>9s} {'x real time':>12s} {'us/step':>8s}")
for label, sim_s, steps, wall in rows:
    print(f"{label:<36s} {sim_s:12.1f} {steps:8d} {wall:9.3f} {sim_s / wall:12.0f} {wall / steps * 1e6:8.2f}")
