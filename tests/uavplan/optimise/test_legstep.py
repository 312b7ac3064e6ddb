"""The planner's SCA step written for Clarabel directly, held to the same program written in cvxpy.

The direct assembly (:class:`LegJointStep`) shares the cones of window points that several slots'
windows hold, keeps the altitude limits only outside the waypoints' hull and writes the energy
epigraph as a geometric-mean tower; the reference (:class:`LegJointStepCvxpy`) is the program one
constraint per (slot, window point) through cvxpy's own canonicalisation.  Both must find the same
optimum s from the same references, and the direct step's answer must satisfy every constraint of
the reference as cvxpy evaluates it, in still air and in a
wind, with a TBS and a satellite backhaul, for integer and fractional path-loss exponents, and at
1 s slots where one instant belongs to eleven windows.
"""

import math

import numpy as np
import pytest

from uavplan.arduplane.envelope import flight_envelope
from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for
from uavplan.optimise.flown import FlownRepresentation
from uavplan.optimise.flyable import evaluate_flown_power
from uavplan.optimise.legstep import LegJointStep, LegJointStepCvxpy, _Forms, _power_tower, _reference
from uavplan.optimise.solve import SOLVER_OPTS
from uavplan.optimise.waypoints import LEG_TOL, leg_residuals, waypoint_starts

SMALL = {"tbs.position_m": [0.0, 0.0, 30.0], "tbs.tx_power_dbm": 30.0, "uav.max_tx_power_dbm": 27.0,
         "uav.energy_budget_j": 120.0, "uav.speed_min_m_s": 14.0, "uav.speed_max_m_s": 26.0,
         "uav.altitude_min_m": 120.0, "uav.altitude_max_m": 400.0, "ship.start_m": [3000.0, 500.0, 5.0],
         "ship.end_m": [5400.0, 1700.0, 5.0], "satellite_users.offset_m": 1500.0, "channel.shadowing_std_db": 0.0,
         "channel.rician_k": 10.0, "channel.interference_limit_dbm": -60.0, "time.slots": 16, "time.slot_s": 20.0,
         "flight.params": {"AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "ROLL_LIMIT_DEG": 65.0, "NAVL1_PERIOD": 15.0,
                           "WP_RADIUS": 50.0}}

