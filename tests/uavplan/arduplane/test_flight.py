"""The simulator against closed forms, ArduPlane behaviour, and missions infeasible on purpose."""

import math

import numpy as np
import pytest

from mission_io.build import ScheduleRow
from sim.check import run_check
from uavplan.arduplane.aircraft import Aircraft
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.arduplane.tecs import G_M_S2, SpeedLoop, eas2tas, speed_rate_limits_m_s2
from uavplan.errors import InputError
from uavplan.frames import LocalFrame
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import AutopilotParams, load_param_file, params_for, parse_param_overrides

TOL_REL = 0.01
FRAME = LocalFrame(35.2505, -75.5288, 0.0)
TOL_ROLL_OVERSHOOT_DEG = 1.0
SCENARIO = PRESETS["paper"]


def _circle_radius_m(p, v_m_s, bank_deg):
    """Radius of the circle flown at constant airspeed and bank (fitted over one full turn)."""
    ac = Aircraft(north_m=0.0, east_m=0.0, up_m=0.0, speed=SpeedLoop(demand_m_s=v_m_s, airspeed_m_s=v_m_s),
                  heading_rad=0.0, bank_rad=math.radians(bank_deg))
    dt = 0.01
    period = 2 * math.pi * v_m_s / (G_M_S2 * math.tan(math.radians(bank_deg)))
    pts = []
    for k in range(int(4 * period / dt)):
        vel = ac.ground_velocity(0.0, 0.0)
        ac.step(p, bank_demand_rad=math.radians(bank_deg), airspeed_target_m_s=v_m_s, height_target_m=0.0,
                ground_vel=vel, dt_s=dt, roll_limit_rad=math.radians(60), roll_rate_rad_s=math.inf)
        if k * dt > 2 * period:  # after settling
            pts.append((ac.north_m, ac.east_m))
    pts = np.array(pts)
    # algebraic least-squares circle: x^2 + y^2 = 2 a x + 2 b y + c
    a_mat = np.column_stack([2 * pts[:, 0], 2 * pts[:, 1], np.ones(len(pts))])
    (a, b, c), *_ = np.linalg.lstsq(a_mat, np.sum(pts ** 2, axis=1), rcond=None)
    return float(math.sqrt(c + a * a + b * b))


def test_steady_turn_radius():
    for v_m_s, bank_deg in ((20.0, 20.0), (30.0, 30.0), (60.0, 45.0)):
        # a coordinated turn (load factor 1/cos): radius V^2 / (g tan(bank))
        p = AutopilotParams(AIRSPEED_MIN=10, AIRSPEED_MAX=70, ROLL_LIMIT_DEG=60, PERF_TURN_LOAD=1.0,
                            PERF_ARSPD_EAS2TAS=0.0, PERF_ARSPD_RATIO=2.0)
        closed = v_m_s ** 2 / (G_M_S2 * math.tan(math.radians(bank_deg)))
        assert _circle_radius_m(p, v_m_s, bank_deg) == pytest.approx(closed, rel=TOL_REL)
        # lift equal to the weight (ArduPilot SITL's plane): radius V^2 / (g sin(bank))
        p = AutopilotParams(AIRSPEED_MIN=10, AIRSPEED_MAX=70, ROLL_LIMIT_DEG=60, PERF_TURN_LOAD=0.0,
                            PERF_ARSPD_EAS2TAS=0.0, PERF_ARSPD_RATIO=2.0)
        closed = v_m_s ** 2 / (G_M_S2 * math.sin(math.radians(bank_deg)))
        assert _circle_radius_m(p, v_m_s, bank_deg) == pytest.approx(closed, rel=TOL_REL)


def _mission(waypoints_local, speeds, *, alt_frame=3):
    """Home at the origin, then per waypoint an optional DO_CHANGE_SPEED and a NAV_WAYPOINT."""
    items = []
    for (x, y, z), v in zip(waypoints_local, speeds):
        if v is not None:
            items.append(MissionItem(command=178, frame=2, param1=0.0, param2=float(v), param3=-1.0))
        lat, lon, _ = FRAME.local_to_geodetic(x, y, 0.0)
        items.append(MissionItem(command=16, frame=alt_frame, latitude_deg=float(lat), longitude_deg=float(lon),
                                 altitude_m=float(z)))
    return Mission(items=tuple(items), home=home_item(35.2505, -75.5288, 0.0), flavour="ardupilot")


