"""Leg timing, the atmosphere, the planner's envelope and its position margin, against references.

* EAS -> TAS against the ICAO standard atmosphere's published density ratios;
* the exporter's speed commands against the simulator itself flying them (an independent
  integration: 50 Hz aircraft with L1 guidance vs the 10 Hz straight-leg timing model);
* the position margin eps against an exported plan flown by the simulator: every flown
  position within eps of where the plan puts the UAV within +-tau.
"""

import math

import numpy as np
import pytest

from mission_io.export import make_export
from uavplan.arduplane.envelope import EAS_FLOOR_FACTOR, SPEED_CHANGE_FRACTION, flight_envelope
from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.mission import Mission, MissionItem, home_item
from uavplan.arduplane.tecs import G_M_S2, eas2tas
from uavplan.arduplane.timing import leg_speed_commands, settled_tas_m_s, time_to_waypoint_s
from uavplan.frames import LocalFrame
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import AutopilotParams, params_for
from uavplan.optimise.flown import ship_position_at

# ICAO standard atmosphere: density ratio sigma at 0, 1000, 3000, 5000 m
ISA_SIGMA = {0.0: 1.0, 1000.0: 0.9075, 3000.0: 0.7422, 5000.0: 0.6009}


@pytest.mark.parametrize("alt_m", sorted(ISA_SIGMA))
def test_eas2tas_is_the_standard_atmosphere(alt_m):
    p = AutopilotParams(PERF_ARSPD_EAS2TAS=0.0, PERF_ARSPD_RATIO=2.0)
    assert eas2tas(p, alt_m) == pytest.approx(1.0 / math.sqrt(ISA_SIGMA[alt_m]), rel=2e-3)


def test_speed_commands_make_every_leg_on_time_in_the_simulator():
    p = AutopilotParams(AIRSPEED_MIN=12.0, AIRSPEED_MAX=30.0, AIRSPEED_CRUISE=18.0, WP_RADIUS=0.0)
    frame = LocalFrame(36.0, 120.9, 0.0)
    z = 500.0
    # straight legs (no turns), leg speeds stepping up and down by up to 2 m/s (what TECS's ramp
    # completes in half a slot), 15 s each
    speeds = np.array([18.0, 20.0, 22.0, 20.5, 18.5, 17.0, 19.0])
    lengths = speeds * 15.0
    x = np.concatenate([[0.0], np.cumsum(lengths)])
    alts = np.full(len(x), z)
    cmds, errors = leg_speed_commands(p, lengths, np.full(len(lengths), 15.0), alts,
                                      start_tas_m_s=settled_tas_m_s(p, speeds[0] / eas2tas(p, z), z))
    assert np.max(np.abs(errors)) < 0.01
    # the commands differ from the plain leg speeds: they compensate TECS's ramp
    assert np.max(np.abs(cmds * eas2tas(p, z) - speeds)) > 0.2
    items = [MissionItem(command=178, frame=2, param1=0.0, param2=float(speeds[0] / eas2tas(p, z)), param3=-1.0)]
    lead = -3000.0
    lat, lon, _ = frame.local_to_geodetic(lead, 0.0, 0.0)
    items.append(MissionItem(command=16, frame=0, latitude_deg=float(lat), longitude_deg=float(lon), altitude_m=z))
    for k, xi in enumerate(x):
        if k > 0:
            items.append(MissionItem(command=178, frame=2, param1=0.0, param2=float(cmds[k - 1]), param3=-1.0))
        lat, lon, _ = frame.local_to_geodetic(xi, 0.0, 0.0)
        items.append(MissionItem(command=16, frame=0, latitude_deg=float(lat), longitude_deg=float(lon), altitude_m=z))
    hl, hn, _ = frame.local_to_geodetic(lead - 2000.0, 0.0, 0.0)
    mission = Mission(items=tuple(items), home=home_item(float(hl), float(hn), z), flavour="px4")
    p_air = AutopilotParams(**{**p.as_dict(), "AIRSPEED_CRUISE": float(speeds[0] / eas2tas(p, z))})
    track = fly_mission(mission, frame, p_air)
    wps = sorted((w for w in track.waypoints if w.seq >= 2), key=lambda w: w.seq)
    arrivals = np.array([w.arrival_t_s for w in wps])
    legs = np.diff(arrivals)
    assert legs == pytest.approx(np.full(len(lengths), 15.0), abs=0.15)


