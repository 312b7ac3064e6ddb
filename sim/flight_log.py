"""Flight logs as the check's flown track: ``uavplan fly``'s own ``fly.csv``, and the logs a user already has —
telemetry logs and ArduPilot dataflash logs.

* ``.tlog`` — what QGroundControl and MAVProxy record: every MAVLink message with a timestamp.
  Read with pymavlink; the clock is the vehicle's (``time_boot_ms``), UTC through its SYSTEM_TIME:
  GLOBAL_POSITION_INT (position, velocity), VFR_HUD (the airspeed, EAS), ATTITUDE (roll, yaw),
  MISSION_CURRENT (the NAV command in progress), HEARTBEAT and the STATUSTEXT "Throttle armed"
  (armed: the text the moment it arms, the 1 Hz HEARTBEAT up to a second later), BATTERY_STATUS (the charge
  consumed, ``current_consumed``).
* ``.bin`` — the autopilot's own dataflash log, read with pymavlink's DFReader: POS (position AMSL),
  GPS (ground speed, course, vertical speed; its week/ms give UTC), ATT (roll, yaw), ARSP or CTUN
  (the airspeed), MISE (every mission command as it starts: the NAV ones give the command in
  progress; CMD in logs of ArduPilot before 4.1), ARM / EV, else the MSG "Throttle armed" (armed), BAT (the
  charge consumed, ``CurrTot`` [mAh]).

The clock of the plan: the log's times are taken from ``launch_utc_s`` (the planned launch) or
``start_utc_s`` (the planned service start) when given, else from the arming in the log; the
check then judges the flight exactly as it judges ``uavplan fly``'s ``fly.csv``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from mission_io.link import mavutil  # pymavlink with the MAVLink 2 dialect, the environment untouched
from uavplan.arduplane.aircraft import load_factor
from uavplan.arduplane.flight import FlownTrack, WaypointEvent, mission_points_local
from uavplan.arduplane.mission import MAV_CMD, Mission, is_nav_command
from uavplan.arduplane.tecs import eas2tas
from uavplan.errors import InputError
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["LOG_SUFFIXES", "read_flight_log", "read_fly_log", "flown_track_from_rows"]

LOG_SUFFIXES = (".tlog", ".bin")
ARMED_TEXTS = ("Throttle armed", "Arming motors")
"""The arming, said in the log's MSG (ArduPlane, ArduCopter), where it holds no ARM or EV record."""
GPS_EPOCH_UNIX_S = 315964800.0
GPS_LEAP_S = 18.0       # GPS - UTC since 2017


def _mavlink_log(path: Path):
    try:
        return mavutil.mavlink_connection(str(path), robust_parsing=True)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises many kinds on a damaged file
        raise InputError(f"--flown {path}: cannot read it as a MAVLink log ({type(exc).__name__}: {exc})") from None


def _tlog_rows(path: Path, frame: LocalFrame) -> tuple[list[dict], float | None, float | None]:
    """(rows on the vehicle clock [s], UTC - vehicle clock [s] or None, the arming time or None)."""
    log = _mavlink_log(path)
    try:
        return _tlog_messages(log, frame)
    finally:
        log.close()


def _tlog_messages(log, frame: LocalFrame) -> tuple[list[dict], float | None, float | None]:
    rows: list[dict[str, Any]] = []
    utc_offset: float | None = None
    armed_t: float | None = None
    last: dict[str, Any] = {}
    types = ["GLOBAL_POSITION_INT", "VFR_HUD", "ATTITUDE", "MISSION_CURRENT", "HEARTBEAT", "SYSTEM_TIME", "STATUSTEXT",
             "BATTERY_STATUS"]
    t_now = None
    while True:
        msg = log.recv_match(type=types, blocking=False)
        if msg is None:
            break
        kind = msg.get_type()
        if kind == "SYSTEM_TIME" and msg.time_unix_usec > 0:
            utc_offset = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1000.0
        elif kind == "HEARTBEAT" and msg.autopilot != 8 and msg.type != 6:     # the vehicle, not a GCS
            armed = bool(msg.base_mode & 128)
            if armed and armed_t is None and t_now is not None:
                armed_t = t_now
            last["armed"] = armed
        elif kind == "STATUSTEXT" and armed_t is None and t_now is not None and \
                str(msg.text).startswith(ARMED_TEXTS):
            # said the moment it arms; the HEARTBEAT (1 Hz) shows it up to a second later
            armed_t, last["armed"] = t_now, True
        elif kind == "VFR_HUD":
            last["eas"] = float(msg.airspeed)
        elif kind == "BATTERY_STATUS" and msg.id == 0 and msg.current_consumed >= 0:
            last["mah"] = float(msg.current_consumed)
        elif kind == "ATTITUDE":
            last["roll"], last["yaw"] = math.degrees(msg.roll), math.degrees(msg.yaw) % 360.0
            t_now = msg.time_boot_ms / 1000.0
        elif kind == "MISSION_CURRENT":
            last["seq"] = int(msg.seq)
        elif kind == "GLOBAL_POSITION_INT":
            t_now = msg.time_boot_ms / 1000.0
            e, n, u = frame.geodetic_to_local(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)
            rows.append({"t": t_now, "east_m": float(e), "north_m": float(n), "up_m": float(u),
                         "eas_m_s": last.get("eas", 0.0), "seq": last.get("seq", -1),
                         "armed": last.get("armed", False), "roll_deg": last.get("roll", 0.0),
                         "heading_deg": last.get("yaw", (msg.hdg / 100.0) if msg.hdg != 65535 else 0.0),
                         "vz_up_m_s": -msg.vz / 100.0, "groundspeed_m_s": math.hypot(msg.vx, msg.vy) / 100.0,
                         "consumed_mah": last.get("mah")})
    return rows, utc_offset, armed_t


