"""The exporter's timing on cases the wind study did not hold: a strong tailwind onto the service, a headwind
home, a long service.  Each mission is flown on the flight model (the check's own flight) and its arrivals are
compared with the plan's clock — the mission's timing is judged by its flight, not by the exporter's arithmetic."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mission_io.build import TIMING_TOLERANCE_S, build_mission
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.mission import MAV_CMD
from uavplan.arduplane.tecs import G_M_S2
from uavplan.arduplane.timing import speed_settle
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import AutopilotParams, params_for
from uavplan.optimise.result import PlanResult

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
TOL_SETTLE_S = 3.0       # the airspeed lags the demand ramp by a few 0.25 TECS_TIME_CONST
TOL_RAMP_S = 0.5         # the discrete 0.1 s steps and the 0.05 m/s settling band against the closed form
TOL_SETTLE_REL = 0.02


def _arrival_errors_s(exp, sc, params, air):
    """Flown arrival at every timed waypoint minus its planned time, with the exporter's launch lead."""
    track = fly_mission(exp.mission, sc.frame, params, air=air, stop_after_seq=int(exp.waypoint_seqs[-1]))
    arrivals = {w.seq: w.arrival_t_s for w in track.waypoints}
    planned = exp.launch_lead_s + np.arange(len(exp.waypoint_seqs)) * sc.time.slot_s
    return np.array([arrivals[int(s)] for s in exp.waypoint_seqs]) - planned, track


def test_speed_settle_against_the_closed_form():
    """TECS's deceleration limit ``0.5 g TECS_SINK_MIN / V`` integrates to ``V dV = -0.5 g S dt``: from V0 to V1
    the demand ramp takes ``(V0^2 - V1^2) / (g S)`` and covers ``(V0^3 - V1^3) / (1.5 g S)`` of air, plus the
    wind times the time over the ground (acceleration: TECS_CLMB_MAX)."""
    p = AutopilotParams(AIRSPEED_MIN=10.0, AIRSPEED_MAX=60.0)
    for v0, v1, wind in ((56.0, 25.0, 12.0), (25.0, 45.0, -8.0), (30.0, 14.0, 0.0)):
        rate = p.TECS_SINK_MIN if v1 < v0 else p.TECS_CLMB_MAX
        t_ramp = abs(v0 ** 2 - v1 ** 2) / (G_M_S2 * rate)
        air_m = abs(v0 ** 3 - v1 ** 3) / (1.5 * G_M_S2 * rate)
        t, ground_m = speed_settle(p, v0, v1, 1.0, wind_along_m_s=wind)
        assert t_ramp - TOL_RAMP_S <= t <= t_ramp + TOL_SETTLE_S
        assert ground_m == pytest.approx(air_m + wind * t_ramp + (v1 + wind) * (t - t_ramp), rel=TOL_SETTLE_REL)


@pytest.fixture(scope="module")
def tailwind_plan(flyable_result):
    """The default plan exported into a strong wind from 255 deg: a tailwind on the transit's end and the
    first service legs (the founders' held-out 12 m/s case, where the waypoints came 8.7 s early)."""
    _, _, plan = flyable_result
    sc = plan.scenario.replace(**{"weather.wind_speed_m_s": 12.0, "weather.wind_from_deg": 255.0})
    return replace(plan, scenario=sc)


def test_a_tailwind_lead_in_settles_the_speed_before_service(tailwind_plan):
    """The lead-in is long enough for TECS to bring the fast transit down to the first leg's airspeed over the
    ground a tailwind adds: every timed waypoint within the exporter's tolerance of the plan's clock."""
    plan = tailwind_plan
    sc = plan.scenario
    params = plan.params
    exp = build_mission(plan, speed_policy="clamp")
    errors, track = _arrival_errors_s(exp, sc, params, sc.weather.air())
    assert np.max(np.abs(errors)) <= TIMING_TOLERANCE_S, errors
    # settled at the first timed waypoint: the airspeed there is the first leg's
    first = next(w for w in track.waypoints if w.seq == int(exp.waypoint_seqs[0]))
    k = int(np.searchsorted(track.t_s, first.reached_t_s))
    assert abs(track.airspeed_m_s[k] - track.airspeed_m_s[k + 20]) < 0.5


