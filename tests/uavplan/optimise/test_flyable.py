"""The autopilot flight model's solver and its exported mission.

Certificates, not "it ran": every returned plan satisfies the leg limits and the robust
constraints (recomputed here from the waypoints); the SCA is monotone; the linearised step is
exact at its reference; the mission's structure is what ArduPlane needs (lead-in on the first
leg's line, T + 1 timed waypoints with EAS commands, lead-out, RTL), and MAVSDK's and pymavlink's
parsers read it.
"""

import numpy as np
import pytest

from mission_io.build import build_mission
from uavplan.arduplane.envelope import flight_envelope
from uavplan.arduplane.mission import MAV_CMD
from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for
from uavplan.optimise.flown import FlownRepresentation
from uavplan.optimise.flyable import evaluate_flown_power, solve_flyable
from uavplan.optimise.legstep import LegJointStep
from uavplan.optimise.solve import SOLVER_OPTS
from uavplan.optimise.waypoints import LEG_TOL, leg_residuals, waypoint_starts

TOL = 1e-6


def _small(**changes):
    """A small, slow-ship scenario (the ship slower than the UAV's minimum speed)."""
    base = PRESETS["paper"].replace(**{
        "tbs.position_m": [0.0, 0.0, 30.0], "tbs.tx_power_dbm": 30.0, "uav.max_tx_power_dbm": 27.0,
        "uav.energy_budget_j": 120.0, "uav.speed_min_m_s": 14.0, "uav.speed_max_m_s": 26.0,
        "uav.altitude_min_m": 120.0, "uav.altitude_max_m": 400.0, "ship.start_m": [3000.0, 500.0, 5.0],
        "ship.end_m": [5400.0, 1700.0, 5.0], "satellite_users.offset_m": 1500.0, "channel.shadowing_std_db": 0.0,
        "channel.rician_k": 10.0, "channel.interference_limit_dbm": -60.0, "time.slots": 16, "time.slot_s": 20.0,
        "flight.params": {"AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "ROLL_LIMIT_DEG": 65.0, "NAVL1_PERIOD": 15.0,
                          "WP_RADIUS": 50.0}})
    return base.replace(**changes) if changes else base


@pytest.fixture(scope="module")
def small_plan():
    sc = _small()
    model = link_model(sc)
    env = flight_envelope(sc, params_for(sc))
    return sc, model, env, solve_flyable(model, env, max_iterations=30)


def test_plan_satisfies_every_limit_and_the_robust_constraints(small_plan):
    sc, model, env, plan = small_plan
    best = plan.best
    pos = best.trajectory.pos_m
    assert pos.shape == (model.slots + 1, 3)
    assert max(leg_residuals(model, env, pos).values()) <= LEG_TOL
    rep = plan.representation
    p = best.power_w
    assert np.all(p >= 0) and np.all(p <= model.max_power_w * (1 + TOL))
    assert np.sum(p) * model.slot_s <= model.energy_budget_j * (1 + TOL)
    assert np.max(rep.worst_interference_w(pos, p)) <= model.interference_limit_w * (1 + TOL)
    snr = np.minimum(p * model.access_coef * rep.access_distance_m(pos) ** -model.exponent, rep.backhaul_snr(pos))
    assert np.min(snr) == pytest.approx(best.min_snr, rel=1e-9)
    # the guarantee is below the per-sample value: it covers the whole slot, +-tau and eps
    sample = p * model.access_gain(pos[:-1])
    assert best.min_snr <= np.min(sample)


def test_sca_is_monotone_and_beats_its_starts(small_plan):
    _, _, _, plan = small_plan
    for run in plan.runs:
        h = np.array(run.history_min_snr)
        assert np.all(np.diff(h) >= 0)
    assert plan.best.min_snr >= max(r.history_min_snr[0] for r in plan.runs)
    assert plan.best.min_snr > plan.baselines["power_only"].min_snr
    assert plan.best.iterations >= 1


