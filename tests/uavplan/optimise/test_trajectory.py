"""Trajectory steps: the one-SOCP step equals the paper's bisection, and every step is a
convex *restriction* (its solution meets the original non-convex constraints)."""

import numpy as np
import pytest

from uavplan.model.channel import link_model
from uavplan.model.scenario import PRESETS
from uavplan.optimise.solve import SOLVER_OPTS, evaluate_power
from uavplan.optimise.starts import blend_start
from uavplan.optimise.trajectory import JointStep, TrajectoryStep

TOL_REL = 1e-6

SCENES = [
    {},
    {"channel.interference_limit_dbm": -40.0, "uav.energy_budget_j": 500.0, "uav.max_tx_power_dbm": 30.0},
    {"channel.interference_limit_dbm": -50.0, "uav.energy_budget_j": 2000.0},
    {"backhaul.kind": "satellite", "backhaul.satellite_snr_db": 25.0},
]


def _bisect(step, traj, power_w, upper, iters=60):
    lo, hi = 0.0, upper
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if step.solve_feasibility(traj, power_w, mid).ok:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("linearization", ["norm", "squared"])
@pytest.mark.parametrize("scene", SCENES[:3])
def test_minmax_socp_equals_bisection_over_feasibility(scene, linearization):
    model = link_model(PRESETS["paper"].replace(**scene))
    traj = blend_start(model, 0.5, solver_opts=SOLVER_OPTS)
    power_w = evaluate_power(model, traj).power_w
    fast = TrajectoryStep(model, mode="minmax", linearization=linearization, solver_opts=SOLVER_OPTS)
    paper = TrajectoryStep(model, mode="feasibility", linearization=linearization, solver_opts=SOLVER_OPTS)
    q_fast = fast.solve_minmax(traj, power_w).min_snr
    upper = float(np.min(power_w * model.access_coef * (model.altitude_min_m - 10.0) ** -model.exponent))
    q_bis = _bisect(paper, traj, power_w, upper)
    assert q_fast == pytest.approx(q_bis, rel=1e-5)


def _violations(model, pos, vel, acc, power_w):
    """Independent evaluation of the original constraints (eq. 22) at a trajectory and power."""
    dt = model.slot_s
    d_ai = np.linalg.norm(pos - model.ship_m, axis=1)
    d_sa = np.linalg.norm(pos - model.tbs_m, axis=1)
    d_aj = np.linalg.norm(pos[:, None, :] - model.satellite_m, axis=2)
    snr = power_w * model.access_coef * d_ai ** -model.exponent
    if model.backhaul_kind == "tbs":
        backhaul = model.backhaul_coef * d_sa ** -model.exponent
    else:
        backhaul = np.full(model.slots, model.satellite_backhaul_snr)
    interference = power_w[:, None] * model.interference_coef * d_aj ** -model.exponent
    speed = np.linalg.norm(vel, axis=1)
    # Chord speed of each leg = speed at the slot midpoint under constant acceleration.
    chord_speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / dt
    return {
        "v_chord": (1 - np.min(chord_speed) / model.speed_min_m_s) if model.speed_between_slots else -1.0,
        "backhaul": np.max(snr / backhaul) - 1,
        "interference": np.max(interference / model.interference_limit_w) - 1,
        "v_min": 1 - np.min(speed) / model.speed_min_m_s,
        "v_max": np.max(speed) / model.speed_max_m_s - 1,
        "a_max": np.max(np.linalg.norm(acc, axis=1)) / model.accel_max_m_s2 - 1,
        "z": max(1 - np.min(pos[:, 2]) / model.altitude_min_m, np.max(pos[:, 2]) / model.altitude_max_m - 1),
        "dyn_v": np.max(np.abs(vel[1:] - vel[:-1] - acc * dt)) / model.speed_max_m_s,
        "dyn_c": np.max(np.abs(pos[1:] - pos[:-1] - vel[:-1] * dt - 0.5 * acc * dt * dt)) / (model.speed_max_m_s * dt),
        "energy": np.sum(power_w) * dt / model.energy_budget_j - 1,
        "power": np.max(power_w) / model.max_power_w - 1,
    }


@pytest.mark.parametrize("scene", SCENES)
@pytest.mark.parametrize("linearization", ["norm", "squared"])
def test_fixed_power_step_is_a_restriction(scene, linearization):
    model = link_model(PRESETS["paper"].replace(**scene))
    traj = blend_start(model, 0.75, solver_opts=SOLVER_OPTS)
    power_w = evaluate_power(model, traj).power_w
    step = TrajectoryStep(model, mode="minmax", linearization=linearization, solver_opts=SOLVER_OPTS)
    out = step.solve_minmax(traj, power_w)
    assert out.ok
    viol = _violations(model, out.pos_m, out.vel_m_s, out.acc_m_s2, power_w)
    assert max(viol.values()) <= TOL_REL, viol
    # The step reaches the SNR target it reports, and never loses against its start.
    assert np.min(model.snr(out.pos_m, power_w)) >= out.min_snr * (1 - TOL_REL)
    assert out.min_snr >= np.min(model.snr(traj.pos_m, power_w)) * (1 - TOL_REL)


@pytest.mark.parametrize("scene", SCENES)
def test_joint_step_is_a_restriction_with_minimal_power(scene):
    model = link_model(PRESETS["paper"].replace(**scene))
    traj = blend_start(model, 0.5, solver_opts=SOLVER_OPTS)
    q0 = evaluate_power(model, traj).min_snr
    out = JointStep(model, solver_opts=SOLVER_OPTS).solve(traj, q0)
    assert out.ok
    assert out.min_snr >= q0 * (1 - TOL_REL)
    d_ai = np.linalg.norm(out.pos_m - model.ship_m, axis=1)
    minimal_power_w = out.min_snr * d_ai ** model.exponent / model.access_coef
    viol = _violations(model, out.pos_m, out.vel_m_s, out.acc_m_s2, minimal_power_w)
    assert max(viol.values()) <= TOL_REL, viol
