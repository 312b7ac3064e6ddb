"""Solvers: certificates (constraint residuals computed independently), baselines, the paper's
numbers, and agreement between the two methods."""

import numpy as np
import pytest

from uavplan.model.channel import link_model
from uavplan.model.rate import ergodic_rate
from uavplan.model.scenario import PRESETS
from uavplan.optimise.solve import solve_fast, solve_paper
from uavplan.units import lin_to_db

from .test_trajectory import _violations

TOL_REL = 1e-6
TOL_DB = 0.05
FIG3 = {"channel.interference_limit_dbm": -40.0, "uav.energy_budget_j": 500.0, "channel.rician_k": 30.0}


@pytest.fixture(scope="module")
def preset_plans():
    model = link_model(PRESETS["paper"])
    return (model, solve_fast(model), solve_paper(model),
            solve_fast(model, trajectory_step="fixed_power", single_start=True))


def _db(x):
    return float(lin_to_db(x))


def test_returned_plans_satisfy_every_constraint(preset_plans):
    model, *plans = preset_plans
    for plan in plans:
        b = plan.best
        viol = _violations(model, b.trajectory.pos_m, b.trajectory.vel_m_s, b.trajectory.acc_m_s2, b.power_w)
        assert max(viol.values()) <= TOL_REL, (plan.method, viol)
        assert np.all(b.power_w >= 0)


def test_fast_is_never_worse_than_a_baseline(preset_plans):
    _, fast, paper, _ = preset_plans
    for plan in (fast,):
        for name, base in plan.baselines.items():
            assert plan.best.min_snr >= base.min_snr * (1 - 1e-12), name
    assert _db(fast.best.min_snr) >= _db(paper.best.min_snr) - TOL_DB


def test_fixed_power_alternation_reproduces_the_paper(preset_plans):
    # Same alternation, same start: the one-SOCP step and the bisection give the same plan.
    _, _, paper, fixed = preset_plans
    assert fixed.best.name == paper.best.name
    assert _db(fixed.best.min_snr) == pytest.approx(_db(paper.best.min_snr), abs=TOL_DB)


def test_history_is_monotone(preset_plans):
    _, fast, _, fixed = preset_plans
    for plan in (fast, fixed):
        h = np.array(plan.best.history_min_snr)
        assert np.all(np.diff(h) > 0)


@pytest.mark.parametrize("pmax_dbm", [22.0, 36.0])
def test_paper_figure3_regime(pmax_dbm):
    # Seed paper Fig. 3: min ergodic rate about 9.3-9.8 bit/s/Hz for P_max 22..36 dBm (K = 30).
    model = link_model(PRESETS["paper"].replace(**FIG3, **{"uav.max_tx_power_dbm": pmax_dbm}))
    paper = solve_paper(model)
    fast = solve_fast(model)
    r_paper = float(ergodic_rate(paper.best.min_snr, 30.0))
    r_fast = float(ergodic_rate(fast.best.min_snr, 30.0))
    assert 9.2 <= r_paper <= 9.9
    assert r_fast >= r_paper - 1e-3
    assert 9.2 <= r_fast <= 10.1


def test_trajectory_only_baseline_uses_a_constant_power():
    model = link_model(PRESETS["paper"])
    plan = solve_fast(model, starts=1)
    p = plan.baselines["trajectory_only"].power_w
    assert np.ptp(p) == 0.0
    assert p[0] <= min(model.max_power_w, model.energy_budget_j / (model.slots * model.slot_s))


def test_satellite_backhaul_caps_the_snr():
    model = link_model(PRESETS["paper"].replace(**{"backhaul.kind": "satellite", "backhaul.satellite_snr_db": 18.5}))
    plan = solve_fast(model, starts=1)
    assert _db(plan.best.min_snr) == pytest.approx(18.5, abs=1e-6)


def _sweep_scenarios():
    from uavplan.app.paper_figures import all_sweep_points

    return all_sweep_points()


@pytest.mark.slow
@pytest.mark.parametrize("point", _sweep_scenarios(), ids=lambda p: ",".join(f"{k.split('.')[-1]}={v:g}"
                                                                             for k, v in p.items()))
def test_every_paper_sweep_point(point):
    # Bar: on every point of Figs. 3-6, fast >= fly-over and >= paper - 0.05 dB, and no returned
    # plan violates a constraint by more than 1e-6 relative (checked independently).
    scenario = PRESETS["paper"].replace(**point)
    model = link_model(scenario)
    blend = scenario.solver.initial_blend
    fast = solve_fast(model, initial_blend=blend)
    paper = solve_paper(model, initial_blend=blend)
    assert fast.best.min_snr >= fast.baselines["flyover"].min_snr * (1 - 1e-12)
    assert _db(fast.best.min_snr) >= _db(paper.best.min_snr) - TOL_DB
    for plan in (fast, paper):
        b = plan.best
        viol = _violations(model, b.trajectory.pos_m, b.trajectory.vel_m_s, b.trajectory.acc_m_s2, b.power_w)
        assert max(viol.values()) <= TOL_REL, (plan.method, viol)