def test_reported_load_factor_is_the_one_flown():
    """check.json's load_factor_max is what the model flew: n = V psi_dot / (g sin(bank)) measured on the
    flown track at its steepest bank (still air: ground speed = true airspeed), for both airframes."""
    for turn_load, closed in ((1.0, lambda bank: 1.0 / math.cos(bank)), (0.0, lambda bank: 1.0)):
        p = AutopilotParams(AIRSPEED_CRUISE=25.0, AIRSPEED_MIN=10, AIRSPEED_MAX=40, ROLL_LIMIT_DEG=45,
                            PERF_TURN_LOAD=turn_load, PERF_ARSPD_EAS2TAS=0.0, PERF_ARSPD_RATIO=2.0)
        track = fly_mission(_mission([(3000.0, 0.0, 100.0), (3000.0, 3000.0, 100.0), (0.0, 3000.0, 100.0)],
                                     [25.0, None, None]), FRAME, p, dt_s=0.02)
        k = int(np.argmax(np.abs(track.bank_deg)))
        bank = math.radians(abs(track.bank_deg[k]))
        dpsi = np.radians((np.diff(track.heading_deg) + 180.0) % 360.0 - 180.0)
        psidot = abs(float(dpsi[k - 1] + dpsi[k])) / float(track.t_s[k + 1] - track.t_s[k - 1])
        flown = track.airspeed_m_s[k] * psidot / (G_M_S2 * math.sin(bank))
        assert track.stats["load_factor_max"] == pytest.approx(flown, rel=TOL_REL)
        assert track.stats["load_factor_max"] == pytest.approx(closed(math.radians(track.stats["bank_max_deg"])),
                                                               rel=1e-9)


def test_straight_leg_arrives_at_distance_over_speed():
    d_m, v_m_s = 12_000.0, 25.0
    p = AutopilotParams(AIRSPEED_CRUISE=v_m_s, AIRSPEED_MIN=10, AIRSPEED_MAX=60, WP_RADIUS=0.0)
    track = fly_mission(_mission([(d_m, 0.0, 0.0)], [v_m_s]), FRAME, p)
    wp = track.waypoints[0]
    assert wp.how == "finish line"
    assert wp.reached_t_s == pytest.approx(d_m / v_m_s, rel=TOL_REL)
    assert wp.xtrack_max_m < 1.0


def test_speed_changes_respect_the_tecs_limits():
    p = AutopilotParams(AIRSPEED_CRUISE=20.0, AIRSPEED_MIN=10, AIRSPEED_MAX=60, PERF_ARSPD_EAS2TAS=0.0,
                        PERF_ARSPD_RATIO=2.0)
    track = fly_mission(_mission([(20_000.0, 0.0, 0.0), (40_000.0, 0.0, 0.0)], [45.0, 15.0]), FRAME, p)
    v = track.airspeed_m_s
    dv = np.diff(v) / np.diff(track.t_s)
    # ArduPlane's TECS limits: +0.5 g CLMB_MAX / V and -0.5 g SINK_MIN / V (AP_TECS::_update_speed_demand)
    up, down = np.array([speed_rate_limits_m_s2(p, x) for x in v[:-1]]).T
    assert np.all(dv <= up * 1.02 + 1e-9) and np.all(dv >= -down * 1.02 - 1e-9)
    assert v.max() == pytest.approx(45.0, abs=0.05) and v[-1] < 16.0
    # the rate limit is reached: 20 -> 45 m/s at 0.5 g 5 / V takes about 25^2-ish seconds, not 5 s
    t45 = track.t_s[np.argmax(v > 44.9)]
    ramp_s = (45.0 ** 2 - 20.0 ** 2) / (2 * 0.5 * G_M_S2 * p.TECS_CLMB_MAX)  # integral of V dV / (g c/2)
    assert t45 == pytest.approx(ramp_s, rel=0.05)


def test_l1_captures_a_track_from_an_offset():
    p = AutopilotParams(AIRSPEED_CRUISE=25.0, AIRSPEED_MIN=10, AIRSPEED_MAX=60)
    # A leg from (0, 3000) to (20000, 3000): the aircraft starts 3 km south of it at home.
    track = fly_mission(_mission([(0.0, 3000.0, 0.0), (20_000.0, 3000.0, 0.0)], [25.0, None]), FRAME, p)
    late = track.t_s > track.t_s[-1] * 0.7
    assert np.max(np.abs(track.pos_local_m[late, 1] - 3000.0)) < 5.0
    # the demand is limited to ROLL_LIMIT_DEG; the achieved roll overshoots it by the roll-rate lag (SITL's does)
    assert np.max(np.abs(track.bank_deg)) <= p.ROLL_LIMIT_DEG + TOL_ROLL_OVERSHOOT_DEG