def _bin_rows(path: Path, frame: LocalFrame, mission: Mission) -> tuple[list[dict], float | None, float | None]:
    log = _mavlink_log(path)
    try:
        return _bin_messages(log, frame, mission)
    finally:
        log.close()


def _bin_messages(log, frame: LocalFrame, mission: Mission) -> tuple[list[dict], float | None, float | None]:
    rows: list[dict[str, Any]] = []
    utc_offset: float | None = None
    armed_t: float | None = None
    last: dict[str, Any] = {}
    nav_seqs = {seq for seq, it in enumerate(mission.wire_items()) if is_nav_command(it.command)}
    while True:
        msg = log.recv_match(type=["POS", "GPS", "ATT", "ARSP", "CTUN", "CMD", "MISE", "ARM", "EV", "MSG", "BAT"],
                             blocking=False)
        if msg is None:
            break
        kind = msg.get_type()
        t = msg.TimeUS / 1e6
        if kind == "GPS":
            if getattr(msg, "GWk", 0) and utc_offset is None:
                gps_s = GPS_EPOCH_UNIX_S + msg.GWk * 7 * 86400.0 + msg.GMS / 1000.0 - GPS_LEAP_S
                utc_offset = gps_s - t
            last["gs"], last["vz"] = float(msg.Spd), -float(getattr(msg, "VZ", 0.0))
        elif kind == "ATT":
            last["roll"], last["yaw"] = float(msg.Roll), float(msg.Yaw) % 360.0
        elif kind == "BAT" and getattr(msg, "Inst", getattr(msg, "Instance", 0)) == 0:
            last["mah"] = float(msg.CurrTot)
        elif kind == "ARSP" and getattr(msg, "I", 0) == 0:
            last["eas"] = float(msg.Airspeed)
        elif kind == "CTUN" and "eas" not in last and hasattr(msg, "As"):
            last["eas_ctun"] = float(msg.As)
        elif kind == "MISE" and int(msg.CNum) in nav_seqs:
            last["seq_mise"] = int(msg.CNum)
        elif kind == "CMD" and int(msg.CNum) in nav_seqs:
            last["seq_cmd"] = int(msg.CNum)
        elif kind == "MSG" and armed_t is None and str(msg.Message).startswith(ARMED_TEXTS):
            armed_t, last["armed"] = t, True
        elif kind == "ARM":
            if int(msg.ArmState) and armed_t is None:
                armed_t = t
            last["armed"] = bool(int(msg.ArmState))
        elif kind == "EV":
            if int(msg.Id) == 10 and armed_t is None:            # ARMED
                armed_t, last["armed"] = t, True
            elif int(msg.Id) == 11:                              # DISARMED
                last["armed"] = False
        elif kind == "POS":
            e, n, u = frame.geodetic_to_local(float(msg.Lat), float(msg.Lng), float(msg.Alt))
            rows.append({"t": t, "east_m": float(e), "north_m": float(n), "up_m": float(u),
                         "eas_m_s": last.get("eas", last.get("eas_ctun", 0.0)),
                         "seq_mise": last.get("seq_mise", -1), "seq_cmd": last.get("seq_cmd", -1),
                         "armed": last.get("armed", False), "roll_deg": last.get("roll", 0.0),
                         "heading_deg": last.get("yaw", 0.0), "vz_up_m_s": last.get("vz", 0.0),
                         "groundspeed_m_s": last.get("gs", 0.0), "consumed_mah": last.get("mah")})
    # MISE: a command as it starts (ArduPilot 4.1 on); CMD: every command as the log opens or a mission
    # arrives — before 4.1 also as it started
    key = "seq_mise" if any(r["seq_mise"] >= 0 for r in rows) else "seq_cmd"
    for r in rows:
        r["seq"] = r.pop(key)
        r.pop("seq_cmd" if key == "seq_mise" else "seq_mise")
    return rows, utc_offset, armed_t


