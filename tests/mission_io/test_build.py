"""Plan -> mission: timing implied by the speed commands, flavours, validation, reduction."""

import math

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from mission_io.build import VehicleProfile, build_mission, reduce_waypoints
from uavplan.arduplane.mission import MAV_CMD
from uavplan.errors import MissionValidationError

TOL_TIME_REL = 0.01


def _implied_leg_times(mission):
    """Walk the items like an autopilot: each NAV_WAYPOINT is flown at the last commanded speed."""
    home_alt = mission.home.altitude_m
    speed, prev, times = None, None, []
    for it in mission.items:
        if it.command == MAV_CMD["DO_CHANGE_SPEED"]:
            speed = it.param2
        elif it.command == MAV_CMD["NAV_WAYPOINT"]:
            alt = it.altitude_m + (home_alt if it.frame == 3 else 0.0)
            if prev is not None:
                g = Geodesic.WGS84.Inverse(prev[0], prev[1], it.latitude_deg, it.longitude_deg)
                times.append(math.hypot(g["s12"], alt - prev[2]) / speed)
            prev = (it.latitude_deg, it.longitude_deg, alt)
    return np.array(times)


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
@pytest.mark.parametrize("altitude_mode", ["relative", "amsl"])
def test_speed_commands_reproduce_slot_times(default_result, flavour, altitude_mode):
    _, _, plan = default_result
    exp = build_mission(plan, flavour=flavour, altitude_mode=altitude_mode)
    times = _implied_leg_times(exp.mission)
    planned = np.diff(plan.times_s)
    assert times.shape == planned.shape
    np.testing.assert_allclose(times, planned, rtol=TOL_TIME_REL)
    assert np.max(np.abs(times / planned - 1)) < 1e-6  # in fact exact up to rounding


def test_structure_of_the_mission(default_result):
    _, _, plan = default_result
    exp = build_mission(plan)
    m = exp.mission
    cmds = [it.command for it in m.items]
    assert cmds[0] == MAV_CMD["NAV_TAKEOFF"]
    assert cmds[1] == MAV_CMD["DO_CHANGE_SPEED"] and cmds[2] == MAV_CMD["NAV_WAYPOINT"]
    assert cmds[-1] == MAV_CMD["NAV_RETURN_TO_LAUNCH"]
    assert cmds.count(MAV_CMD["NAV_WAYPOINT"]) == plan.pos_m.shape[0]
    assert cmds.count(MAV_CMD["DO_CHANGE_SPEED"]) == plan.pos_m.shape[0]
    for it in m.items:
        if it.command == MAV_CMD["DO_CHANGE_SPEED"]:
            assert (it.param1, it.param3, it.frame) == (0.0, -1.0, 2)
    wire = m.wire_items()
    assert wire[0].command == 16 and wire[0].frame == 0  # ArduPilot home at seq 0
    assert len(wire) == len(m.items) + 1
    px4 = build_mission(plan, flavour="px4").mission
    assert len(px4.wire_items()) == len(px4.items)
    # Waypoint positions are the plan's, converted with the scenario's frame.
    sc = plan.scenario
    frame = sc.frame
    wps = [it for it in m.items if it.command == 16]
    x, y, z = frame.geodetic_to_local(np.array([w.latitude_deg for w in wps]), np.array([w.longitude_deg for w in wps]),
                                      np.array([w.altitude_m for w in wps]) + m.home.altitude_m)
    np.testing.assert_allclose(np.column_stack([x, y, z]), plan.pos_m, atol=1e-3)
    # Planned arrival times keyed by wire seq; schedule keyed to the same seqs.
    assert [m.planned_time_s[s] for s in exp.waypoint_seqs] == list(plan.times_s)
    assert [r.seq for r in exp.schedule] == list(exp.waypoint_seqs)
    # the launch lead is the simulator's flight of takeoff and transit: about the distance over the
    # transit's true airspeed (the command is an equivalent airspeed; the climb is spread along it)
    from uavplan.arduplane.tecs import eas2tas
    from uavplan.model.vehicle import params_for

    v_tas = exp.mission.cruise_speed_m_s * eas2tas(params_for(sc), 0.5 * plan.pos_m[0, 2])
    assert 0.9 < exp.launch_lead_s * v_tas / exp.transit_distance_m < 1.1


def test_out_of_range_speed_is_refused_or_clamped(default_result):
    _, _, plan = default_result
    slow = VehicleProfile(airspeed_min_m_s=22.0, airspeed_max_m_s=30.0, transit_speed_m_s=25.0)
    with pytest.raises(MissionValidationError, match=r"leg \d+ .* outside the vehicle's \[22, 30\] m/s"):
        build_mission(plan, profile=slow)
    exp = build_mission(plan, profile=slow, speed_policy="clamp")
    assert exp.warnings and "clamped" in exp.warnings[0]
    assert np.all((exp.leg_speeds_m_s >= 22.0) & (exp.leg_speeds_m_s <= 30.0))
    with pytest.raises(MissionValidationError, match="transit_speed_m_s"):
        VehicleProfile(airspeed_min_m_s=10.0, airspeed_max_m_s=30.0, transit_speed_m_s=45.0)


