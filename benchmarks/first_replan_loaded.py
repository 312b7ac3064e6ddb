"""Benchmark: how long the first re-plan in flight takes, on a quiet machine and on one loaded by other processes.

    python benchmarks/first_replan_loaded.py [--runs N] [--load K] [--speedup X]

examples/small_uav.toml planned once; its ship turns 60 deg left and slows to 60 % 100 s into the service (NMEA over
UDP, as benchmarks/live_replan.py sends it). Each run is a fresh ``uavplan fly --on-time --ais ... --replan``
process (a user's: nothing imported or cached in it beforehand but the envelope on disk) flying sim-vehicle in
lock-step, first on the quiet machine, then with K busy processes beside it (default: one per core). Per run, from
fly.json: the warm-up before the flight is followed (the envelope, one re-plan and its export made and thrown away),
the first re-plan's compute time (from the departure detected to the new mission ready to upload) and its time from
detection to verified on the vehicle (vehicle seconds), whether the flight reached every timed waypoint, and the
flight judged against the ship's true track from the last re-plan's first slot: its lowest rate against what that
re-plan promised (kept: within 0.05 bit/s/Hz, the interference within 0.5 dB of the limit).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)                  # benchmarks/sim.py is not the sim package
sys.path.append(str(ROOT))           # tests/live_ais.py: the ship generator and the UDP sender the tests use
sys.path.append(str(ROOT / "benchmarks"))    # live_replan.py's judgement on the true track (after the packages)

from live_replan import on_the_true_track  # noqa: E402

from sim.vehicle import SimVehicle  # noqa: E402
from tests.conftest import free_udp_port  # noqa: E402
from tests.live_ais import AisSender, turning_ship  # noqa: E402
from uavplan.model.scenario import load_scenario  # noqa: E402
from uavplan.model.vehicle import params_for  # noqa: E402
from uavplan.voyage.tracks import datetime_text  # noqa: E402

EXAMPLE = ROOT / "examples" / "small_uav.toml"
TURN_AT_S = 100.0


def _fly(plan: Path, sc, out: Path, speedup: float) -> dict:
    start = int(time.time()) + 400
    lines, rows = turning_ship(sc, start_unix_s=start, turn_at_s=TURN_AT_S, turn_deg=60.0, slow_to=0.6,
                               mmsi=367000001)
    port, ais_port = free_udp_port(), free_udp_port()
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params_for(sc), home=home, speedup=speedup, lockstep=True,
                         lockstep_patience_s=300.0)   # the clock waits for a ground station busy re-planning
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    sender = AisSender(ais_port, lines, lambda: vehicle.utc_boot_s + vehicle.sim_t_s)
    try:
        done = subprocess.run([sys.executable, "-m", "uavplan", "fly", str(plan / "mission.plan"), "--scenario",
                               str(plan / "result.json"), "--connect", f"udpin:127.0.0.1:{port}", "--arm",
                               "--on-time", "--out", str(out), "--start-utc", datetime_text(start), "--ais",
                               f"udp://127.0.0.1:{ais_port}", "--mmsi", "367000001", "--replan"],
                              capture_output=True, text=True)
    finally:
        sender.stop()
        vehicle.stop()
        thread.join(5.0)
    if done.returncode != 0:
        raise SystemExit(done.stderr[-2000:])
    doc = json.loads((out / "fly.json").read_text(encoding="utf-8"))
    first = next((r for r in doc["replans"] if "replan_s" in r), None)
    judged = on_the_true_track(plan, sc, out, doc, rows, start)     # from the last re-plan's first slot
    kept = (judged["min_rate_promised_span"] >= judged["promised"] - 0.05
            and judged["max_interference"] <= sc.channel.interference_limit_dbm + 0.5)
    return {"warm_up_s": doc["ais"].get("warm_up_s"), "first_s": None if first is None else first["replan_s"],
            "rate": judged["min_rate_promised_span"], "promised": judged["promised"], "kept": kept,
            "on_vehicle_s": (None if first is None or first.get("on_vehicle_t_s") is None
                             else first["on_vehicle_t_s"] - first["detected_t_s"]),
            "uploaded": bool(first and first.get("uploaded")), "reached": f"{doc['reached']}/{doc['timed_waypoints']}"}


def _busy(k: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(k)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2, help="busy processes beside the loaded runs")
    ap.add_argument("--speedup", type=float, default=20.0)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="uavplan-first-replan-"))
    subprocess.run([sys.executable, "-m", "uavplan", "plan", str(EXAMPLE), "--out", str(tmp / "plan"), "--no-check",
                    "--plots", "none"], check=True, capture_output=True)
    sc = load_scenario(EXAMPLE)
    print(f"{'machine':<24}{'run':>4}{'warm-up [s]':>12}{'first re-plan [s]':>18}{'on vehicle [s]':>15}"
          f"{'uploaded':>9}{'waypoints':>10}{'rate / promised':>17}{'kept':>6}")
    firsts: dict[str, list[float]] = {}
    for label, k in (("quiet", 0), (f"loaded ({args.load} busy)", args.load)):
        load = _busy(k)
        try:
            for n in range(args.runs):
                r = _fly(tmp / "plan", sc, tmp / f"{k}-{n}", args.speedup)
                if r["first_s"] is not None:
                    firsts.setdefault(label, []).append(r["first_s"])
                on = "" if r["on_vehicle_s"] is None else f"{r['on_vehicle_s']:.1f}"
                print(f"{label:<24}{n + 1:>4}{r['warm_up_s'] or float('nan'):>12.2f}"
                      f"{r['first_s'] or float('nan'):>18.3f}{on:>15}{'yes' if r['uploaded'] else 'NO':>9}"
                      f"{r['reached']:>10}{r['rate']:>9.2f} / {r['promised']:<5.2f}{'yes' if r['kept'] else 'NO':>6}",
                      flush=True)
        finally:
            for p in load:
                p.kill()
                p.wait()
    for label, v in firsts.items():
        print(f"{label}: first re-plan median {statistics.median(v):.3f} s, worst {max(v):.3f} s over {len(v)} runs")


if __name__ == "__main__":
    main()