def _check(mission, *, params=None, schedule=None, scenario=SCENARIO):
    return run_check(mission, scenario, params or params_for(scenario), schedule=schedule)


def _at_altitude(points, z=3000.0):
    return [(x, y, z) for x, y in points]


def test_tight_turn_at_high_speed_fails():
    # 150 degree turn at 60 m/s with 500 m legs: turn radius at 45 deg bank is 367 m.
    pts = [(40_000.0, 0.0), (40_500.0, 0.0)]
    h = math.radians(90 + 150)
    pts.append((pts[-1][0] + 500 * math.sin(h), pts[-1][1] + 500 * math.cos(h)))
    pts.append((pts[-1][0] + 500 * math.sin(h), pts[-1][1] + 500 * math.cos(h)))
    result = _check(_mission(_at_altitude(pts), [60.0, None, None, None]))
    assert result.doc["verdict"] == "FAIL"
    text = " ".join(result.doc["reasons"])
    assert "passed farther than WP_RADIUS" in text and "turn is too tight" in text
    assert result.doc["feasibility"]["bank_max_deg"] == pytest.approx(45.0, abs=TOL_ROLL_OVERSHOOT_DEG)


def test_speed_command_above_vmax_fails():
    result = _check(_mission(_at_altitude([(40_000.0, 0.0), (45_000.0, 0.0)]), [30.0, 70.0]))
    assert result.doc["verdict"] == "FAIL"
    assert any("DO_CHANGE_SPEED seq 3: 70 m/s is outside [AIRSPEED_MIN, AIRSPEED_MAX] = [10, 60]" in r
               for r in result.doc["reasons"])
    assert result.track.ignored_speed_commands == [(3, 70.0)]


def test_altitude_above_zmax_fails():
    result = _check(_mission([(40_000.0, 0.0, 3000.0), (45_000.0, 0.0, 5500.0)], [30.0, None]))
    assert result.doc["verdict"] == "FAIL"
    assert any("waypoint seq 3: altitude 5500.0 m is above [uav] altitude_max_m = 5000 m" in r
               for r in result.doc["reasons"])


def test_a_flyable_timed_mission_passes():
    # Straight, constant-speed legs along the ship's route, with the schedule's times.
    sc = SCENARIO.replace(**{"uav.speed_min_m_s": 10.0, "flight.model": "paper"})
    speed = 30.0  # true airspeed = ground speed in calm air
    xs = [50_000.0 + speed * 60.0 * k for k in range(10)]
    p = params_for(sc, overrides={"PERF_ARSPD_EAS2TAS": 0.0, "PERF_ARSPD_RATIO": 2.0})
    eas = speed / eas2tas(p, 3000.0)  # ArduPlane's speed commands are equivalent airspeeds
    mission = _mission([(x, 0.0, 3000.0) for x in xs], [eas] + [None] * 9)
    # the leg into the first slot is the transit; its arrival defines service start via the launch lead
    sched = [ScheduleRow(t_s=60.0 * k, seq=2 + k, power_w=1.0) for k in range(10)]
    p = params_for(sc, overrides={"AIRSPEED_CRUISE": eas, "PERF_ARSPD_EAS2TAS": 0.0, "PERF_ARSPD_RATIO": 2.0})
    result = run_check(mission, sc, p, schedule=sched)
    assert result.doc["verdict"] == "PASS", result.doc["reasons"]
    assert result.doc["min_rate_flown_bps_hz"] >= result.doc["min_rate_planned_bps_hz"] - 0.05
    errors = [abs(w["error_s"]) for w in result.doc["waypoints"]]
    assert max(errors) < 0.1  # on time to the step
    # the last one has no next leg (turn 90 deg): ArduPlane switches WP_RADIUS early, and the
    # arrival estimate adds that distance back
    last = result.doc["waypoints"][-1]
    assert last["arrival_t_s"] - last["reached_t_s"] == pytest.approx(p.WP_RADIUS / speed, abs=0.1)