def test_reduction_bounds_the_timed_position_error():
    rng = np.random.default_rng(3)
    t = np.arange(600.0)
    pos = np.column_stack([30.0 * t, 500 * np.sin(t / 50.0), 2600 + 0 * t]) + rng.normal(0, 2, (600, 3))
    for tol in (5.0, 50.0, 200.0):
        keep, worst = reduce_waypoints(pos, t, tol)
        assert keep[0] == 0 and keep[-1] == 599 and np.all(np.diff(keep) > 0)
        # Independent check: position at every planned time when flying the kept legs at constant speed.
        for i, j in zip(keep[:-1], keep[1:]):
            k = np.arange(i, j + 1)
            interp = pos[i] + ((t[k] - t[i]) / (t[j] - t[i]))[:, None] * (pos[j] - pos[i])
            assert np.max(np.linalg.norm(pos[k] - interp, axis=1)) <= tol + 1e-9
        assert worst <= tol
    assert len(reduce_waypoints(pos, t, 200.0)[0]) < len(reduce_waypoints(pos, t, 5.0)[0]) < 600


def test_reduced_export_keeps_timing(default_result):
    _, _, plan = default_result
    exp = build_mission(plan, reduce_tolerance_m=800.0)
    assert len(exp.waypoints_geo) < plan.pos_m.shape[0]
    times = _implied_leg_times(exp.mission)
    np.testing.assert_allclose(times, np.diff(plan.times_s[exp.waypoint_slots]), rtol=TOL_TIME_REL)
    # Every slot has a schedule row; rows of dropped slots point at the last kept waypoint.
    assert len(exp.schedule) == plan.pos_m.shape[0]
    assert all(r.seq in set(exp.waypoint_seqs) for r in exp.schedule)


def test_bad_export_options(default_result):
    _, _, plan = default_result
    with pytest.raises(MissionValidationError, match="frame"):
        build_mission(plan, altitude_mode="agl")
    with pytest.raises(MissionValidationError, match="reduce-tolerance"):
        build_mission(plan, reduce_tolerance_m=-1.0)


def test_speed_lead_compensates_a_first_order_speed_loop():
    from mission_io.build import lead_speeds

    t = np.arange(0.0, 101.0, 10.0)
    v = 20.0 + 0.1 * 0.5 * (t[:-1] + t[1:])  # leg speeds ramping at 0.1 m/s^2
    u = lead_speeds(v, t, 5.0, 10.0, 60.0)
    np.testing.assert_allclose(u, v + 5.0 * 0.1)  # u = v + tau dv/dt
    np.testing.assert_allclose(lead_speeds(v, t, 5.0, 10.0, 21.0), np.minimum(v + 0.5, 21.0))


def test_speed_lead_in_the_export(default_result):
    _, _, plan = default_result
    plain = build_mission(plan)
    led = build_mission(plan, profile=VehicleProfile.from_plan(plan, speed_lead_s=5.0))
    sp = [it.param2 for it in plain.mission.items if it.command == MAV_CMD["DO_CHANGE_SPEED"]]
    sl = [it.param2 for it in led.mission.items if it.command == MAV_CMD["DO_CHANGE_SPEED"]]
    assert sp[0] == sl[0]  # the transit speed is not led
    assert sp[1:] != sl[1:] and all(10.0 <= s <= 60.0 for s in sl)


@pytest.mark.slow
def test_timed_leg_commands_stay_inside_the_scenario_speed_band(tmp_path):
    """A slow ship with short slots (the small-UAV example: 21 slots of 15 s, protected users 1.2 km
    away): the exporter used to command a leg below the plan's speed floor to win back the second a
    deceleration lost (13.0 m/s EAS, 13.5 m/s true, floor 14), and the check failed the plan on its own
    airspeed band.  Every timed leg's command, as true airspeed at the leg's altitude, is inside
    [speed_min_m_s, speed_max_m_s]; the check PASSes."""
    import json
    from pathlib import Path

    from mission_io.vehicle_io import read_mission_file
    from uavplan.app.cli import main
    from uavplan.arduplane.tecs import eas2tas
    from uavplan.model.scenario import load_scenario, scenario_to_toml
    from uavplan.model.vehicle import params_for

    example = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
    sc = load_scenario(example).replace(**{"time.slots": 21, "time.slot_s": 15.0, "satellite_users.offset_m": 1200.0,
                                           "ship.start_m": [3000.0, 500.0, 5.0],
                                           "ship.end_m": [3000.0 + 2816.0, 500.0 + 1408.0, 5.0]})
    path = tmp_path / "slow.toml"
    path.write_text(scenario_to_toml(sc))
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 0
    mission = read_mission_file(tmp_path / "out" / "mission.plan")
    params = params_for(sc)
    items = mission.items
    home_alt = mission.home.altitude_m
    timed = {int(r.split(",")[1]) for r in (tmp_path / "out" / "power_schedule.csv").read_text().splitlines()[1:]}
    seq_of = {i + mission.seq_offset: it for i, it in enumerate(items)}
    tas = []
    for seq, it in seq_of.items():
        nxt = seq_of.get(seq + 1)
        prev_wp = seq_of.get(seq - 1)
        if it.command == MAV_CMD["DO_CHANGE_SPEED"] and nxt is not None and seq + 1 in timed and seq - 1 in timed:
            mid = home_alt + 0.5 * (prev_wp.altitude_m + nxt.altitude_m)
            tas.append(it.param2 * eas2tas(params, mid, sc.weather.air()))
    assert len(tas) == sc.time.slots
    assert min(tas) >= sc.uav.speed_min_m_s - 1e-6 and max(tas) <= sc.uav.speed_max_m_s + 1e-6, (min(tas), max(tas))
    assert json.loads((tmp_path / "out" / "check.json").read_text())["verdict"] == "PASS"