@pytest.mark.parametrize("wind", ["calm", "westerly"])
def test_the_flight_the_export_keeps_is_the_flight_of_its_mission(wind, flyable_result, monkeypatch):
    """The export's timing flight is kept for the battery budget and the check (``forecast_flight``) — when its leg
    commands stood (the default, calm) and when it re-timed them (the small UAV in a 6 m/s westerly: the kept flight
    is the re-timed commands', the mission then built again from them).  Flown again here from the exported mission
    with the check's settings (sim.check.CheckOptions), it is the same flight, sample for sample and event for
    event."""
    import mission_io.build as build
    from sim.check import CheckOptions
    from uavplan.optimise.planner import plan_scenario
    from uavplan.optimise.result import read_result

    seen = []
    real = build.retime_on_the_flight
    monkeypatch.setattr(build, "retime_on_the_flight", lambda *a, **k: seen.append(real(*a, **k)) or seen[-1])
    if wind == "calm":
        plan = flyable_result[2]
    else:
        windy = load_scenario(EXAMPLE).replace(**{"weather.wind_speed_m_s": 6.0, "weather.wind_from_deg": 270.0})
        plan = read_result(plan_scenario(windy).doc)
    sc, params = plan.scenario, plan.params
    exp = build_mission(plan, speed_policy="clamp")
    assert (seen[0].commands is None) == (wind == "calm")        # the two ways to the kept flight
    kept = exp.forecast_flight
    assert kept is not None
    opts = CheckOptions(launch_heading_deg=sc.flight.launch_heading_deg)
    again = fly_mission(exp.mission, sc.frame, params, air=sc.weather.air(), dt_s=opts.dt_s,
                        launch_heading_deg=opts.launch_heading_deg, max_time_s=opts.max_flight_s)
    for name in ("t_s", "pos_local_m", "airspeed_m_s", "bank_deg", "heading_deg", "climb_m_s", "seq"):
        assert np.array_equal(getattr(kept, name), getattr(again, name)), name
    assert kept.waypoints == again.waypoints and kept.stats == again.stats and kept.ended == again.ended
    assert kept.speed_commands == again.speed_commands


def _home_ground_speed_m_s(exp, track):
    """Distance home from the lead-out waypoint over the time it took [m/s]."""
    out_seq = int(exp.waypoint_seqs[-1]) + 1
    t_out = next(w.reached_t_s for w in track.waypoints if w.seq == out_seq)
    k = int(np.searchsorted(track.t_s, t_out))
    dist_m = float(np.hypot(*(track.pos_local_m[k, :2] - np.array(track.home_local_m[:2]))))
    return dist_m / (track.t_s[-1] - t_out)


@pytest.mark.slow
def test_rtl_flies_home_at_cruise_not_at_the_last_legs_speed(flyable_result):
    """NAV_RETURN_TO_LAUNCH is a change to RTL mode, which forgets the mission's DO_CHANGE_SPEED
    (``Mode::enter``: ``new_airspeed_cm = -1``) and flies AIRSPEED_CRUISE: into a 17 m/s headwind at
    RTL_ALTITUDE the model used to crawl home for hours at the last leg's 17 m/s.  The flight ends at home,
    at about AIRSPEED_CRUISE minus the headwind over the ground."""
    _, _, plan = flyable_result
    sc = plan.scenario.replace(**{"weather.wind_speed_m_s": 17.0, "weather.wind_from_deg": 315.0})
    plan = replace(plan, scenario=sc)
    exp = build_mission(plan, speed_policy="clamp")
    assert exp.mission.items[-1].command == MAV_CMD["NAV_RETURN_TO_LAUNCH"]
    assert exp.mission.items[-2].command == MAV_CMD["NAV_WAYPOINT"]        # nothing to command: RTL's own speed
    track = fly_mission(exp.mission, sc.frame, plan.params, air=sc.weather.air())
    assert track.ended == "RTL reached home"
    # the mean ground speed home is above the cruise's true airspeed minus the full wind (a lower bound)
    assert _home_ground_speed_m_s(exp, track) >= plan.params.AIRSPEED_CRUISE - 17.0


