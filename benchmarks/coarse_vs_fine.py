"""Study: the paper's coarse plan (T = 10, dt = 60 s) flown by the simulator, against finer plans.

For each (T, a_max): plan (fast), export, fly the mission, and compare the minimum rate along the
flown path with the planned minimum; the verdict and the worst waypoint timing error show whether
ArduPlane could fly the plan on time.  Service time 600 s throughout.

    python benchmarks/coarse_vs_fine.py
"""

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission_io.export import make_export  # noqa: E402
from sim.params import params_for  # noqa: E402
from sim.report import run_check  # noqa: E402
from uavplan.planner import make_plan  # noqa: E402
from uavplan.result import read_result, write_result  # noqa: E402
from uavplan.scenario import PRESETS  # noqa: E402

CASES = [(10, 10.0), (60, 10.0), (120, 10.0), (120, 0.2), (120, 0.1), (600, 0.2), (600, 0.1)]

print(f"{'T':>4s} {'dt [s]':>6s} {'a_max':>6s} {'planned':>8s} {'flown':>8s} {'gap':>7s} {'worst timing':>13s} "
      f"{'verdict':>7s}  {'plan [s]':>8s} {'check [s]':>9s}")
for slots, accel in CASES:
    sc = PRESETS["paper"].replace(**{"time.slots": slots, "time.slot_s": 600.0 / slots, "uav.accel_max_m_s2": accel})
    t0 = time.perf_counter()
    out = make_plan(sc)
    t_plan = time.perf_counter() - t0
    path = Path(tempfile.mkdtemp()) / "result.json"
    write_result(path, out.doc)
    plan = read_result(path)
    exp = make_export(plan)
    t0 = time.perf_counter()
    check = run_check(exp.mission, sc, params_for(sc), schedule=exp.schedule)
    t_check = time.perf_counter() - t0
    d = check.doc
    errs = [w["error_s"] for w in d["waypoints"] if w["error_s"] is not None]
    worst = max(errs, key=abs)
    gap = d["min_rate_flown_bps_hz"] - d["min_rate_planned_bps_hz"]
    print(f"{slots:4d} {600.0 / slots:6.1f} {accel:6.2f} {d['min_rate_planned_bps_hz']:8.3f} "
          f"{d['min_rate_flown_bps_hz']:8.3f} {gap:+7.3f} {worst:+12.1f}s {d['verdict']:>7s}  {t_plan:8.2f} {t_check:9.2f}")
