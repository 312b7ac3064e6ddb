"""Record uavplan missions flown by real ArduPlane SITL: the simulator's calibration flights.

    ARDUPILOT_DIR=/path/to/ardupilot python benchmarks/sitl_record.py --out DIR [--flights low,mid,high]

Needs a built ArduPlane SITL (``$ARDUPILOT_DIR/build/sitl/bin/arduplane``; see docs/results/sitl-fidelity.md,
"Real ArduPlane SITL in the test suite" — the binary and its source never enter this repository).
Each flight: the small-UAV example moved to another altitude band and speed range (``weave``: at its own 14 m/s
floor at 120-130 m, where the plan weaves behind the slow ship; ``straight_<speed>``: that plan's mission
straightened, see STRAIGHT_SPEEDS_M_S), planned by
``uavplan plan`` for the SITL plane's parameters, uploaded by ``uavplan upload`` (verified), then
flown by SITL in AUTO from the arming to the end of the mission (RTL) while an independent
pymavlink ground station — not uavplan's ``fly`` — records it:

* ``flight_log.csv``: one row per GLOBAL_POSITION_INT (5 Hz) with the latest VFR_HUD, ATTITUDE,
  NAV_CONTROLLER_OUTPUT, MISSION_CURRENT and HEARTBEAT (the columns of the founders' recordings;
  the first row is the arming);
* ``flight.tlog``: every message received, as MAVProxy records it;
* ``flight.bin``: SITL's own dataflash log (LOG_BITMASK reduced to what the check reads);
* ``mission.plan``, ``power_schedule.csv``, ``scenario.toml`` and ``recording.json`` (the ArduPilot
  commit, the SITL parameters set, the plan's altitude and speed band).

``benchmarks/sim_vs_sitl.py`` then compares the simulator with every recorded flight.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mission_io.link import mavutil  # noqa: E402  (pymavlink with the MAVLink 2 dialect)
from tests.sitl.conftest import Sitl  # noqa: E402  (the SITL process the SITL tests start)
from uavplan.app.cli import main  # noqa: E402
from uavplan.model.scenario import load_scenario, scenario_to_toml  # noqa: E402

EXAMPLE = ROOT / "examples" / "small_uav.toml"
COLUMNS = ["t_s", "lat", "lon", "rel_alt", "airspeed", "groundspeed", "throttle", "climb", "roll_deg", "pitch_deg",
           "wp_dist", "nav_roll", "mission_seq", "mode"]
STREAMS = {33: 5.0, 74: 5.0, 30: 5.0, 62: 5.0, 42: 5.0, 2: 1.0}
"""SET_MESSAGE_INTERVAL [Hz]: GLOBAL_POSITION_INT, VFR_HUD, ATTITUDE, NAV_CONTROLLER_OUTPUT, MISSION_CURRENT,
SYSTEM_TIME."""
BIN_KEEP = {"FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG", "MODE", "ARM", "EV", "CMD", "MISE", "POS", "GPS", "ATT",
            "ARSP", "CTUN"}
"""The dataflash messages kept in ``flight.bin`` (the EKF's, the IMU's and the simulator's are dropped: 27 MB
of a 500 s flight), every kept message byte for byte as ArduPilot wrote it; of the 25 Hz ones (BIN_THIN)
one in five."""
BIN_THIN = {"ATT": 5, "POS": 5, "CTUN": 5}

# name: (altitude band [m], speed range [m/s], ship start and end [m]) — the example's geometry, other bands
FLIGHTS = {
    "low_slow": ((100.0, 160.0), (12.0, 18.0), None),
    "mid": ((230.0, 400.0), (16.0, 24.0), None),
    "high_fast": ((700.0, 900.0), (20.0, 28.0), ((3000.0, 500.0, 5.0), (6000.0, 2000.0, 5.0))),
    "weave": ((120.0, 130.0), (14.0, 26.0), None),       # the example at its floor: the plan weaves behind the ship
}
FLOOR_FLIGHTS = {"weave_floor": None, **{f"seed_{k}": k for k in range(8)}}
"""Flights planned at the speed floor the planner keeps by default — the scenario's speed_min_m_s and the vehicle's
AIRSPEED_MIN with its margin, no comfort floor above the airframe's clean airspeed: ``weave_floor`` is the example
at its 14 m/s floor at 120-130 m (the plan weaves behind the ship in banked turns at 14-15 m/s), ``seed_<k>`` the
k-th of the seeded small-UAV scenes (:func:`uavplan.app.bench.small_uav_scenes`: slow ships, short slots, close
protected users) — the simulator's validation at the floor."""
STRAIGHT_SPEEDS_M_S = (13.0, 14.0, 15.0, 16.0, 18.0, 20.0, 22.0)
"""The calibration flights ``straight_<speed>``: the weave plan's mission with its timed waypoints moved onto a
line east at 125 m and every leg commanded at one airspeed (EAS), 300 s level and straight: where SITL's plane
porpoises, and how fast it flies for an airspeed command (the pitot's bias)."""