@pytest.mark.slow
def test_a_landing_sequence_is_flown_home_at_a_commanded_speed(flyable_result):
    """A landing sequence stays in AUTO, where the last leg's DO_CHANGE_SPEED would stay in force: the exporter
    commands the return, fast enough to make half the transit's speed over the ground into the headwind."""
    _, _, plan = flyable_result
    sc = plan.scenario.replace(**{"weather.wind_speed_m_s": 17.0, "weather.wind_from_deg": 315.0,
                                  "launch.recovery": "land"})
    plan = replace(plan, scenario=sc)
    exp = build_mission(plan, speed_policy="clamp")
    items = exp.mission.items
    k = [i for i, it in enumerate(items) if it.command == MAV_CMD["DO_LAND_START"]][0]
    ret = items[k - 1]
    assert ret.command == MAV_CMD["DO_CHANGE_SPEED"] and ret.param2 >= exp.mission.cruise_speed_m_s
    track = fly_mission(exp.mission, sc.frame, plan.params, air=sc.weather.air())
    assert track.ended == "landed"


@pytest.mark.slow
def test_the_flight_home_that_cannot_make_headway_is_refused(flyable_result):
    """RTL flies AIRSPEED_CRUISE (35 m/s): a 30 m/s wind from where home lies leaves it less than a quarter of
    that over the ground, refused, naming the wind and the fix; a landing sequence may fly faster, up to
    AIRSPEED_MAX."""
    from uavplan.errors import InfeasibleError

    _, _, plan = flyable_result
    sc = plan.scenario.replace(**{"weather.wind_speed_m_s": 30.0, "weather.wind_from_deg": 270.0})
    with pytest.raises(InfeasibleError, match="headway in the forecast wind.*AIRSPEED_CRUISE"):
        build_mission(replace(plan, scenario=sc), speed_policy="clamp")
    landing = sc.replace(**{"launch.recovery": "land"})
    exp = build_mission(replace(plan, scenario=landing), speed_policy="clamp")
    items = exp.mission.items
    k = [i for i, it in enumerate(items) if it.command == MAV_CMD["DO_LAND_START"]][0]
    assert items[k - 1].param2 > 40.0


def _orbit_plan(slots: int, slot_s: float, tas_m_s: float, turn_deg: float, drift_m_s: float) -> PlanResult:
    """A synthetic autopilot-model plan: waypoints on a circle drifting with a slow ship, each leg at
    ``tas_m_s`` with ``turn_deg`` at every waypoint (the loops a small UAV flies above a slow ship)."""
    sc = load_scenario(EXAMPLE).replace(**{"time.slots": slots, "time.slot_s": slot_s})
    chord_m = tas_m_s * slot_s
    radius_m = chord_m / (2.0 * math.sin(math.radians(turn_deg) / 2.0))
    k = np.arange(slots + 1)
    ang = np.radians(turn_deg) * k
    drift = np.radians(30.0)
    centre = np.array([3000.0, 500.0])[None, :] + (k * slot_s * drift_m_s)[:, None] * [math.cos(drift),
                                                                                        math.sin(drift)]
    xy = centre + radius_m * np.c_[np.cos(ang), np.sin(ang)]
    wp = np.c_[xy, np.full(slots + 1, 200.0)]
    ship = np.c_[centre[:slots], np.full(slots, 5.0)]
    params = params_for(sc)
    return PlanResult(scenario=sc, times_s=k[:slots] * slot_s, pos_m=wp[:slots], vel_m_s=np.zeros((slots, 3)),
                      acc_m_s2=np.zeros((slots - 1, 3)), power_w=np.full(slots, 0.1), ship_m=ship,
                      min_rate_bps_hz=0.0, min_snr_db=0.0, method="fast", end_pos_m=wp[slots],
                      flight_model="autopilot", params=params, envelope={"speed_change_m_s": 3.0})


def test_a_long_service_does_not_drift():
    """100 slots of 15 s (25 min) in loops that turn 30 deg at every waypoint: each corner the autopilot cuts
    makes a straight-leg timing a fraction of a second early, and over the service that added up to many seconds
    (the founders' held-out 50-minute service: 8.6 s early at 3000 s).  Re-timed on the flight of the whole
    mission, every timed waypoint is within the exporter's tolerance, the last as well as the first."""
    plan = _orbit_plan(100, 15.0, 17.0, 30.0, 2.0)
    exp = build_mission(plan, speed_policy="clamp")
    errors, _ = _arrival_errors_s(exp, plan.scenario, plan.params, plan.scenario.weather.air())
    assert np.max(np.abs(errors)) <= TIMING_TOLERANCE_S, errors[np.argsort(-np.abs(errors))[:5]]