CASES = {
    "default": {},
    "one-second slots": {"time.slots": 120, "time.slot_s": 1.0},
    "satellite backhaul": {"backhaul.kind": "satellite", "backhaul.satellite_snr_db": 25.0},
    "exponent 2": {"channel.pathloss_exponent": 2.0},
    "exponent 2.5, tight energy": {"channel.pathloss_exponent": 2.5, "uav.energy_budget_j": 5.0e3},
    "exponent 2.01, tight energy": {"channel.pathloss_exponent": 2.01, "uav.energy_budget_j": 3.0e3},
    "small UAV, slow ship": SMALL,
    "small UAV in a wind": {**SMALL, "weather.wind_speed_m_s": 4.0, "weather.wind_from_deg": 250.0},
    "small UAV in a sheared wind": {**SMALL, "weather.layers": [
        {"alt_amsl_m": 0.0, "wind_speed_m_s": 2.0, "wind_from_deg": 200.0},
        {"alt_amsl_m": 500.0, "wind_speed_m_s": 9.0, "wind_from_deg": 260.0}]},
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_direct_assembly_finds_the_cvxpy_reference_optimum(case):
    sc = PRESETS["paper"].replace(**CASES[case])
    model = link_model(sc)
    env = flight_envelope(sc, params_for(sc))
    rep = FlownRepresentation(model, env)
    direct = LegJointStep(model, rep, solver_opts=SOLVER_OPTS)
    reference = LegJointStepCvxpy(model, rep, solver_opts=SOLVER_OPTS)
    starts = waypoint_starts(model, env, {0.5: "blend", 1.0: "fly-over"})[:2]
    assert starts
    for name, pos in starts:
        q = evaluate_flown_power(rep, pos).min_snr
        a, b = direct.solve(pos, q), reference.solve(pos, q)
        assert a.ok and b.ok, (name, a.status, b.status)
        assert a.s <= 1.0 + 1e-6                       # the reference is feasible with s = 1
        assert a.s == pytest.approx(b.s, rel=1e-6, abs=1e-7), name
        # the optimum's waypoints are not unique (only the worst slot binds): the direct step's answer must
        # satisfy every constraint of the reference program as cvxpy states it
        assert reference.violation(a.pos_m, a.s, a.worst_access_km) <= 1e-6, name
        assert max(leg_residuals(model, env, a.pos_m).values()) <= LEG_TOL
        # the exact robust bound scores both steps alike
        qa, qb = evaluate_flown_power(rep, a.pos_m).min_snr, evaluate_flown_power(rep, b.pos_m).min_snr
        assert qa == pytest.approx(qb, rel=1e-4), name


@pytest.mark.parametrize("case", ["default", "exponent 2", "exponent 2.5, tight energy", "exponent 2.01, tight energy"])
def test_the_energy_cone_binds_where_the_budget_does(case):
    """Where the energy budget limits the step, the direct step's D_k spend exactly the energy the restriction
    allows, sum_k w_k D_k^varsigma = 1 + varsigma (s - 1) (computed here with numpy's power): the tower is the
    power, not a looser bound."""
    sc = PRESETS["paper"].replace(**CASES[case])
    model = link_model(sc)
    env = flight_envelope(sc, params_for(sc))
    rep = FlownRepresentation(model, env)
    name, pos = waypoint_starts(model, env, {0.5: "blend"})[0]
    q = evaluate_flown_power(rep, pos).min_snr
    out = LegJointStep(model, rep, solver_opts=SOLVER_OPTS).solve(pos, q)
    assert out.ok
    weights = _reference(model, rep, _Forms.of(rep), pos, q).energy_w
    used = float(np.sum(weights * out.worst_access_km ** model.exponent))
    assert used == pytest.approx(1.0 + model.exponent * (out.s - 1.0), rel=1e-5)


@pytest.mark.parametrize("exponent", [1.5, 2.0, 2.01, 2.5, 3.0, 3.7, 4.25])
def test_the_power_tower_is_the_power(exponent):
    """e >= D^(p/q) from the tower's nodes, evaluated bottom-up with u = sqrt(v w) at every node: the root's
    geometric mean equals D exactly when e = D^(p/q) (checked against math.pow, not the tower itself)."""
    frac, nodes = _power_tower(exponent)
    assert float(frac) == pytest.approx(exponent, rel=1e-9)
    for d in (0.3, 1.0, 7.5):
        e = d ** float(frac)
        val = {"e": e, "one": 1.0, "D": d}
        for i, (left, right) in enumerate(nodes):
            val[i] = math.sqrt(val[left] * val[right])
        assert val[len(nodes) - 1] == pytest.approx(d, rel=1e-12)
        val["e"] = 0.99 * e                             # less than D^(p/q): the root falls short of D
        for i, (left, right) in enumerate(nodes):
            val[i] = math.sqrt(val[left] * val[right])
        assert val[len(nodes) - 1] < d


def test_runs_side_by_side_give_the_plan_of_runs_one_after_the_other(monkeypatch):
    """The SCA runs from several starts share the cores as threads; the plan is the same, to the bit, as when
    they run one after the other (UAVPLAN_WORKERS=1)."""
    from uavplan.optimise.flyable import solve_flyable

    sc = PRESETS["paper"].replace(**SMALL)
    model = link_model(sc)
    env = flight_envelope(sc, params_for(sc))
    plans = {}
    for n in ("1", "2"):
        monkeypatch.setenv("UAVPLAN_WORKERS", n)
        plans[n] = solve_flyable(model, env, max_iterations=4, starts=2)
    assert plans["1"].best.min_snr == plans["2"].best.min_snr
    assert np.array_equal(plans["1"].best.trajectory.pos_m, plans["2"].best.trajectory.pos_m)
    assert plans["1"].solver_calls == plans["2"].solver_calls
    assert [r.min_snr for r in plans["1"].runs] == [r.min_snr for r in plans["2"].runs]

