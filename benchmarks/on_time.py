"""``uavplan fly --on-time`` against the open-loop mission, side by side, over real UDP.

Each case flies the same plan (examples/small_uav.toml, planned afresh) on ``uavplan
sim-vehicle``'s simulator at x40 with a late launch and/or a constant wind, once as uploaded
(open loop) and once with the required-time-of-arrival monitor.  Printed per case: the worst
arrival error over the timed waypoints, the worst from the 4th on, the mean absolute error, the
number of airspeed commands, and the minimum rate to the ship along the flown path (telemetry)
against the plan's on the same instants.

    python benchmarks/on_time.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.vehicle import SimVehicle  # noqa: E402
from tests.conftest import free_udp_port  # noqa: E402
from uavplan.app.cli import main  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402


def fly(example: Path, plan: Path, out: Path, late_s: float, wind, on_time: bool) -> dict:
    sc = load_scenario(example)
    frame = sc.frame
    home = tuple(float(v) for v in frame.local_to_geodetic(*sc.launch_site_m))
    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params_for(sc), home=home, speedup=40.0, wind_en_m_s=wind)
    th = threading.Thread(target=vehicle.run, daemon=True)
    th.start()
    argv = ["fly", str(plan / "mission.plan"), "--scenario", str(example), "--connect", f"udpin:127.0.0.1:{port}",
            "--arm", "--out", str(out), "--max-time", "120"]
    if late_s:
        argv += ["--arm-late-s", str(late_s)]
    if on_time:
        argv.append("--on-time")
    try:
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            rc = main(argv)
    finally:
        vehicle.stop()
        th.join(5.0)
    if rc != 0:
        raise SystemExit(f"fly failed ({rc})")
    doc = json.loads((out / "fly.json").read_text())
    import csv

    with open(out / "fly.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["rate_bps_hz"]]
    doc["min_rate_flown"] = min(float(r["rate_bps_hz"]) for r in rows) if rows else float("nan")
    doc["min_rate_planned"] = min(float(r["rate_planned_bps_hz"]) for r in rows) if rows else float("nan")
    return doc


def main_(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two cases only")
    args = ap.parse_args(argv)
    example = ROOT / "examples" / "small_uav.toml"
    cases = [(0.0, (0.0, 0.0)), (20.0, (0.0, 0.0)), (40.0, (0.0, 0.0)), (0.0, (-2.0, 0.0)), (20.0, (-2.0, 0.0)),
             (0.0, (0.0, 3.0))]
    if args.quick:
        cases = cases[1:2] + cases[3:4]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plan = tmp / "plan"
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["plan", str(example), "--out", str(plan), "--no-check"]) == 0
        print(f"{'case':<28} {'worst [s]':>19} {'from 4th [s]':>19} {'mean |err| [s]':>19} {'commands':>9} "
              f"{'min rate flown/planned':>30}")
        print(f"{'':<28} {'open':>9} {'on-time':>9} {'open':>9} {'on-time':>9} {'open':>9} {'on-time':>9} {'':>9} "
              f"{'open':>14} {'on-time':>15}")
        for k, (late, wind) in enumerate(cases):
            res = {}
            for on in (False, True):
                res[on] = fly(example, plan, tmp / f"c{k}{int(on)}", late, wind, on)
            name = f"late {late:g} s, wind {wind[0]:g},{wind[1]:g} m/s"

            def mean_abs(d):
                e = [abs(w["error_s"]) for w in d["waypoints"]]
                return sum(e) / len(e) if e else float("nan")

            o, c = res[False], res[True]
            print(f"{name:<28} {o['max_abs_error_s']:9.1f} {c['max_abs_error_s']:9.1f} "
                  f"{o['max_abs_error_from_4th_s']:9.1f} {c['max_abs_error_from_4th_s']:9.1f} "
                  f"{mean_abs(o):9.2f} {mean_abs(c):9.2f} {len(c['speed_commands']):9d} "
                  f"{o['min_rate_flown']:6.2f}/{o['min_rate_planned']:6.2f} {c['min_rate_flown']:6.2f}/"
                  f"{c['min_rate_planned']:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main_())
