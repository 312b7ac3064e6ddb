"""Benchmark: a voyage planned from the ship's AIS history alone and from its RTZ route, flown on a MAVLink vehicle.

    python benchmarks/route_vs_ais_flown.py

Per voyage of the first three of ``benchmarks/route_vs_ais.py``'s grid (``tests/route_scene.py``: a ship that turns
to port and slows at a waypoint of its route, some seconds behind its schedule; the true track integrated in a plane,
not by uavplan's route code), the plan made at the service's start from the AIS history (dead reckoning) and the plan
made from the RTZ route plus the same history are each flown on ``uavplan sim-vehicle`` — a MAVLink peer over UDP, in
lock-step with the ground station (``--lockstep``: its clock never runs ahead of fly's TIMESYNC answers, so the flight
is the same on a loaded machine; ``--speedup`` is only the fastest it runs) — by ``uavplan fly --arm --on-time``
(the mission uploaded and verified by read-back, AUTO, armed, the timed waypoints kept on time; the plan's clock
starts at the arming, as ``tests/sim/test_vehicle.py`` flies a single plan).  The RECORDED flight (fly.csv, on the
plan's clock) is then judged against the ship's *true* track (``uavplan check --scenario truth.toml --flown
fly.csv``): the guarantee each plan promised, the lowest rate along the flown path to the true ship, PASS/FAIL; the
gain is route + AIS's flown rate less AIS alone's.  The reasons of each FAIL follow the table, then the wall time.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if sys.path and Path(sys.path[0]).resolve() == Path(__file__).resolve().parent:
    sys.path.pop(0)
sys.path.append(str(ROOT))

from benchmarks.route_vs_ais import GRID, planned, run_quiet  # noqa: E402
from tests.route_scene import Voyage  # noqa: E402

VOYAGES = GRID[:3]
SPEEDUP = 200.0
PATIENCE_S = 300.0      # --lockstep-patience: as tests/conftest.py's LOCKSTEP_PATIENCE_S (fly may compute a while)
LIVENESS_WALL_S = 600.0  # a flight that takes longer than this (wall) has stopped: give up on it


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly_on_sim_vehicle(plan: Path, out: Path) -> tuple[int, str]:
    """``uavplan fly --arm --on-time`` of ``plan`` on one ``uavplan sim-vehicle --lockstep`` (the vehicle and home of
    the plan's result.json): fly first, listening, then the vehicle (as tests/sim/test_fleet_handover.py does); both
    run in the case's folder, not beside benchmarks/sim.py (``python -m`` puts the working directory on sys.path).
    fly's exit code and the tail of its output."""
    port = _free_udp_port()
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(plan / "mission.plan"), "--scenario",
                            str(plan / "result.json"), "--connect", f"udpin:127.0.0.1:{port}", "--arm", "--on-time",
                            "--wait", "120", "--max-time", str(LIVENESS_WALL_S), "--out", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=plan.parent)
    time.sleep(2.0)
    vehicle = subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--connect", f"udpout:127.0.0.1:{port}",
                                "--scenario", str(plan / "result.json"), "--speedup", str(SPEEDUP), "--lockstep",
                                "--lockstep-patience", str(PATIENCE_S), "--quiet",
                                "--duration", str(2 * LIVENESS_WALL_S)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=plan.parent)
    try:
        text, _ = fly.communicate(timeout=2 * LIVENESS_WALL_S)
    except subprocess.TimeoutExpired:
        fly.kill()
        text, _ = fly.communicate()
    finally:
        vehicle.terminate()
        try:
            vehicle.wait(timeout=30)
        except subprocess.TimeoutExpired:
            vehicle.kill()
            vehicle.wait()
    return fly.returncode, text[-2000:]


def case(tmp: Path, v: Voyage) -> dict:
    paths, plans = planned(tmp, v)
    out = {}
    for key, got in plans.items():
        if isinstance(got, int):
            out[key] = {"rc": got, "what": "plan"}
            continue
        plan, guaranteed = got
        rc, text = fly_on_sim_vehicle(plan, tmp / f"fly_{key}")
        if rc != 0 or not (tmp / f"fly_{key}" / "fly.csv").is_file():
            out[key] = {"rc": rc, "what": "fly", "text": text}
            continue
        flown = json.loads((tmp / f"fly_{key}" / "fly.json").read_text())
        rc = run_quiet(["check", str(plan / "mission.plan"), "--scenario", str(paths["truth"]), "--flown",
                   str(tmp / f"fly_{key}" / "fly.csv"), "--out", str(tmp / f"check_{key}")])
        doc = json.loads((tmp / f"check_{key}" / "check.json").read_text())
        out[key] = {"rc": rc, "guaranteed": guaranteed, "flown": doc["min_rate_flown_bps_hz"],
                    "verdict": doc["verdict"], "reasons": doc.get("reasons", []),
                    "late_from_4th_s": flown.get("max_abs_error_from_4th_s"),
                    "reached": f"{flown.get('reached')}/{flown.get('timed_waypoints')}"}
    return out


def main() -> None:
    t0 = time.monotonic()
    print(f"{'voyage (turn, radius, v1->v2, late, turn at)':<46s} {'AIS alone: promised / flown on truth':>37s} "
          f"{'route + AIS: promised / flown on truth':>39s} {'gain':>7s}", flush=True)
    notes = []
    for v in VOYAGES:
        with tempfile.TemporaryDirectory() as d:
            r = case(Path(d), v)
        name = (f"{v.turn_deg:g} deg, {v.radius_nm:g} NM, {v.speed1_m_s:g}->{v.speed2_m_s:g} m/s, "
                f"{v.late_s:+g} s, {v.turn_after_start_s:g} s")
        cells = []
        for key, label in (("ais", "AIS alone"), ("route", "route + AIS")):
            c = r[key]
            if "flown" not in c:
                cells.append(f"{c['what']} exit {c['rc']}")
                notes.append(f"{name} / {label}: {c['what']} exit {c['rc']}" + (
                    f"\n    {c['text'].strip().splitlines()[-1] if c.get('text', '').strip() else ''}"))
                continue
            cells.append(f"{c['guaranteed']:6.3f} / {c['flown']:6.3f} {c['verdict']}")
            if c["verdict"] != "PASS":
                notes.append(f"{name} / {label}: {c['verdict']} (fly: {c['reached']} timed waypoints, worst from "
                             f"the 4th {c['late_from_4th_s']} s): " + "; ".join(c["reasons"]))
        both = "flown" in r["route"] and "flown" in r["ais"]
        gain = r["route"]["flown"] - r["ais"]["flown"] if both else float("nan")
        print(f"{name:<46s} {cells[0]:>37s} {cells[1]:>39s} {gain:+7.3f}", flush=True)
    for note in notes:
        print(note)
    print(f"wall time {time.monotonic() - t0:.0f} s (sim-vehicle --lockstep --speedup {SPEEDUP:g})")


if __name__ == "__main__":
    main()