def read_flight_log(path: Path, mission: Mission, frame: LocalFrame, params: AutopilotParams, air: Air | None, *,
                    launch_utc_s: float | None = None, start_utc_s: float | None = None) -> FlownTrack:
    """A ``.tlog`` or ``.bin`` as the check's flown track (see the module docstring)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise InputError(f"--flown {path}: expected fly.csv, a telemetry log (.tlog) or a dataflash log (.bin)")
    if not path.is_file():
        raise InputError(f"--flown {path}: file not found")
    rows, utc_offset, armed_t = (_tlog_rows(path, frame) if suffix == ".tlog" else _bin_rows(path, frame, mission))
    if (launch_utc_s is not None or start_utc_s is not None) and utc_offset is None:
        raise InputError(f"--flown {path}: the log has no UTC (SYSTEM_TIME / GPS time) to put it on the plan's clock; "
                         "drop --launch-utc/--start-utc to take the launch from the arming in the log")
    if start_utc_s is not None:
        assert utc_offset is not None   # refused above
        origin, clock = start_utc_s - utc_offset, "mission"
    elif launch_utc_s is not None:
        assert utc_offset is not None
        origin, clock = launch_utc_s - utc_offset, "launch"
    elif armed_t is not None:
        origin, clock = armed_t, "launch"
    else:
        raise InputError(f"--flown {path}: the log never arms; give --launch-utc or --start-utc")
    for r in rows:
        r["t_s"] = r["t"] - origin
        r["armed"] = "1" if r["armed"] else "0"
    track = flown_track_from_rows([r for r in rows if r["armed"] == "1"], mission, frame, params, air, str(path))
    track.clock = clock
    return track


def _closest_to_samples_m(xy: np.ndarray, target: np.ndarray) -> float:
    """Closest horizontal distance [m] of ``target`` to the path through the samples ``xy`` (N, 2): on the
    segments between consecutive samples, not only at them — a recording at 5 Hz and 25 m/s has 5 m
    between samples, and ArduPlane switches a waypoint the moment it is inside the acceptance radius."""
    if len(xy) == 1:
        return float(np.hypot(*(xy[0] - target)))
    a, b = xy[:-1], xy[1:]
    ab = b - a
    length_sq = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    u = np.clip(np.sum((target - a) * ab, axis=1) / length_sq, 0.0, 1.0)
    nearest = a + u[:, None] * ab
    return float(np.min(np.hypot(nearest[:, 0] - target[0], nearest[:, 1] - target[1])))


def read_fly_log(path: Path, mission: Mission, frame: LocalFrame, params: AutopilotParams, air: Air | None = None):
    """A ``fly.csv`` as the check's :class:`uavplan.arduplane.flight.FlownTrack`, times in *mission time* (the
    caller adds the plan's launch lead): the armed rows; TAS = EAS x EAS2TAS(alt); per
    NAV_WAYPOINT the closest approach, the cross-track on the leg into it (not after a takeoff,
    flown "direct to"), and the arrival as ``fly`` measures it (the last row flying to it
    projected along the leg)."""

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in ("t_s", "east_m", "north_m", "up_m", "eas_m_s", "seq", "armed")
                       if c not in (reader.fieldnames or [])]
            if missing:
                raise InputError(f"--flown {path}: not a fly.csv of 'uavplan fly' (missing {', '.join(missing)})")
            raw = [r for r in reader if r["armed"] == "1" and r["t_s"] not in ("", None)]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"--flown {path}: cannot read it ({exc})") from None
    return flown_track_from_rows(raw, mission, frame, params, air, str(path))


def flown_track_from_rows(raw: list[dict], mission: Mission, frame: LocalFrame, params: AutopilotParams,
                          air: Air | None, source: str) -> FlownTrack:
    """Recorded rows (``t_s``, ``east_m``, ``north_m``, ``up_m``, ``eas_m_s``, ``seq`` — the NAV command in
    progress — ``roll_deg``, ``heading_deg``, ``vz_up_m_s``, ``groundspeed_m_s``, and where logged
    ``consumed_mah``, the battery's; armed only) as a flown track: the waypoint events the check judges, the
    feasibility statistics and the battery's own record (charge since the first armed row)."""
    path = source

    def num(r, k, default=0.0):
        v = r.get(k)
        return float(v) if v not in ("", None) else default

    if len(raw) < 2:
        raise InputError(f"--flown {path}: fewer than 2 armed rows on the plan's clock; nothing to check")
    t = np.array([num(r, "t_s") for r in raw])
    pos = np.array([[num(r, "east_m"), num(r, "north_m"), num(r, "up_m")] for r in raw])
    eas = np.array([num(r, "eas_m_s") for r in raw])
    tas = np.array([e * eas2tas(params, frame.alt_amsl_m + z, air) for e, z in zip(eas, pos[:, 2])])
    bank = np.array([num(r, "roll_deg") for r in raw])
    heading = np.array([num(r, "heading_deg") for r in raw])
    climb = np.array([num(r, "vz_up_m_s") for r in raw])
    gs = np.array([num(r, "groundspeed_m_s") for r in raw])
    seq = np.array([int(num(r, "seq", -1)) for r in raw])
    consumed = np.array([num(r, "consumed_mah", math.nan) for r in raw])
    logged = np.isfinite(consumed)
    battery = (np.where(logged, consumed - consumed[logged][0], math.nan) if np.any(logged) else None)
    home, items = mission_points_local(mission, frame)
    nav = [(s, it, p) for s, it, p in items if is_nav_command(it.command)]
    events = []
    for k, (s, it, p) in enumerate(nav):
        if it.command != MAV_CMD["NAV_WAYPOINT"]:
            continue
        assert p is not None            # a NAV_WAYPOINT has its position
        w = WaypointEvent(seq=s, target_local_m=p)
        rows = np.flatnonzero(seq == s)
        if rows.size:
            after = rows[-1] + 1
            idx = np.append(rows, after) if after < len(t) else rows
            w.closest_m = _closest_to_samples_m(pos[idx, :2], np.asarray(p[:2], dtype=float))
            prev = nav[k - 1] if k > 0 else None
            if prev is not None and prev[2] is not None and prev[1].command != MAV_CMD["NAV_TAKEOFF"]:
                a = np.asarray(prev[2][:2])
                ab = np.asarray(p[:2]) - a
                length = float(np.linalg.norm(ab))
                if length > 1.0:
                    xt = np.abs((pos[rows, 0] - a[0]) * ab[1] - (pos[rows, 1] - a[1]) * ab[0]) / length
                    w.xtrack_max_m = float(np.max(xt))
                    w.xtrack_sq_sum = float(np.sum(xt * xt))
                    w.samples = int(xt.size)
                u = ab / max(length, 1e-6)
            else:
                u = np.asarray(p[:2]) - pos[rows[-1], :2]
                u = u / max(float(np.linalg.norm(u)), 1e-6)
            if rows[-1] + 1 < len(t):                         # the vehicle went on to the next item
                j = rows[-1]
                w.reached_t_s = float(t[j])
                w.reach_distance_m = max(float(np.dot(np.asarray(p[:2]) - pos[j, :2], u)), 0.0)
                w.reach_groundspeed_m_s = float(gs[j])
                w.how = "log"
        events.append(w)
    dt = np.diff(t)
    ok = dt > 0
    dvdt = np.abs(np.diff(tas)[ok] / dt[ok]) if np.any(ok) else np.zeros(1)
    dpsi = (np.diff(heading) + 180.0) % 360.0 - 180.0
    turn = np.abs(np.radians(dpsi)[ok] / dt[ok]) if np.any(ok) else np.zeros(1)
    airborne = pos[:, 2] - home[2] > 5.0
    roll_lim = params.ROLL_LIMIT_DEG
    stats = {"v_min": float(np.min(tas[airborne])) if np.any(airborne) else 0.0, "v_max": float(np.max(tas)),
             "dvdt_max": float(np.max(dvdt)) if dvdt.size else 0.0, "bank_max_deg": float(np.max(np.abs(bank))),
             "turn_rate_max_deg_s": float(np.degrees(np.max(turn))) if turn.size else 0.0,
             "load_factor_max": load_factor(params, math.radians(min(float(np.max(np.abs(bank))), 89.0))),
             "climb_max": float(np.max(climb)), "sink_max": float(np.max(-climb)),
             "bank_saturated_s": float(np.sum(np.where(np.abs(bank[1:]) >= 0.999 * roll_lim, np.diff(t), 0.0)))}
    return FlownTrack(t_s=t, pos_local_m=pos, airspeed_m_s=tas, bank_deg=bank, heading_deg=heading, climb_m_s=climb,
                      seq=seq, waypoints=events, ignored_speed_commands=[], speed_commands=[], stats=stats,
                      ended=f"log ends ({len(t)} rows)", dt_s=float(np.median(dt)) if dt.size else 0.0,
                      home_local_m=home, steps=len(t), notes=[f"flown track from {path}"],
                      battery_consumed_mah=battery)
