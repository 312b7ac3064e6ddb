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
FLIGHTS = sorted(d.name for d in SITL.iterdir()
                 if (d / "flight_log.csv").is_file() and not d.name.startswith("straight_"))
TOL_WEAVE_S = 1.0            # the weave at the floor: every slot waypoint within 1 s of SITL's
TOL_ROLL_RMS_DEG = 1.5       # the roll law driven by SITL's own demand against SITL's roll
TOL_SPEED_REL = 0.001        # the true airspeed of a command against SITL's ground speed in still air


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
    hardly grows along any recorded flight (under 0.35 s per 100 s, 100 to 900 m high; low_slow's legs at 13 m/s
    are what is left: +0.32, the porpoise's model there); a true sensor (both effects off) drifts by the altitude's
    EAS2TAS, over 1 s per 100 s on the highest flight (380-780 m)."""
    for name in FLIGHTS:
        if not name.startswith("weave"):       # a turn every 10 s: held to its own bar below
            assert abs(_compare(name)[0].drift_s_per_100_s) < 0.35, name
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


def test_the_weave_at_the_floor_is_within_a_second_of_sitl():
    """The small-UAV example at 120-130 m, planned for SITL's plane at its floor (a weave behind the slow ship, 31
    legs turning up to 45 deg every 10 s): every waypoint, the 32 timed ones with them, within 1 s of SITL's
    arrival.  Before the roll-rate lag, the slip and the pitot's bias were modelled it drifted 1 % per turn-rich
    minute (3.2 s over the service at the 14 m/s floor, where SITL's plane also porpoises)."""
    cmp, _ = _compare("weave")
    assert cmp.worst_arrival_s <= TOL_WEAVE_S, {s: round(e, 2) for s, e in cmp.arrival_error_s.items()}
    timed = [int(r.split(",")[1]) for r in (SITL / "weave" / "power_schedule.csv").read_text().splitlines()[1:]]
    assert all(s in cmp.arrival_error_s for s in timed)


TOL_WEAVE_FLOOR_S = 1.5
"""The weave planned at the floor (legs at 14.3-14.6 m/s, SITL's plane porpoising): every waypoint within 1.5 s of
SITL's (1.28 s today; 4.07 s before the porpoise was modelled)."""


def test_the_weave_planned_at_the_floor_flies_as_sitl_flies_it_porpoise_included():
    """The small-UAV example planned at its 14 m/s floor and flown by SITL (tests/fixtures/sitl/weave_floor): its plane
    porpoises there, and the path's vertical share costs it 0.8 % of its ground speed — modelled
    (PERF_PORPOISE_CLIMB_M_S, measured on the straight flight at 15 m/s), the drift along the 32 timed waypoints is
    under 0.5 s per 100 s (without it 1.2) and every waypoint within TOL_WEAVE_FLOOR_S."""
    from dataclasses import replace

    cmp, _ = _compare("weave_floor")
    assert cmp.worst_arrival_s <= TOL_WEAVE_FLOOR_S, {s: round(e, 2) for s, e in cmp.arrival_error_s.items()}
    assert abs(cmp.drift_s_per_100_s) < 0.5
    without = replace(_params(), PERF_PORPOISE_CLIMB_M_S=0.0)
    assert abs(_compare("weave_floor", without)[0].drift_s_per_100_s) > 1.0


def _straight(name):
    rows = read_flight_log_csv(SITL / name / "flight_log.csv")
    seq = np.array([int(r["mission_seq"] or 0) for r in rows])
    timed = [int(r.split(",")[1]) for r in (SITL / name / "power_schedule.csv").read_text().splitlines()[1:]]
    w = (seq > timed[2]) & (seq <= timed[-1])            # level and settled: from the third timed leg on
    col = {k: np.array([float(r[k]) for r, keep in zip(rows, w) if keep]) for k in ("climb", "airspeed", "groundspeed",
                                                                                    "rel_alt")}
    return col


def test_sitls_plane_porpoises_below_its_clean_airspeed():
    """Straight and level at 125 m for 300 s: at 15 m/s SITL's plane swings its climb rate by more than 1 m/s rms
    (a pitch oscillation), at 16 m/s it flies clean; the clean airspeed a SITL parameter file gives the plan,
    PERF_CLEAN_AIRSPEED, lies between, and a plan that asks for the comfort floor ([flight] clean_airspeed_floor, as
    the recorded weave was planned) keeps its legs above it."""
    porpoise, clean = _straight("straight_15"), _straight("straight_16")
    assert np.std(porpoise["climb"]) > 1.0 and np.std(clean["climb"]) < 0.2
    p = _params()
    assert 15.0 < p.PERF_CLEAN_AIRSPEED <= 16.0
    import json as _json

    plan = _json.loads((SITL / "weave" / "mission.plan").read_text())
    speeds = [it["params"][1] for it in plan["mission"]["items"] if it["command"] == 178][2:-1]
    assert min(speeds) >= p.PERF_CLEAN_AIRSPEED


def test_the_pitots_bias_is_the_speed_sitl_flies():
    """Straight and level in still air the ground speed is the true airspeed: for the 16 m/s command SITL flies
    what :func:`tas_of_command_m_s` says — the double EAS->TAS of its pitot, SIM_ARSPD_RATIO against
    ARSPD_RATIO, and half its SIM_ARSPD_RND noise read as the zero — to 0.1 %; without the bias the model is
    0.4 % slow."""
    from dataclasses import replace

    from uavplan.arduplane.tecs import eas2tas, tas_of_command_m_s

    clean = _straight("straight_16")
    p = _params()
    ratio = eas2tas(p, float(np.mean(clean["rel_alt"])))
    measured = float(np.mean(clean["groundspeed"]))
    command = float(np.mean(clean["airspeed"]))
    assert tas_of_command_m_s(p, command, ratio) == pytest.approx(measured, rel=TOL_SPEED_REL)
    unbiased = replace(p, PERF_ARSPD_BIAS_PA=0.0)
    assert abs(tas_of_command_m_s(unbiased, command, ratio) / measured - 1.0) > 3 * TOL_SPEED_REL


def test_the_roll_law_follows_sitls_roll():
    """The model's roll (ArduPlane's roll controller: rate demand = error / RLL2SRV_TCONST within RLL2SRV_RMAX, the
    airframe's rate lagging it by PERF_ROLL_RATE_TCONST) driven by SITL's own demand (NAV_CONTROLLER_OUTPUT
    nav_roll) reproduces SITL's roll (ATTITUDE), both logged at 25 Hz over 120 s of a weave (weave_roll_25hz.csv),
    within 1.5 deg rms; a first-order roll (the rate without its lag, the model before) misses by more than 2."""
    import csv
    import math
    from dataclasses import replace

    from uavplan.arduplane.aircraft import Aircraft
    from uavplan.arduplane.tecs import SpeedLoop

    with open(SITL / "weave_roll_25hz.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    roll = np.radians([float(r["roll_deg"]) for r in rows])
    nav = np.radians([float(r["nav_roll_deg"]) for r in rows])

    def rms_deg(p):
        ac = Aircraft(north_m=0.0, east_m=0.0, up_m=100.0, speed=SpeedLoop(demand_m_s=20.0, airspeed_m_s=20.0),
                      heading_rad=0.0, bank_rad=float(roll[0]))
        dt = 0.005
        ts = np.arange(t[0], t[-1], dt)
        demand = np.interp(ts, t, nav)
        out = []
        for d in demand:
            ac.step(p, bank_demand_rad=float(d), airspeed_target_m_s=20.0, height_target_m=100.0,
                    ground_vel=(20.0, 0.0), dt_s=dt, roll_limit_rad=math.radians(p.ROLL_LIMIT_DEG),
                    roll_rate_rad_s=math.radians(p.RLL2SRV_RMAX))
            out.append(ac.bank_rad)
        return math.degrees(float(np.sqrt(np.mean((np.interp(t, ts, out) - roll) ** 2))))

    p = _params()
    model, first_order = rms_deg(p), rms_deg(replace(p, PERF_ROLL_RATE_TCONST=0.0))
    assert model <= TOL_ROLL_RMS_DEG and first_order > 2.0, (model, first_order)
