"""The simulator against real ArduPlane 4.7 SITL flights (tests/fixtures/sitl).

Same missions, same parameters (the SITL vehicle's own parameter file): the simulated
waypoint arrivals must be within 2 s of SITL's and the flown track within 20 m of SITL's, on
average over the mission at the same instant.  Arrival has one definition for both: the time
the autopilot switches to the next item plus the distance still left to the waypoint at the
switch over the ground speed (SITL's ``wp_dist`` of NAV_CONTROLLER_OUTPUT).
"""

import csv
import json

import numpy as np
import pytest

from mission_io.vehicle_io import read_mission_file
from uavplan.arduplane.flight import fly_mission
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams, load_param_file

from ...conftest import FIXTURES

SITL = FIXTURES / "sitl"
TOL_ARRIVAL_S = 2.0
TOL_TRACK_MEAN_M = 20.0
TOL_TAKEOFF_S = 1.0
FRAME = LocalFrame(36.0, 120.9, 0.0)  # both flights: home at 36 N 120.9 E, sea level


def _log(name):
    with open(SITL / name / "flight_log.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    t0 = float(rows[0]["t_s"])
    return rows, t0


def _sitl_arrivals(rows, t0):
    """{seq: arrival [s after arming]} from MISSION_CURRENT changes and the distance left then."""
    out = {}
    for i in range(1, len(rows)):
        a, b = rows[i - 1]["mission_seq"], rows[i]["mission_seq"]
        if a and b and a != b:
            # the last few rows of the item: NAV_CONTROLLER_OUTPUT may already show the next target
            cand = [(float(rows[j]["wp_dist"]), j) for j in range(max(0, i - 4), i)
                    if rows[j]["mission_seq"] == a and rows[j]["wp_dist"]]
            dist, j = min(cand)
            out[int(a)] = float(rows[j]["t_s"]) - t0 + dist / max(float(rows[j]["groundspeed"]), 1.0)
    return out


def _fly(name):
    mission = read_mission_file(SITL / name / "mission.plan")
    params = AutopilotParams(**load_param_file(SITL / "arduplane_4.7_sitl_plane.parm"))
    return mission, fly_mission(mission, FRAME, params, record_every=1)


@pytest.mark.parametrize("name", ["small_uav", "square"])
def test_waypoint_arrivals_match_sitl(name):
    rows, t0 = _log(name)
    mission, track = _fly(name)
    sitl = _sitl_arrivals(rows, t0)
    ours = {w.seq: w.arrival_t_s for w in track.waypoints}
    common = sorted(set(sitl) & set(ours))
    # the last waypoint of a mission without RTL has no item after it in the log
    assert len(common) >= max(3, len(track.waypoints) - 1)
    errors = np.array([ours[s] - sitl[s] for s in common])
    assert np.max(np.abs(errors)) <= TOL_ARRIVAL_S, dict(zip(common, errors.round(2)))


@pytest.mark.parametrize("name", ["small_uav", "square"])
def test_track_matches_sitl(name):
    rows, t0 = _log(name)
    mission, track = _fly(name)
    last_wp = max(w.seq for w in track.waypoints)
    t = np.array([float(r["t_s"]) - t0 for r in rows])
    seq = np.array([int(r["mission_seq"]) if r["mission_seq"] else 0 for r in rows])
    lat = np.array([float(r["lat"]) for r in rows])
    lon = np.array([float(r["lon"]) for r in rows])
    x, y, _ = FRAME.geodetic_to_local(lat, lon, np.zeros_like(lat))
    flying = (seq >= 1) & (seq <= last_wp) & (t <= track.t_s[-1])
    sx = np.interp(t[flying], track.t_s, track.pos_local_m[:, 0])
    sy = np.interp(t[flying], track.t_s, track.pos_local_m[:, 1])
    distance_m = np.hypot(sx - x[flying], sy - y[flying])
    assert flying.sum() > 500
    assert np.mean(distance_m) <= TOL_TRACK_MEAN_M, (np.mean(distance_m), np.max(distance_m))
    # altitude too: the climbing transit and the sloped legs
    alt = np.array([float(r["rel_alt"]) for r in rows])[flying]
    sz = np.interp(t[flying], track.t_s, track.pos_local_m[:, 2])
    assert np.mean(np.abs(sz - alt)) <= 10.0


@pytest.mark.parametrize("name", ["small_uav", "square"])
def test_takeoff_completes_when_sitl_does(name):
    rows, t0 = _log(name)
    mission, track = _fly(name)
    t_sitl = next(float(r["t_s"]) - t0 for r in rows if r["mission_seq"] and int(r["mission_seq"]) > 1)
    t_ours = min(t for seq, t in track.nav_started_t_s.items() if seq > 1)
    assert abs(t_ours - t_sitl) <= TOL_TAKEOFF_S


def test_speed_changes_follow_sitl():
    """small_uav: the leg speeds change every 10 s; the simulated airspeed (EAS, as SITL reports
    it) follows SITL's within 0.6 m/s on average while service waypoints are flown."""
    rows, t0 = _log("small_uav")
    mission, track = _fly("small_uav")
    res = json.loads((SITL / "small_uav" / "sitl_result.json").read_text())
    first, last = res["waypoints"][0]["t_s"] - t0, res["waypoints"][-1]["t_s"] - t0
    t = np.array([float(r["t_s"]) - t0 for r in rows if r["airspeed"]])
    eas = np.array([float(r["airspeed"]) for r in rows if r["airspeed"]])
    window = (t >= first) & (t <= last)
    from uavplan.arduplane.tecs import eas2tas

    params = AutopilotParams(**load_param_file(SITL / "arduplane_4.7_sitl_plane.parm"))
    ours_tas = np.interp(t[window], track.t_s, track.airspeed_m_s)
    ours_alt = np.interp(t[window], track.t_s, track.pos_local_m[:, 2])
    ours_eas = ours_tas / np.array([eas2tas(params, h) for h in ours_alt])
    assert np.mean(np.abs(ours_eas - eas[window])) <= 0.6
