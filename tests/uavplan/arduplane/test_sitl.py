"""The simulator against real ArduPlane 4.7 SITL flights (tests/fixtures/sitl).

Same missions, same parameters (the SITL vehicle's own parameter file): the simulated
waypoint arrivals must be within 2 s of SITL's and the flown track within 20 m of SITL's, on
average over the mission at the same instant.  Arrival has one definition for both: the time
the autopilot switches to the next item plus the distance still left to the waypoint at the
switch over the ground speed (SITL's ``wp_dist`` of NAV_CONTROLLER_OUTPUT).
"""

import json

import numpy as np
import pytest

from mission_io.vehicle_io import read_mission_file
from sim.sitl_compare import compare_with_log, read_flight_log_csv
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams, load_param_file

from ...conftest import FIXTURES

SITL = FIXTURES / "sitl"
TOL_ARRIVAL_S = 2.0
TOL_TRACK_MEAN_M = 20.0
TOL_TAKEOFF_S = 1.0
FRAME = LocalFrame(36.0, 120.9, 0.0)  # every flight: home at 36 N 120.9 E, sea level
FLIGHTS = sorted(d.name for d in SITL.iterdir() if (d / "flight_log.csv").is_file())


def _params():
    return AutopilotParams(**load_param_file(SITL / "arduplane_4.7_sitl_plane.parm"))


_COMPARED: dict = {}


def _compare(name, params=None):
    """The simulator's flight of a recorded mission against its log (each (flight, parameters) flown once)."""
    key = (name, repr(params))
    if key not in _COMPARED:
        rows = read_flight_log_csv(SITL / name / "flight_log.csv")
        mission = read_mission_file(SITL / name / "mission.plan")
        _COMPARED[key] = compare_with_log(mission, rows, FRAME, params or _params())
    return _COMPARED[key]


@pytest.mark.parametrize("name", FLIGHTS)
def test_simulator_matches_sitl(name):
    """Arrivals within 2 s, the track within 20 m at the same instant on average, the altitude within
    10 m, the takeoff's completion within 1 s."""
    cmp, track = _compare(name)
    # the last waypoint of a mission without RTL has no item after it in the log
    assert len(cmp.arrival_error_s) >= max(3, len(track.waypoints) - 1)
    assert cmp.worst_arrival_s <= TOL_ARRIVAL_S, {s: round(e, 2) for s, e in cmp.arrival_error_s.items()}
    assert cmp.samples > 500
    assert cmp.track_mean_m <= TOL_TRACK_MEAN_M, (cmp.track_mean_m, cmp.track_max_m)
    assert cmp.alt_mean_m <= 10.0
    assert abs(cmp.takeoff_error_s) <= TOL_TAKEOFF_S


def test_the_sitl_pitot_explains_the_speed_bias():
    """SITL's pitot reads the EAS divided by EAS2TAS at the aircraft's altitude (sitl_airspeed.cpp), and
    its true ratio SIM_ARSPD_RATIO 1.99 is not ArduPilot's ARSPD_RATIO 2: modelled, the arrival error
    hardly grows along any recorded flight (under 0.25 s per 100 s, 100 to 900 m high); a true sensor
    (both effects off) drifts by the altitude's EAS2TAS, over 1 s per 100 s on the highest flight (380-780 m)."""
    for name in FLIGHTS:
        assert abs(_compare(name)[0].drift_s_per_100_s) < 0.25, name
    true_sensor = AutopilotParams(**{**load_param_file(SITL / "arduplane_4.7_sitl_plane.parm"),
                                     "PERF_ARSPD_EAS2TAS": 0.0, "PERF_ARSPD_RATIO": 2.0})
    assert abs(_compare("high_fast", true_sensor)[0].drift_s_per_100_s) > 1.0


def test_speed_changes_follow_sitl():
    """small_uav: the leg speeds change every 10 s; the simulated airspeed (EAS, as SITL reports
    it) follows SITL's within 0.6 m/s on average while service waypoints are flown."""
    rows = read_flight_log_csv(SITL / "small_uav" / "flight_log.csv")
    t0 = float(rows[0]["t_s"])
    _, track = _compare("small_uav")
    res = json.loads((SITL / "small_uav" / "sitl_result.json").read_text())
    first, last = res["waypoints"][0]["t_s"] - t0, res["waypoints"][-1]["t_s"] - t0
    t = np.array([float(r["t_s"]) - t0 for r in rows if r["airspeed"]])
    eas = np.array([float(r["airspeed"]) for r in rows if r["airspeed"]])
    window = (t >= first) & (t <= last)
    from uavplan.arduplane.tecs import eas2tas

    params = _params()
    ours_tas = np.interp(t[window], track.t_s, track.airspeed_m_s)
    ours_alt = np.interp(t[window], track.t_s, track.pos_local_m[:, 2])
    ours_eas = ours_tas / np.array([eas2tas(params, h) for h in ours_alt])
    assert np.mean(np.abs(ours_eas - eas[window])) <= 0.6
