"""Benchmark: the simulator against every recorded ArduPlane SITL flight (tests/fixtures/sitl/*), one run.

    python benchmarks/sim_vs_sitl.py

Per flight: the worst waypoint-arrival error, the drift of the arrival error along the flight (a
ground-speed bias, s per 100 s), the mean track distance at the same instant and the takeoff's
completion — for the model as it is (SITL's pitot: EAS / EAS2TAS(altitude), SIM_ARSPD_RATIO 1.99 against
ArduPilot's ARSPD_RATIO 2, the zero biased by half of SIM_ARSPD_RND; the roll-rate lag; the slip) beside the
model of 2026-12-15 (the same pitot without its bias, a first-order roll, no slip) and a true sensor.  The SITL
vehicle's own parameter file is used for all; the straight_* flights are the porpoising calibration.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from mission_io.vehicle_io import read_mission_file  # noqa: E402
from sim.sitl_compare import compare_with_log, read_flight_log_csv  # noqa: E402
from uavplan.frames import LocalFrame  # noqa: E402
from uavplan.model.vehicle import AutopilotParams, load_param_file  # noqa: E402

SITL = ROOT / "tests" / "fixtures" / "sitl"
FRAME = LocalFrame(36.0, 120.9, 0.0)
MODELS = {
    "now": {},
    "2026-12-15 (before)": {"PERF_ARSPD_BIAS_PA": 0.0, "PERF_ROLL_RATE_TCONST": 0.0, "PERF_SLIP_TCONST": 0.0},
    "true sensor": {"PERF_ARSPD_EAS2TAS": 0.0, "PERF_ARSPD_RATIO": 2.0, "PERF_ARSPD_BIAS_PA": 0.0},
}


def main() -> None:
    base = load_param_file(SITL / "arduplane_4.7_sitl_plane.parm")
    flights = sorted(d for d in SITL.iterdir() if (d / "flight_log.csv").is_file())
    print(f"{'flight':<11s} {'alt [m]':>9s} {'model':<22s} {'worst [s]':>9s} {'drift [s/100s]':>14s} "
          f"{'track [m]':>9s} {'alt err [m]':>11s} {'takeoff [s]':>11s} {'wps':>4s}")
    worst = {m: [] for m in MODELS}
    for d in flights:
        rows = read_flight_log_csv(d / "flight_log.csv")
        mission = read_mission_file(d / "mission.plan")
        alts = [float(r["rel_alt"]) for r in rows if r["mission_seq"] and int(r["mission_seq"]) > 2]
        band = f"{np.percentile(alts, 5):.0f}-{np.percentile(alts, 95):.0f}"
        for label, over in MODELS.items():
            cmp, _ = compare_with_log(mission, rows, FRAME, AutopilotParams(**{**base, **over}))
            worst[label].append(cmp.worst_arrival_s)
            print(f"{d.name:<11s} {band:>9s} {label:<22s} {cmp.worst_arrival_s:9.2f} {cmp.drift_s_per_100_s:14.3f} "
                  f"{cmp.track_mean_m:9.1f} {cmp.alt_mean_m:11.1f} {cmp.takeoff_error_s:11.2f} "
                  f"{len(cmp.arrival_error_s):4d}")
    now = max(worst["now"])
    print("worst arrival over all flights: " + ", ".join(f"{m} {max(v):.2f} s" for m, v in worst.items())
          + f"; before / now = {max(worst['2026-12-15 (before)']) / now:.1f}x")


if __name__ == "__main__":
    main()
