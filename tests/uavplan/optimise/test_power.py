"""Closed-form power step against two independent LP solvers (HiGHS via scipy, Clarabel via cvxpy)."""

import numpy as np
import pytest
from scipy.optimize import linprog

from uavplan.optimise.power import PowerLP, closed_form_power
from uavplan.optimise.solve import SOLVER_OPTS


def _lp_optimum(gain, cap_w, budget_w):
    """max Q s.t. Q <= g_t P_t, 0 <= P_t <= u_t, sum P <= budget   (variables [P, Q])."""
    n = gain.size
    c = np.zeros(n + 1)
    c[-1] = -1.0
    a_ub = np.zeros((n + 1, n + 1))
    a_ub[:n, :n] = -np.diag(gain)
    a_ub[:n, -1] = 1.0
    a_ub[n, :n] = 1.0
    b_ub = np.zeros(n + 1)
    b_ub[n] = budget_w
    bounds = [(0.0, u) for u in cap_w] + [(0.0, None)]
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    assert res.status == 0
    return -res.fun


def _instance(rng, n):
    gain = 10 ** rng.uniform(1, 4, n)
    caps = {"max": np.full(n, 10 ** rng.uniform(-1, 1)), "backhaul": 10 ** rng.uniform(-1, 1, n),
            "interference": 10 ** rng.uniform(-1, 1, n)}
    return gain, caps


@pytest.mark.parametrize("seed", range(40))
def test_closed_form_equals_lp_optimum(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 40))
    gain, caps = _instance(rng, n)
    cap_w = np.minimum.reduce([caps["max"], caps["backhaul"], caps["interference"]])
    budget_w = rng.uniform(0.05, 1.2) * cap_w.sum()
    slot_s = 2.0
    alloc = closed_form_power(gain, caps, energy_budget_j=budget_w * slot_s, slot_s=slot_s)
    q_lp = _lp_optimum(gain, cap_w, budget_w)
    assert alloc.min_snr == pytest.approx(q_lp, rel=1e-9)
    # Certificate: feasible, attains the minimum, and is progressive filling.
    assert np.all(alloc.power_w >= 0) and np.all(alloc.power_w <= cap_w * (1 + 1e-12))
    assert alloc.power_w.sum() <= budget_w * (1 + 1e-12)
    np.testing.assert_allclose(alloc.snr, gain * alloc.power_w, rtol=1e-12)
    at_cap = np.isclose(alloc.power_w, cap_w, rtol=1e-10)
    at_level = np.isclose(alloc.snr, alloc.level, rtol=1e-10)
    assert np.all(at_cap | at_level)
    if np.isfinite(alloc.level):
        assert alloc.power_w.sum() == pytest.approx(budget_w, rel=1e-10)  # energy binds
        assert np.all(alloc.snr[~at_cap] <= alloc.level * (1 + 1e-12))


def test_energy_slack_gives_full_caps():
    gain = np.array([100.0, 200.0, 50.0])
    caps = {"max": np.full(3, 1.0), "backhaul": np.array([0.5, 2.0, 3.0]), "interference": np.full(3, 5.0)}
    alloc = closed_form_power(gain, caps, energy_budget_j=1e6, slot_s=1.0)
    np.testing.assert_allclose(alloc.power_w, [0.5, 1.0, 1.0])
    assert list(alloc.binding) == ["backhaul", "max", "max"]
    assert alloc.min_snr == pytest.approx(50.0)


def test_design_formula():
    # Q* = min(min_t g_t u_t, (E0/dt) / sum_t 1/g_t)   (docs/MODEL.md §3)
    rng = np.random.default_rng(99)
    for _ in range(50):
        gain, caps = _instance(rng, 12)
        cap_w = np.minimum.reduce(list(caps.values()))
        e0, dt = rng.uniform(0.1, 30.0), 3.0
        alloc = closed_form_power(gain, caps, energy_budget_j=e0, slot_s=dt)
        assert alloc.min_snr == pytest.approx(min(np.min(gain * cap_w), (e0 / dt) / np.sum(1 / gain)), rel=1e-12)


def test_paper_lp_matches_closed_form():
    rng = np.random.default_rng(5)
    gain, caps = _instance(rng, 10)
    cap_w = np.minimum.reduce(list(caps.values()))
    lp = PowerLP(10, energy_budget_j=0.5 * cap_w.sum() * 60, slot_s=60.0, solver_opts=SOLVER_OPTS)
    p = lp.solve(gain, caps)
    alloc = closed_form_power(gain, caps, energy_budget_j=0.5 * cap_w.sum() * 60, slot_s=60.0)
    assert np.min(gain * p) == pytest.approx(alloc.min_snr, rel=1e-6)