def test_param_files(tmp_path):
    parm = tmp_path / "plane.parm"
    parm.write_text("# ArduPilot parameters\nLIM_ROLL_CD 3500\nAIRSPEED_MAX 32\nWP_RADIUS\t70\nSOME_OTHER 1\n")
    mp = tmp_path / "plane.param"
    mp.write_text("AIRSPEED_MIN,12\r\nNAVL1_PERIOD,20\r\n")
    a = load_param_file(parm)
    assert a == {"ROLL_LIMIT_DEG": 35.0, "AIRSPEED_MAX": 32.0, "WP_RADIUS": 70.0}
    assert load_param_file(mp) == {"AIRSPEED_MIN": 12.0, "NAVL1_PERIOD": 20.0}
    p = params_for(SCENARIO, file_params=a, overrides=parse_param_overrides(["ROLL_LIMIT_DEG=30"]))
    assert (p.ROLL_LIMIT_DEG, p.AIRSPEED_MAX, p.AIRSPEED_MIN) == (30.0, 32.0, 10.0)
    bad = tmp_path / "bad.parm"
    bad.write_text("ROLL_LIMIT_DEG\n")
    with pytest.raises(InputError, match=r"bad.parm:1"):
        load_param_file(bad)
    with pytest.raises(InputError, match="did you mean ROLL_LIMIT_DEG"):
        parse_param_overrides(["ROLL_LIMIT_DG=30"])
    with pytest.raises(InputError, match="AIRSPEED_MIN"):
        params_for(SCENARIO, overrides={"AIRSPEED_MIN": 70.0})


def test_unsupported_item_is_named():
    m = Mission(items=(MissionItem(command=18, frame=3, latitude_deg=35.3, longitude_deg=-75.5, altitude_m=100.0),),
                home=home_item(35.2505, -75.5288, 0.0))
    with pytest.raises(InputError, match="mission item 1: command 18 is not supported"):
        fly_mission(m, FRAME, params_for(SCENARIO))


def test_flies_real_ardupilot_autotest_missions():
    from mission_io.wpl import read_wpl

    from ...conftest import FIXTURES

    for name in ("ArduPlane_MainFlight_ap1.txt", "ArduPlane_Circuit_ap-circuit.txt",
                 "ArduPlane-Missions_CMAC-toff-land.txt"):
        mission = read_wpl(FIXTURES / "wpl" / name)
        frame = LocalFrame(mission.home.latitude_deg, mission.home.longitude_deg, mission.home.altitude_m)
        params = AutopilotParams(AIRSPEED_CRUISE=22.0, AIRSPEED_MIN=10.0, AIRSPEED_MAX=30.0, ROLL_LIMIT_DEG=65.0,
                                 WP_RADIUS=50.0, NAVL1_PERIOD=15.0)  # ArduPilot's SITL plane
        track = fly_mission(mission, frame, params)
        assert track.ended in ("landed", "end of mission", "RTL reached home"), (name, track.ended)
        assert all(w.reached_t_s is not None for w in track.waypoints), name
        assert track.stats["bank_max_deg"] <= 65.0 + 1e-9


def test_a_mission_far_from_the_scenario_is_refused():
    from mission_io.wpl import read_wpl

    from ...conftest import FIXTURES

    mission = read_wpl(FIXTURES / "wpl" / "ArduPlane_MainFlight_ap1.txt")  # Canberra; the scenario is Cape Hatteras
    with pytest.raises(InputError, match="km from the scenario's origin"):
        fly_mission(mission, FRAME, params_for(SCENARIO))


@pytest.mark.slow
def test_wind_that_no_airspeed_can_beat_is_named():
    from sim.check import CheckOptions

    sc = SCENARIO.replace(**{"uav.speed_min_m_s": 10.0})
    xs = [50_000.0 + 30.0 * 60.0 * k for k in range(10)]  # 30 m/s ground speed towards the east
    mission = _mission([(x, 0.0, 3000.0) for x in xs], [30.0] + [None] * 9)
    sched = [ScheduleRow(t_s=60.0 * k, seq=2 + k, power_w=1.0) for k in range(10)]
    p = params_for(sc, overrides={"AIRSPEED_CRUISE": 30.0, "AIRSPEED_MAX": 40.0})
    calm = run_check(mission, sc, p, schedule=sched)
    assert not any("wind" in r for r in calm.doc["reasons"])
    # 15 m/s of headwind: 45 m/s of airspeed needed, above AIRSPEED_MAX = 40.
    windy = run_check(mission, sc, p, schedule=sched, options=CheckOptions(wind_en_m_s=(-15.0, 0.0)))
    assert windy.doc["verdict"] == "FAIL"
    assert any("in the wind flown (wind 15.0 m/s from 90 deg" in r and "9 timed legs need an airspeed outside" in r
               and "45.0 m/s" in r
               for r in windy.doc["reasons"])
