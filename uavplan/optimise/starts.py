"""Kinematically feasible trajectories to start the alternation from.

A start is a :class:`Trajectory` that satisfies the discretised kinematics exactly
(``v_{t+1} = v_t + a_t*dt``, ``c_{t+1} = c_t + v_t*dt + a_t*dt^2/2``) and the speed,
acceleration and altitude limits.  The family used here is the paper's: a *blend* that
keeps the UAV, at ``z_min``, a fixed fraction f of the way from the TBS to the ship
(``f = 1/2`` is the paper's ``[x_i/2, y_i, z_min]`` for a TBS at the origin; ``f = 1`` is
the fly-over).  A blend moves at f times the ship's velocity; when that is outside
``[v_min, v_max]`` (a slow or stationary ship), the blend is replaced by the nearest
feasible trajectory (a small SOCP) around a circling reference.
"""

from __future__ import annotations

import numpy as np

from uavplan.errors import SolverError
from uavplan.model.channel import LinkModel
from uavplan.model.kinematics import Trajectory, kinematic_residuals
from uavplan.optimise._cvxpy import cp
from uavplan.optimise.conic import USABLE, solve_problem

__all__ = ["Trajectory", "blend_start", "balanced_blend", "kinematic_residuals"]


def _ship_velocity_m_s(model: LinkModel) -> np.ndarray:
    return (model.ship_m[-1] - model.ship_m[0]) / ((model.slots - 1) * model.slot_s)


def blend_start(model: LinkModel, fraction: float, *, solver_opts: dict) -> Trajectory:
    """The start ``c_t = tbs + f*(ship_t - tbs)`` horizontally, at ``z_min``, made feasible."""
    n = model.slots
    pos = model.tbs_m + fraction * (model.ship_m - model.tbs_m)
    pos[:, 2] = model.altitude_min_m
    vel = np.tile(fraction * _ship_velocity_m_s(model), (n, 1))
    vel[:, 2] = 0.0
    traj = Trajectory(pos_m=pos, vel_m_s=vel, acc_m_s2=np.zeros((n - 1, 3)))
    if max(kinematic_residuals(model, traj).values()) <= 0.0:
        return traj
    return _project(model, traj, solver_opts=solver_opts)


def _circling_reference(model: LinkModel, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Reference positions/velocities circling around ``traj`` at a feasible speed."""
    n = model.slots
    speed = min(1.25 * model.speed_min_m_s, 0.5 * (model.speed_min_m_s + model.speed_max_m_s))
    # Turn radius for which the centripetal acceleration is half the limit.
    radius_m = speed ** 2 / (0.5 * model.accel_max_m_s2)
    omega = speed / radius_m
    theta = omega * np.arange(n) * model.slot_s
    pos = traj.pos_m.copy()
    pos[:, 0] += radius_m * np.cos(theta)
    pos[:, 1] += radius_m * np.sin(theta)
    vel = traj.vel_m_s.copy()
    vel[:, 0] += -speed * np.sin(theta)
    vel[:, 1] += speed * np.cos(theta)
    return pos, vel


def _project(model: LinkModel, traj: Trajectory, *, solver_opts: dict) -> Trajectory:
    """The feasible trajectory nearest to ``traj`` (least squares, one SOCP)."""
    n = model.slots
    dt = model.slot_s
    ref_pos, ref_vel = traj.pos_m, traj.vel_m_s
    speed = np.linalg.norm(ref_vel, axis=1)
    if np.min(speed) < model.speed_min_m_s:
        ref_pos, ref_vel = _circling_reference(model, traj)
        speed = np.linalg.norm(ref_vel, axis=1)
    direction = ref_vel / speed[:, None]
    km = 1000.0
    c = cp.Variable((n, 3))
    v = cp.Variable((n, 3))
    a = cp.Variable((n - 1, 3))
    cons = [
        c[1:] == c[:-1] + v[:-1] * (dt / km) + a * (0.5 * dt * dt / km),
        v[1:] == v[:-1] + a * dt,
        cp.SOC(np.full(n, model.speed_max_m_s), v, axis=1),
        cp.SOC(np.full(n - 1, model.accel_max_m_s2), a, axis=1),
        cp.sum(cp.multiply(direction, v), axis=1) >= model.speed_min_m_s,
        c[:, 2] >= model.altitude_min_m / km,
        c[:, 2] <= model.altitude_max_m / km,
    ]
    if model.speed_between_slots:
        mid = ref_vel[:-1] + 0.5 * (ref_vel[1:] - ref_vel[:-1])
        mid_dir = mid / np.maximum(np.linalg.norm(mid, axis=1), 1e-12)[:, None]
        cons.append(cp.sum(cp.multiply(mid_dir, v[:-1] + 0.5 * a * dt), axis=1) >= model.speed_min_m_s)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(c - ref_pos / km)), cons)
    status = solve_problem(prob, solver_opts)
    if status not in USABLE or c.value is None:
        raise SolverError(f"could not build a kinematically feasible start trajectory (status {status})")
    return Trajectory(pos_m=c.value * km, vel_m_s=v.value, acc_m_s2=a.value)


def balanced_blend(model: LinkModel) -> float:
    """Blend fraction at which access and backhaul SNR balance on average (TBS backhaul).

    Per slot, the point on the TBS->ship segment (at z_min) where the access SNR with the
    average affordable power ``min(P_max, E0/(T*dt))`` equals the backhaul SNR is found by
    bisection; the start uses the mean fraction.  Returns 1 for a satellite backhaul.
    """
    if model.backhaul_kind != "tbs":
        return 1.0
    power_w = min(model.max_power_w, model.energy_budget_j / (model.slots * model.slot_s))
    lo = np.zeros(model.slots)
    hi = np.ones(model.slots)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        pos = model.tbs_m + mid[:, None] * (model.ship_m - model.tbs_m)
        pos[:, 2] = model.altitude_min_m
        access = power_w * model.access_gain(pos)
        backhaul = model.backhaul_snr(pos)
        go_further = access < backhaul  # access link is the weaker one: move towards the ship
        lo = np.where(go_further, mid, lo)
        hi = np.where(go_further, hi, mid)
    return float(np.mean(0.5 * (lo + hi)))