def test_envelope_from_the_parameters():
    sc = PRESETS["paper"]
    p = params_for(sc, overrides={"AIRSPEED_MIN": 12.0, "AIRSPEED_MAX": 40.0})
    env = flight_envelope(sc, p)
    datum = sc.origin.alt_amsl_m
    # every command inside the airspeed range at any planned altitude, with a speed change to spare
    down = 0.5 * G_M_S2 * p.TECS_SINK_MIN / env.speed_max_m_s
    up = 0.5 * G_M_S2 * p.TECS_CLMB_MAX / env.speed_max_m_s
    change = SPEED_CHANGE_FRACTION * sc.time.slot_s * min(up, down)
    assert env.speed_change_m_s == pytest.approx(change, rel=0.02)
    from uavplan.arduplane.envelope import ON_TIME_HEADROOM_M_S, corner_cut_m

    floor = EAS_FLOOR_FACTOR * 12.0 * eas2tas(p, datum + sc.uav.altitude_max_m) + env.speed_change_m_s
    # plus the on-time controller's room to slow down; a leg's command may go below the floor by the corner the
    # autopilot cuts at the largest turn (its path is shorter than its chord), never below the vehicle's floor
    assert env.speed_min_m_s == pytest.approx(floor + ON_TIME_HEADROOM_M_S)
    vehicle_floor = EAS_FLOOR_FACTOR * 12.0 * eas2tas(p, datum + sc.uav.altitude_max_m)
    assert env.command_min_m_s == pytest.approx(
        max(vehicle_floor, floor - corner_cut_m(sc, p, floor, env.turn_max_deg) / sc.time.slot_s))
    assert env.speed_max_m_s == pytest.approx(40.0 * eas2tas(p, datum + sc.uav.altitude_min_m) - env.speed_change_m_s)
    assert env.timing_margin_s == pytest.approx(max(5.0, 0.1 * sc.time.slot_s))
    assert 1.0 < env.position_margin_m < 100.0
    # the bank limit caps the turn per waypoint: 10 deg of bank at 60 m/s turns 9.7 deg in half a 20 s slot
    tight = flight_envelope(sc.replace(**{"time.slots": 30, "time.slot_s": 20.0}),
                            params_for(sc, overrides={"ROLL_LIMIT_DEG": 10.0, "PERF_TURN_LOAD": 0.0}))
    assert tight.turn_max_deg == pytest.approx(
        math.degrees(G_M_S2 * math.sin(math.radians(10.0)) / tight.speed_max_m_s * 10.0))
    # an explicit margin is used as given
    fixed = flight_envelope(sc.replace(**{"flight.timing_margin_s": 2.0, "flight.position_margin_m": 7.5}), p)
    assert (fixed.timing_margin_s, fixed.position_margin_m) == (2.0, 7.5)


@pytest.mark.slow
def test_an_exported_plan_flies_within_the_position_margin(flyable_result):
    """The assumption behind the guarantee, on a real plan: the simulator's flight of the exported
    mission stays within eps of the representation (allowing +-tau of timing)."""
    _, doc, plan = flyable_result
    sc = plan.scenario
    params = plan.params
    exp = make_export(plan, params=params)
    frame = sc.frame
    track = fly_mission(exp.mission, frame, params, record_every=5)
    lead = time_to_waypoint_s(exp.mission, frame, params, int(exp.waypoint_seqs[0]))
    assert lead == pytest.approx(exp.launch_lead_s, abs=1e-9)
    env = doc["flight"]["envelope"]
    tau, eps = env["timing_margin_s"], env["position_margin_m"]
    wp = plan.waypoints_m
    dt = sc.time.slot_s
    service = (track.t_s - lead >= 0) & (track.t_s - lead <= sc.time.slots * dt)
    t = track.t_s[service] - lead
    flown = track.pos_local_m[service]
    fine_t = np.arange(-tau, sc.time.slots * dt + tau + 0.05, 0.1)
    u = fine_t / dt
    j = np.clip(np.floor(u).astype(int), 0, len(wp) - 2)
    fine = wp[j] + (u - j)[:, None] * (wp[j + 1] - wp[j])
    half = int(round(tau / 0.1))
    worst = 0.0
    for i in range(0, len(t), 3):
        c = int(round((t[i] + tau) / 0.1))
        worst = max(worst, float(np.min(np.linalg.norm(fine[max(0, c - half): c + half + 1] - flown[i], axis=1))))
    assert worst <= eps, (worst, eps)
    # and the ship the plan was made for is where the representation says
    assert ship_position_at(plan_model(sc), [0.0])[0] == pytest.approx(np.array(doc["slots"][0]["ship_m"]), abs=1e-3)


def plan_model(sc):
    from uavplan.model.channel import link_model

    return link_model(sc)