def test_linearised_step_is_exact_at_its_reference(small_plan):
    """From a flyable reference the step's problem is feasible with s = 1, so s <= 1 (never loses)."""
    sc, model, env, plan = small_plan
    rep = FlownRepresentation(model, env)
    step = LegJointStep(model, rep, solver_opts=SOLVER_OPTS)
    for name, pos in waypoint_starts(model, env, {0.5: "blend", 0.75: "blend"})[:2]:
        q = evaluate_flown_power(rep, pos).min_snr
        out = step.solve(pos, q)
        assert out.ok, out.status
        assert out.s <= 1.0 + 1e-6, name
        assert max(leg_residuals(model, env, out.pos_m).values()) <= 1e-5


def test_starts_are_flyable_even_for_a_slow_ship(small_plan):
    sc, model, env, _ = small_plan
    starts = waypoint_starts(model, env, {1.0: "fly-over", 0.5: "blend"})
    assert starts  # orbits: the ship (9 m/s) is slower than the slowest leg (14 m/s)
    for name, pos in starts:
        assert max(leg_residuals(model, env, pos).values()) <= LEG_TOL, name
        assert "orbit" in name or "weave" in name


def test_the_weave_keeps_up_with_a_slow_ship(small_plan):
    """S-turns along the ship's track at a constant airspeed inside the band: every waypoint turns by no
    more than the limit, and the weave's mean velocity over its whole periods is the ship's (9 m/s, slower
    than the 14 m/s floor) — computed here from the waypoints, against the ship's own track."""
    sc, model, env, _ = small_plan
    weave = dict(waypoint_starts(model, env, {}))["weave along the ship's track"]
    assert max(leg_residuals(model, env, weave).values()) <= LEG_TOL
    legs = np.diff(weave[:, :2], axis=0)
    speed = np.linalg.norm(legs, axis=1) / model.slot_s
    assert np.ptp(speed) < 1e-9 and env.speed_min_m_s - 1e-9 <= speed[0] <= env.speed_max_m_s
    heading = np.unwrap(np.arctan2(legs[:, 1], legs[:, 0]))
    turns = np.abs(np.diff(heading))
    period = next(p for p in range(2, len(heading)) if np.allclose(heading[p:], heading[:-p]))   # it repeats
    ship_v = (model.ship_m[-1] - model.ship_m[0])[:2] / ((model.slots - 1) * model.slot_s)
    whole = (len(legs) // period) * period
    mean_v = (weave[whole, :2] - weave[0, :2]) / (whole * model.slot_s)
    assert np.linalg.norm(mean_v - ship_v) < 0.02 * np.linalg.norm(ship_v), (mean_v, ship_v)
    assert np.max(turns) <= np.radians(env.turn_max_deg)


def test_the_operators_loop_follows_the_ship_low_and_the_plan_beats_it(small_plan):
    """The operator's baseline: a flyable loop at the lowest allowed altitude whose centre keeps up with
    the ship (the ship at 9 m/s is slower than the 14 m/s floor), scored with the plan's guarantee
    (recomputed here from its waypoints); the plan is at least as good."""
    sc, model, env, plan = small_plan
    loop = plan.baselines["operator_loop"]
    pos = loop.trajectory.pos_m
    assert max(leg_residuals(model, env, pos).values()) <= LEG_TOL
    assert np.allclose(pos[:, 2], model.altitude_min_m + env.altitude_margin_m)
    t = np.arange(model.slots + 1) * model.slot_s
    ship = model.ship_m[0] + (model.ship_m[-1] - model.ship_m[0]) / ((model.slots - 1) * model.slot_s) * t[:, None]
    # around the ship: the waypoints' mean within the loop's own size of the ship's mean, and the first and
    # second half's means move the way the ship does
    size = np.max(np.linalg.norm(pos[:, :2] - pos[:, :2].mean(axis=0), axis=1))
    assert np.linalg.norm(pos[:, :2].mean(axis=0) - ship[:, :2].mean(axis=0)) < size
    h = len(t) // 2
    moved = pos[h:, :2].mean(axis=0) - pos[:h, :2].mean(axis=0)
    ship_moved = ship[h:, :2].mean(axis=0) - ship[:h, :2].mean(axis=0)
    assert np.dot(moved, ship_moved) > 0.0
    assert evaluate_flown_power(plan.representation, pos).min_snr == pytest.approx(loop.min_snr, rel=1e-12)
    assert plan.best.min_snr >= loop.min_snr


def test_an_impossible_speed_range_exits_3():
    from uavplan.errors import InfeasibleError
    from uavplan.optimise.planner import plan_scenario

    sc = _small(**{"uav.speed_min_m_s": 29.5, "uav.speed_max_m_s": 30.0})  # above AIRSPEED_MAX - headroom
    with pytest.raises(InfeasibleError, match="AIRSPEED"):
        plan_scenario(sc)


def test_exported_mission_structure(flyable_result):
    _, doc, plan = flyable_result
    exp = build_mission(plan, flavour="ardupilot")
    items = exp.mission.wire_items()
    cmds = [it.command for it in items]
    n = plan.scenario.time.slots
    assert cmds[1] == MAV_CMD["NAV_TAKEOFF"] and cmds[2] == MAV_CMD["DO_CHANGE_SPEED"]
    assert cmds[3] == MAV_CMD["NAV_WAYPOINT"]                      # lead-in
    assert cmds[-1] == MAV_CMD["NAV_RETURN_TO_LAUNCH"] and cmds[-2] == MAV_CMD["NAV_WAYPOINT"]  # lead-out
    assert len(exp.waypoint_seqs) == n + 1
    assert [cmds[s - 1] for s in exp.waypoint_seqs[1:]] == [MAV_CMD["DO_CHANGE_SPEED"]] * n
    # the lead-in lies on the first leg's line, before c_0

    sc = plan.scenario
    frame = sc.frame
    lead = np.array(frame.geodetic_to_local(items[3].latitude_deg, items[3].longitude_deg, 0.0))[:2]
    c0, c1 = plan.waypoints_m[0, :2], plan.waypoints_m[1, :2]
    u = (c1 - c0) / np.linalg.norm(c1 - c0)
    rel = lead - c0
    assert abs(rel[0] * u[1] - rel[1] * u[0]) < 1.0 and rel @ u < -100.0
    # commands are equivalent airspeeds inside the vehicle's range; schedule has the end row at T*dt, 0 W
    speeds = [it.param2 for it in items if it.command == MAV_CMD["DO_CHANGE_SPEED"]]
    assert all(plan.params.AIRSPEED_MIN <= v <= plan.params.AIRSPEED_MAX for v in speeds)
    assert [r.t_s for r in exp.schedule] == [k * sc.time.slot_s for k in range(n + 1)]
    assert exp.schedule[-1].power_w == 0.0
    assert exp.launch_lead_s > 0
    with pytest.raises(Exception, match="thinning"):
        build_mission(plan, reduce_tolerance_m=10.0)


def test_exported_flyable_mission_is_read_by_mavsdk_and_pymavlink(flyable_result, tmp_path, mavsdk_mission_raw):
    from pymavlink import mavwp

    from mission_io.qgc_plan import write_qgc_plan
    from mission_io.wpl import write_wpl

    _, _, plan = flyable_result
    exp = build_mission(plan, flavour="ardupilot")
    (tmp_path / "m.plan").write_text(write_qgc_plan(exp.mission))
    (tmp_path / "m.waypoints").write_text(write_wpl(exp.mission))
    data = mavsdk_mission_raw.import_qgroundcontrol_mission(str(tmp_path / "m.plan"))
    assert len(data.mission_items) == len(exp.mission.items)  # home is the plan's plannedHomePosition
    assert [i.command for i in data.mission_items] == [it.command for it in exp.mission.items]
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "m.waypoints")) == len(exp.mission.wire_items())