def _straighten(plan_dir: Path, sc, speed_m_s: float) -> None:
    """The plan's mission flown straight and level at ``speed_m_s`` (see STRAIGHT_SPEEDS_M_S), in place."""
    from dataclasses import replace

    from mission_io.qgc_plan import write_qgc_plan
    from mission_io.vehicle_io import read_mission_file

    mission = read_mission_file(plan_dir / "mission.plan")
    timed = [int(r.split(",")[1]) for r in (plan_dir / "power_schedule.csv").read_text().splitlines()[1:]]
    items, off = list(mission.items), mission.seq_offset
    first = timed[0] - off
    lead = first - 2                     # the lead-in waypoint, before the first leg's speed
    x0, y0, _ = sc.frame.geodetic_to_local(items[first].latitude_deg, items[first].longitude_deg, 0.0)
    leg_m = speed_m_s * 1.0134 * sc.time.slot_s          # about a slot at the command's true airspeed
    for i, it in enumerate(items):
        if it.command == 178 and i > lead:
            items[i] = replace(it, param2=speed_m_s)
        elif it.command == 16 and i >= lead:
            x = float(x0) - 900.0 if i == lead else float(x0) + leg_m * ((i - first) // 2)
            lat, lon, _ = sc.frame.local_to_geodetic(x, float(y0), 0.0)
            items[i] = replace(it, latitude_deg=float(lat), longitude_deg=float(lon), altitude_m=125.0)
    (plan_dir / "mission.plan").write_text(write_qgc_plan(replace(mission, items=tuple(items))))


def _floor_scenario(name: str):
    from uavplan.app.bench import small_uav_scenes

    base = load_scenario(EXAMPLE)
    k = FLOOR_FLIGHTS[name]
    sc = _scenario("weave") if k is None else small_uav_scenes(k + 1, base)[k][1]
    return sc.replace(**{"flight.params": {**sc.flight.params, "PERF_CLEAN_AIRSPEED": 0.0}})


def _scenario(name: str):
    if name in FLOOR_FLIGHTS:
        return _floor_scenario(name)
    (z_lo, z_hi), (v_lo, v_hi), ship = FLIGHTS["weave" if name.startswith("straight_") else name]
    changes = {"uav.altitude_min_m": z_lo, "uav.altitude_max_m": z_hi, "uav.speed_min_m_s": v_lo,
               "uav.speed_max_m_s": v_hi}
    if ship is not None:
        changes.update({"ship.start_m": list(ship[0]), "ship.end_m": list(ship[1])})
    return load_scenario(EXAMPLE).replace(**changes)


def _record(sitl: Sitl, mission_items: int, tlog: Path, csv_path: Path, max_sim_s: float) -> dict:
    conn = mavutil.mavlink_connection(sitl.url, source_system=250)
    log = open(tlog, "wb")               # pymavlink's setup_logfile is not written by its UDP links
    post = conn.post_message

    def record_and_post(msg):
        if msg.get_type() != "BAD_DATA":
            log.write(struct.pack(">Q", int(time.time() * 1e6)) + msg.get_msgbuf())
        post(msg)

    conn.post_message = record_and_post
    conn.wait_heartbeat(timeout=60)
    sysid, compid = conn.target_system, 1
    for msg_id, hz in STREAMS.items():
        conn.mav.command_long_send(sysid, compid, 511, 0, float(msg_id), 1e6 / hz, 0, 0, 0, 0, 0)
    conn.mav.command_long_send(sysid, compid, 176, 0, 1.0, 10.0, 0, 0, 0, 0, 0)     # AUTO
    last: dict = {}
    rows: list[dict] = []
    armed_t = None
    give_up = time.monotonic() + 600.0
    next_arm = 0.0
    statustext = []
    rtl_since = None
    while time.monotonic() < give_up:
        if armed_t is None and time.monotonic() >= next_arm:
            conn.mav.command_long_send(sysid, compid, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)
            next_arm = time.monotonic() + 2.0
        if time.monotonic() - getattr(conn, "_hb_sent", 0.0) > 1.0:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            conn._hb_sent = time.monotonic()
        msg = conn.recv_match(blocking=True, timeout=0.5)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.autopilot != 3:
            continue                       # a ground station's or a peripheral's heartbeat
        last[kind] = msg
        if kind == "STATUSTEXT":
            statustext.append(msg.text)
        if kind == "HEARTBEAT" and msg.get_srcSystem() == sysid and msg.autopilot == 3:     # ArduPilot's own
            armed = bool(msg.base_mode & 128)
            if armed and armed_t is None:
                armed_t = last["GLOBAL_POSITION_INT"].time_boot_ms / 1000.0 if "GLOBAL_POSITION_INT" in last else 0.0
        if kind != "GLOBAL_POSITION_INT" or armed_t is None:
            continue
        t = msg.time_boot_ms / 1000.0
        hud, att, nav, cur, hb = (last.get(k) for k in ("VFR_HUD", "ATTITUDE", "NAV_CONTROLLER_OUTPUT",
                                                         "MISSION_CURRENT", "HEARTBEAT"))
        rows.append({"t_s": t, "lat": msg.lat / 1e7, "lon": msg.lon / 1e7, "rel_alt": msg.relative_alt / 1000.0,
                     "airspeed": hud.airspeed if hud else "", "groundspeed": hud.groundspeed if hud else "",
                     "throttle": hud.throttle if hud else "", "climb": hud.climb if hud else "",
                     "roll_deg": _deg(att.roll) if att else "", "pitch_deg": _deg(att.pitch) if att else "",
                     "wp_dist": nav.wp_dist if nav else "", "nav_roll": nav.nav_roll if nav else "",
                     "mission_seq": cur.seq if cur else "", "mode": mavutil.mode_string_v10(hb) if hb else ""})
        done = cur is not None and cur.seq >= mission_items - 1
        rtl_since = rtl_since if not done else (rtl_since or t)
        if (rtl_since is not None and t - rtl_since > 20.0) or t - armed_t > max_sim_s:
            break
    log.close()
    conn.close()
    if armed_t is None:
        raise SystemExit("SITL did not arm within 10 minutes; see its sitl.out")
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return {"rows": len(rows), "armed_t_s": armed_t, "statustext": statustext}


def small_bin(src: Path, dst: Path, keep=BIN_KEEP, thin=BIN_THIN) -> None:
    """Copy of a dataflash log with only the ``keep`` message types, one in ``thin[type]`` of those
    (FMT records define each type's length)."""
    data = src.read_bytes()
    lengths, names, out, i = {128: 89}, {128: "FMT"}, bytearray(), 0
    seen: dict[str, int] = {}
    while i + 3 <= len(data):
        if data[i] != 0xA3 or data[i + 1] != 0x95:
            i += 1                      # resynchronise on the next header
            continue
        kind = data[i + 2]
        n = lengths.get(kind)
        if n is None or i + n > len(data):
            break
        if kind == 128:
            lengths[data[i + 3]] = data[i + 4]
            names[data[i + 3]] = data[i + 5:i + 9].rstrip(b"\0").decode("ascii", "replace")
        name = names.get(kind)
        if name in keep:
            seen[name] = seen.get(name, -1) + 1
            if seen[name] % thin.get(name, 1) == 0:
                out += data[i:i + n]
        i += n
    dst.write_bytes(bytes(out))


def _deg(rad: float) -> float:
    return rad * 57.29577951308232


def record(name: str, out: Path, ardupilot: Path, speedup: int, raw_bin: bool = False) -> None:
    dest = out / name
    if dest.exists():
        raise SystemExit(f"{dest} exists: remove it to record {name} again")
    with tempfile.TemporaryDirectory(prefix=f"sitl-{name}-") as tmp:
        tmp = Path(tmp)
        sc = _scenario(name)
        scen = tmp / "scenario.toml"
        scen.write_text(scenario_to_toml(sc))
        if main(["plan", str(scen), "--out", str(tmp / "plan")]) != 0:
            raise SystemExit(f"{name}: the plan failed")
        if name.startswith("straight_"):
            _straighten(tmp / "plan", sc, float(name.split("_", 1)[1]))
        home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
        sitl = Sitl(tmp / "sitl", home, None, speedup)
        try:
            if main(["upload", str(tmp / "plan" / "mission.plan"), "--connect", sitl.url, "--wait", "60"]) != 0:
                raise SystemExit(f"{name}: the upload failed")
            items = len(json.loads((tmp / "plan" / "mission.plan").read_text())["mission"]["items"]) + 1
            stage = tmp / "out"
            stage.mkdir()
            info = _record(sitl, items, stage / "flight.tlog", stage / "flight_log.csv", 1800.0)
        finally:
            sitl.stop()
        bins = sorted((tmp / "sitl" / "logs").glob("*.BIN"), key=lambda p: p.stat().st_size)
        if bins:
            small_bin(bins[-1], stage / "flight.bin")
            if raw_bin:
                for b in bins:
                    shutil.copy(b, stage / f"raw_{b.name}")
        for f in ("mission.plan", "power_schedule.csv"):
            shutil.copy(tmp / "plan" / f, stage / f)
        shutil.copy(scen, stage / "scenario.toml")
        commit = subprocess.run(["git", "-C", str(ardupilot), "rev-parse", "HEAD"], capture_output=True,
                                text=True).stdout.strip()
        z_lo, z_hi = sc.uav.altitude_min_m, sc.uav.altitude_max_m
        v_lo, v_hi = sc.uav.speed_min_m_s, sc.uav.speed_max_m_s
        doc = {"flight": name, "ardupilot_commit": commit, "speedup": speedup, "model": "plane",
               "defaults": "Tools/autotest/models/plane.parm", "params_set": {},
               "home": home, "altitude_band_m": [z_lo, z_hi], "speed_range_m_s": [v_lo, v_hi],
               "recorded_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **info}
        (stage / "recording.json").write_text(json.dumps(doc, indent=1) + "\n")
        shutil.copytree(stage, dest)
    print(f"{name}: {info['rows']} rows -> {dest}")


def cli() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="directory to write one folder per flight into")
    known = list(FLIGHTS) + list(FLOOR_FLIGHTS) + [f"straight_{v:g}" for v in STRAIGHT_SPEEDS_M_S]
    ap.add_argument("--flights", default=",".join(FLIGHTS), help=f"comma-separated, of {', '.join(known)}")
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--raw-bin", action="store_true", help="also keep SITL's whole dataflash logs (tens of MB)")
    args = ap.parse_args()
    ardupilot = os.environ.get("ARDUPILOT_DIR")
    if not ardupilot or not (Path(ardupilot) / "build" / "sitl" / "bin" / "arduplane").is_file():
        raise SystemExit("set ARDUPILOT_DIR to an ArduPilot tree with build/sitl/bin/arduplane")
    for name in args.flights.split(","):
        if name not in known:
            raise SystemExit(f"--flights: unknown flight {name!r}; known: {', '.join(known)}")
        record(name, args.out, Path(ardupilot), args.speedup, args.raw_bin)


if __name__ == "__main__":
    cli()
