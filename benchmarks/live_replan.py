"""Benchmark: the same voyage flown without and with re-planning in flight, side by side in one run.

    python benchmarks/live_replan.py [--speedup X]

examples/small_uav.toml planned once for its forecast ship; then, per case, the ship really sails differently from
100 s into the service — it turns (left or right, 30 to 90 deg, at 3 deg/s) and slows (to 60 %), or keeps to the
forecast (the control: nothing to re-plan) — heard as NMEA over UDP (pyais, tag-block times, sent on the vehicle's
clock).  Each case is flown on sim-vehicle (lock-step, up to ``--speedup``) by ``uavplan fly --on-time --ais`` once
without and once with ``--replan``, and judged against the ship's *true* track (the generator's): the lowest rate
along the flown path from the turn to the end of the service, and the highest interference at the protected user
— with the guarantee each flight promised for that stretch (the plan's; the last re-plan's, from its first slot).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)                  # benchmarks/sim.py is not the sim package
sys.path.append(str(ROOT))           # tests/live_ais.py: the ship generator and the UDP sender the tests use

from mission_io.schedule import read_schedule  # noqa: E402
from sim.comms import comms_at  # noqa: E402
from sim.vehicle import SimVehicle  # noqa: E402
from tests.conftest import free_udp_port  # noqa: E402
from tests.live_ais import AisSender, turning_ship  # noqa: E402
from uavplan.app.cli import main as uavplan  # noqa: E402
from uavplan.model.channel import link_model  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402
from uavplan.voyage.tracks import datetime_text  # noqa: E402

EXAMPLE = ROOT / "examples" / "small_uav.toml"
TURN_AT_S = 100.0
CASES = [("keeps to the forecast", 0.0, 1.0), ("turns 30 deg left, slows", 30.0, 0.6),
         ("turns 60 deg left, slows", 60.0, 0.6), ("turns 60 deg right, slows", -60.0, 0.6),
         ("turns 90 deg left, slows", 90.0, 0.6)]


def _fly(plan: Path, sc, out: Path, turn_deg: float, slow_to: float, replan: bool, speedup: float):
    start = int(time.time()) + 400
    lines, rows = turning_ship(sc, start_unix_s=start, turn_at_s=TURN_AT_S, turn_deg=turn_deg or 1e-9,
                               slow_to=slow_to, mmsi=367000001)
    port = free_udp_port()
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params_for(sc), home=home, speedup=speedup, lockstep=True,
                         lockstep_patience_s=300.0)   # fly computing a re-plan must not let the clock run free
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    ais_port = free_udp_port()
    sender = AisSender(ais_port, lines, lambda: vehicle.utc_boot_s + vehicle.sim_t_s)
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            rc = uavplan(["fly", str(plan / "mission.plan"), "--scenario", str(plan / "result.json"), "--connect",
                          f"udpin:127.0.0.1:{port}", "--arm", "--on-time", "--out", str(out), "--start-utc",
                          datetime_text(start), "--ais", f"udp://127.0.0.1:{ais_port}", "--mmsi", "367000001",
                          *(["--replan"] if replan else [])])
    finally:
        sender.stop()
        vehicle.stop()
        thread.join(5.0)
    assert rc == 0, rc
    doc = json.loads((out / "fly.json").read_text())
    judged = on_the_true_track(plan, sc, out, doc, rows, start)
    delays = [r["on_vehicle_t_s"] - r["detected_t_s"] for r in doc["replans"] if r.get("uploaded")]
    return {**judged, "advised": len(doc["replans"]), "worst_delay_s": max(delays) if delays else None,
            "compute_s": max((r["replan_s"] for r in doc["replans"] if "replan_s" in r), default=None),
            "reached": f"{doc['reached']}/{doc['timed_waypoints']}"}


def on_the_true_track(plan: Path, sc, out: Path, doc: dict, rows, start: int) -> dict:
    """A flight of ``plan`` (fly's ``out``, its fly.json ``doc``) judged against the ship's true track ``rows`` (the
    generator's, from UTC ``start``): the lowest rate from the turn on (``min_rate``) and from the last uploaded
    re-plan's first slot on (``min_rate_promised_span``), the highest interference, what was promised there (the last
    re-plan's guarantee, else the plan's) and how many re-plans were uploaded."""
    truth = sc.replace(**{"time.start_utc": datetime_text(start), "ship.track": rows, "ship.antenna_height_m": 5.0,
                          "ship.extrapolate_max_s": 3600.0})
    sched_path = out / "replanned_power_schedule.csv"
    sched = read_schedule(sched_path if sched_path.exists() else plan / "power_schedule.csv")
    t, pos = [], []
    with open(out / "fly.csv", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if r["t_s"] and TURN_AT_S <= float(r["t_s"]) < sc.time.slots * sc.time.slot_s:
                t.append(float(r["t_s"]))
                pos.append([float(r["east_m"]), float(r["north_m"]), float(r["up_m"])])
    c = comms_at(link_model(truth), np.array(t), np.array(pos), np.array([r.t_s for r in sched]),
                 np.array([r.power_w for r in sched]))
    done = [r for r in doc["replans"] if r.get("uploaded")]
    promised = (done[-1]["guarantee_bps_hz"] if done
                else json.loads((plan / "result.json").read_text())["min_rate_bps_hz"])
    after = np.array(t) >= (done[-1]["from_slot"] * sc.time.slot_s if done else TURN_AT_S)
    return {"min_rate": float(c.rate_bps_hz.min()), "min_rate_promised_span": float(c.rate_bps_hz[after].min()),
            "max_interference": float(c.interference_dbm.max()), "promised": float(promised), "replans": len(done)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=100.0)
    args = ap.parse_args()
    os.environ.setdefault("UAVPLAN_WORKERS", "1")
    tmp = Path(tempfile.mkdtemp(prefix="uavplan-live-"))
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert uavplan(["plan", str(EXAMPLE), "--out", str(tmp / "plan"), "--no-check"]) == 0
    sc = load_scenario(EXAMPLE)
    limit = sc.channel.interference_limit_dbm
    plan_g = json.loads((tmp / "plan" / "result.json").read_text())["min_rate_bps_hz"]
    print(f"examples/small_uav.toml, plan guarantee {plan_g:.3f} bit/s/Hz, interference limit {limit:g} dBm; "
          f"the ship leaves its forecast at t = {TURN_AT_S:g} s; rates against its true track, from then on")
    head = (f"{'case':<28}{'':<9}{'min rate':>9}{'promised':>9}{'kept':>6}{'max I [dBm]':>12}{'re-plans':>9}"
            f"{'on vehicle [s]':>15}{'waypoints':>10}")
    print(head)
    for n, (name, turn, slow) in enumerate(CASES):
        for replan in (False, True):
            t0 = time.perf_counter()
            r = _fly(tmp / "plan", sc, tmp / f"case{n}-{'replan' if replan else 'advice'}", turn, slow, replan,
                     args.speedup)
            rate = r["min_rate_promised_span"] if replan else r["min_rate"]
            kept = "yes" if rate >= r["promised"] - 0.05 and r["max_interference"] <= limit + 0.1 else "NO"
            delay = "" if r["worst_delay_s"] is None else f"{r['worst_delay_s']:.1f}"
            print(f"{name if not replan else '':<28}{'--replan' if replan else 'advice':<9}{rate:>9.3f}"
                  f"{r['promised']:>9.3f}{kept:>6}{r['max_interference']:>12.2f}"
                  f"{(r['replans'] if replan else r['advised']):>9}{delay:>15}{r['reached']:>10}"
                  f"   ({time.perf_counter() - t0:.0f} s wall)")
    print("\nmin rate: without --replan over the whole stretch from the turn (the plan promised its guarantee there); "
          "with it from the last re-plan's first slot (what it promised).  re-plans: advised (without) or uploaded "
          "and verified (with); on vehicle: the worst time from a departure detected to its mission verified on the "
          "vehicle, in vehicle seconds (slots are 10 s).")


if __name__ == "__main__":
    main()
