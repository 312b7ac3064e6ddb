"""Trajectory step for a fixed power schedule: one SOCP (fast) or a feasibility SOCP (paper).

Variables (inside the solver, scaled): positions ``c`` (T, 3) in **km**, velocities ``v``
(T, 3) in m/s, accelerations ``a`` (T-1, 3) in m/s^2.  Constraints, all convex:

* kinematics, discretised exactly as eqs. 22i/22j with the Taylor residuals of eqs. 19/20
  set to zero: ``v_{t+1} = v_t + a_t*dt``, ``c_{t+1} = c_t + v_t*dt + a_t*dt^2/2``;
* ``||v_t|| <= v_max`` (22k), ``||a_t|| <= a_max`` (22c), ``z_min <= z_t <= z_max`` (22d);
* ``||v_t|| >= v_min`` (22b), linearised at the previous iterate (Lemma 1, eq. 14a) — also
  at each slot's midpoint when ``speed_between_slots`` is on (see :mod:`uavplan.model.kinematics`);
* backhaul (21a) with ``||c - c_i||`` linearised at the previous iterate (14b);
  a satellite backhaul instead keeps the UAV far enough from the ship (``d_ai >= rho``);
* interference (21c) with ``||c - c_j||`` linearised (14c): ``d_aj >= rho_j``;
* the SNR target (21b): ``||c_t - c_i,t|| <= (B_i,t*P_t/Q)^(1/varsigma)``.

Fast mode (docs/MODEL.md §3): with ``r = Q^(-1/varsigma)`` the target is
``||c_t - c_i,t|| <= (B_i,t*P_t)^(1/varsigma) * r``, linear in r, so the best trajectory for
fixed P is one SOCP "minimise r" — no bisection.  Paper mode: Q is fixed and the problem is
the feasibility SOCP of eq. 28, driven by the bisection of Table III.

Linearisations.  Every non-convex constraint has the form ``||x - p|| >= rho`` (or
``||x - p|| >= ||c - c_s||/sqrt(alpha)``).  ``"squared"`` uses the paper's tangent of
``||x - p||^2`` (Lemma 1); ``"norm"`` uses the tangent of ``||x - p||`` itself, i.e.
``u.(x - p)`` with u the unit vector at the previous iterate.  Both are global lower bounds
(convex restrictions) that are exact at the previous iterate, so every solution is feasible
for the original constraints; the norm tangent is the tighter of the two
(``u.(x-p) >= sqrt(f)`` with f the squared tangent, by ``(s - D)^2 >= 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavplan.model.channel import LinkModel
from uavplan.model.kinematics import Trajectory, midpoint_velocity_m_s
from uavplan.optimise._cvxpy import cp
from uavplan.optimise.conic import USABLE, solve_problem

__all__ = ["TrajectoryStep", "StepOutcome", "KM"]

KM = 1000.0
"""Metres per kilometre: solver positions are in km."""

DPP_MAX_SLOTS = 120
"""Above this many slots the fixed-power step is re-canonicalised each solve (``ignore_dpp``).

cvxpy's DPP compilation builds a parameter tensor whose restructuring grows roughly with
(variables x parameter entries); at T = 600 it costs about 3 s once, while a plain
re-canonicalisation costs about 15 ms per solve — so DPP pays only for small T (measured:
T = 100, first solve 53 ms then 20 ms per solve with DPP, 23 ms per solve without)."""

JOINT_DPP_MAX_SLOTS = 50
"""The same threshold for :class:`JointStep`, whose parameter tensor is larger (measured:
T = 60, first solve 143 ms then 23 ms with DPP, 36 ms per solve without; T = 20, 30 ms then
7 ms with DPP, 19 ms without)."""


@dataclass(frozen=True, kw_only=True)
class StepOutcome:
    """Outcome of one trajectory solve.

    status : str — cvxpy status
    ok : bool — a usable solution (optimal, or accurate-enough inaccurate) was returned
    trajectory : Trajectory or None
    min_snr : float — the SNR target reached by the step (linear; minmax and joint) or tested (paper)
    """

    status: str
    ok: bool
    trajectory: Trajectory | None = None
    min_snr: float = 0.0

    @property
    def pos_m(self):
        return self.trajectory.pos_m

    @property
    def vel_m_s(self):
        return self.trajectory.vel_m_s

    @property
    def acc_m_s2(self):
        return self.trajectory.acc_m_s2


def _unit_rows(vec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(vec, axis=-1)
    return vec / np.maximum(norm, 1e-12)[..., None], norm


class _KinematicProblem:
    """Variables, kinematic constraints and the v_min linearisation shared by every step.

    Positions are in km; velocity and acceleration in km per slot (per slot^2), so the
    dynamics have unit coefficients whatever dt is, which keeps the KKT system well
    conditioned.
    """

    dpp_max_slots = DPP_MAX_SLOTS

    def __init__(self, model: LinkModel, *, linearization: str, solver_opts: dict):
        if linearization not in ("norm", "squared"):
            raise ValueError(linearization)
        self.model = model
        self.linearization = linearization
        n = model.slots
        self._opts = dict(solver_opts, ignore_dpp=n > self.dpp_max_slots)
        self.solves = 0
        dt = model.slot_s
        self._vel_scale = dt / KM
        self._acc_scale = dt * dt / KM
        c = cp.Variable((n, 3), name="pos_km")
        v = cp.Variable((n, 3), name="vel_km_slot")
        a = cp.Variable((n - 1, 3), name="acc_km_slot2")
        self._c, self._v, self._a = c, v, a
        self.cons = [
            c[1:] == c[:-1] + v[:-1] + 0.5 * a,
            v[1:] == v[:-1] + a,
            cp.SOC(np.full(n, model.speed_max_m_s * self._vel_scale), v, axis=1),
            cp.SOC(np.full(n - 1, model.accel_max_m_s2 * self._acc_scale), a, axis=1),
            c[:, 2] >= model.altitude_min_m / KM,
            c[:, 2] <= model.altitude_max_m / KM,
        ]
        # ||v|| >= v_min, linearised: u . v >= rhs, at the samples and (optionally) the midpoints.
        self._vmin_dir = cp.Parameter((n, 3), name="vmin_dir")
        self._vmin_rhs = cp.Parameter(n, name="vmin_rhs")
        self.cons.append(cp.sum(cp.multiply(self._vmin_dir, v), axis=1) >= self._vmin_rhs)
        self._between = bool(model.speed_between_slots)
        if self._between:
            self._vmid_dir = cp.Parameter((n - 1, 3), name="vmid_dir")
            self._vmid_rhs = cp.Parameter(n - 1, name="vmid_rhs")
            v_mid = v[:-1] + 0.5 * a
            self.cons.append(cp.sum(cp.multiply(self._vmid_dir, v_mid), axis=1) >= self._vmid_rhs)

    def _speed_tangent(self, ref_vel_m_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Linear restriction ``u . v >= rhs`` of ``||v|| >= v_min`` at ``ref`` (rhs in km/slot)."""
        vmin = self.model.speed_min_m_s
        u, speed = _unit_rows(np.asarray(ref_vel_m_s, dtype=float))
        if self.linearization == "norm":
            rhs_m_s = np.full(len(speed), vmin)
        else:  # eq. 14a divided by 2|v^r|
            rhs_m_s = (vmin ** 2 + speed ** 2) / (2.0 * np.maximum(speed, 1e-12))
        return u, rhs_m_s * self._vel_scale

    def _set_kinematic_parameters(self, ref: Trajectory) -> None:
        self._vmin_dir.value, self._vmin_rhs.value = self._speed_tangent(ref.vel_m_s)
        if self._between:
            self._vmid_dir.value, self._vmid_rhs.value = self._speed_tangent(
                midpoint_velocity_m_s(ref, self.model.slot_s))

    def _run(self, prob: cp.Problem) -> str:
        self.solves += 1
        return solve_problem(prob, self._opts)

    def _trajectory(self) -> Trajectory:
        return Trajectory(pos_m=self._c.value * KM, vel_m_s=self._v.value / self._vel_scale,
                          acc_m_s2=self._a.value / self._acc_scale)


class TrajectoryStep(_KinematicProblem):
    """The trajectory subproblem for fixed power, built once as a parametrised (DPP) problem.

    Parameters
    ----------
    model : LinkModel
    mode : "minmax" (fast: minimise r) or "feasibility" (paper: eq. 28 at a given Q)
    linearization : "norm" or "squared" (see module docstring)
    solver_opts : dict — keyword arguments of ``cvxpy.Problem.solve``
    """

    def __init__(self, model: LinkModel, *, mode: str, linearization: str, solver_opts: dict):
        if mode not in ("minmax", "feasibility"):
            raise ValueError(mode)
        super().__init__(model, linearization=linearization, solver_opts=solver_opts)
        self.mode = mode
        n = model.slots
        c = self._c
        ship_km = model.ship_m / KM
        tbs_km = np.tile(model.tbs_m / KM, (n, 1))  # (T, 3): no broadcasting inside cvxpy
        self._ship_km = ship_km
        cons = self.cons

        # Keep-out rows ||c_slot - center|| >= rho, linearised: u . c_slot >= rhs.
        centers, slots = [], []
        for j in range(model.satellite_m.shape[1]):
            centers.append(model.satellite_m[:, j, :] / KM)
            slots.append(np.arange(n))
        if model.backhaul_kind == "satellite":
            centers.append(ship_km)
            slots.append(np.arange(n))
        self._keep_center_km = np.vstack(centers)
        self._keep_slot = np.concatenate(slots)
        n_keep = self._keep_slot.size
        self._keep_dir = cp.Parameter((n_keep, 3), name="keep_dir")
        self._keep_rhs = cp.Parameter(n_keep, name="keep_rhs")
        c_rows = c if n_keep == n else c[self._keep_slot]
        cons.append(cp.sum(cp.multiply(self._keep_dir, c_rows), axis=1) >= self._keep_rhs)

        # TBS backhaul, ||c - c_s|| <= sqrt(alpha) * ||c - c_i|| with the right side linearised.
        if model.backhaul_kind == "tbs":
            if linearization == "norm":
                self._bh_dir = cp.Parameter((n, 3), name="bh_dir")
                self._bh_off = cp.Parameter(n, name="bh_off")
                rhs = cp.sum(cp.multiply(self._bh_dir, c), axis=1) - self._bh_off
                cons.append(cp.SOC(rhs, c - tbs_km, axis=1))
            else:
                # ||c - c_s||^2 <= gamma.c + beta, written per row (scaled by 1/s_t^2) as the
                # rotated cone ||(2x, L - 1)|| <= L + 1 with x = (c - c_s)/s_t.
                self._bh_inv_s = cp.Parameter((n, 3), name="bh_inv_s", nonneg=True)
                self._bh_gamma = cp.Parameter((n, 3), name="bh_gamma")
                self._bh_beta = cp.Parameter(n, name="bh_beta")
                x = cp.multiply(self._bh_inv_s, c - tbs_km)
                lin = cp.sum(cp.multiply(self._bh_gamma, c), axis=1) + self._bh_beta
                stacked = cp.hstack([2 * x, cp.reshape(lin - 1, (n, 1), order="C")])
                cons.append(cp.SOC(lin + 1, stacked, axis=1))

        # SNR target (21b).
        if mode == "minmax":
            self._w = cp.Parameter(n, name="w", nonneg=True)
            self._r = cp.Variable(name="r_km", nonneg=True)
            cons.append(cp.SOC(cp.multiply(self._w, self._r), c - ship_km, axis=1))
            objective = cp.Minimize(self._r)
        else:
            self._radius = cp.Parameter(n, name="radius_km", nonneg=True)
            cons.append(cp.SOC(self._radius, c - ship_km, axis=1))
            objective = cp.Minimize(0)
        self._prob = cp.Problem(objective, cons)
        assert self._prob.is_dcp(dpp=True)

    # -- parameter updates ------------------------------------------------------------
    def _unit_snr_distance_km(self, power_w: np.ndarray) -> np.ndarray:
        """(T,) — distance at which the access SNR would be 1 with power P_t [km]."""
        m = self.model
        return (m.access_coef * power_w) ** (1.0 / m.exponent) / KM

    def _tangent(self, ref_km: np.ndarray, center_km: np.ndarray, rho_km: np.ndarray):
        """Linear restriction ``u . x >= rhs`` of ``||x - center|| >= rho`` at ``ref``."""
        u, dist = _unit_rows(ref_km - center_km)
        along = np.sum(u * center_km, axis=1)
        if self.linearization == "norm":
            return u, along + rho_km
        return u, along + (rho_km ** 2 + dist ** 2) / (2.0 * np.maximum(dist, 1e-12))

    def _set_parameters(self, ref: Trajectory, power_w: np.ndarray) -> None:
        m = self.model
        self._set_kinematic_parameters(ref)
        ref_km = np.asarray(ref.pos_m, dtype=float) / KM
        # keep-out rows: interference (21c) and, for a satellite backhaul, the SNR cap.
        rho = []
        for j in range(m.satellite_m.shape[1]):
            rho.append((m.interference_coef[:, j] * power_w / m.interference_limit_w) ** (1.0 / m.exponent) / KM)
        if m.backhaul_kind == "satellite":
            rho.append((m.access_coef * power_w / m.satellite_backhaul_snr) ** (1.0 / m.exponent) / KM)
        keep_dir, keep_rhs = self._tangent(ref_km[self._keep_slot], self._keep_center_km, np.concatenate(rho))
        self._keep_dir.value = keep_dir
        self._keep_rhs.value = keep_rhs
        if m.backhaul_kind == "tbs":
            # d_sa <= sqrt(alpha) * d_ai with alpha = (P_s B_s / (B_i P))^(2/varsigma)
            sqrt_alpha = (m.backhaul_coef / (m.access_coef * power_w)) ** (1.0 / m.exponent)
            u, dist = _unit_rows(ref_km - self._ship_km)
            if self.linearization == "norm":
                self._bh_dir.value = sqrt_alpha[:, None] * u
                self._bh_off.value = sqrt_alpha * np.sum(u * self._ship_km, axis=1)
            else:
                alpha = sqrt_alpha ** 2
                e = ref_km - self._ship_km
                s_km = np.maximum(np.linalg.norm(ref_km - m.tbs_m / KM, axis=1), 1e-9)
                gamma = 2.0 * alpha[:, None] * e
                beta = alpha * (dist ** 2 - 2.0 * np.sum(e * ref_km, axis=1))
                self._bh_inv_s.value = np.repeat((1.0 / s_km)[:, None], 3, axis=1)
                self._bh_gamma.value = gamma / (s_km ** 2)[:, None]
                self._bh_beta.value = beta / s_km ** 2

    def _outcome(self, status: str, min_snr: float) -> StepOutcome:
        if status not in USABLE or self._c.value is None:
            return StepOutcome(status=status, ok=False)
        return StepOutcome(status=status, ok=True, trajectory=self._trajectory(), min_snr=min_snr)

    # -- public -----------------------------------------------------------------------
    def solve_minmax(self, ref: Trajectory, power_w: np.ndarray) -> StepOutcome:
        """Fast mode: the trajectory maximising min_t P_t*g_t(c) for fixed P (one SOCP)."""
        if self.mode != "minmax":
            raise RuntimeError("built in feasibility mode")
        power_w = np.asarray(power_w, dtype=float)
        self._set_parameters(ref, power_w)
        w_km = self._unit_snr_distance_km(power_w)
        w_ref = float(np.max(w_km))
        self._w.value = w_km / w_ref
        status = self._run(self._prob)
        if status not in USABLE or self._r.value is None:
            return StepOutcome(status=status, ok=False)
        r_km = max(float(self._r.value), 1e-12)
        return self._outcome(status, (w_ref / r_km) ** self.model.exponent)

    def solve_feasibility(self, ref: Trajectory, power_w: np.ndarray, target_snr: float) -> StepOutcome:
        """Paper mode: a trajectory meeting ``min_t snr_t >= target_snr`` if one exists (eq. 28)."""
        if self.mode != "feasibility":
            raise RuntimeError("built in minmax mode")
        power_w = np.asarray(power_w, dtype=float)
        self._set_parameters(ref, power_w)
        self._radius.value = self._unit_snr_distance_km(power_w) * target_snr ** (-1.0 / self.model.exponent)
        return self._outcome(self._run(self._prob), target_snr)


class JointStep(_KinematicProblem):
    """Joint trajectory/power SCA step: one convex program over (c, v, a, r), power implicit.

    With the *minimal* power that meets a common SNR target Q in every slot,
    ``P_t = Q * d_ai,t^varsigma / B_i,t``, every constraint of the paper's problem becomes a
    constraint on the trajectory and ``r = Q^(-1/varsigma)`` alone:

    * P_max (22e):        ``d_ai,t <= (B_i,t*P_max)^(1/varsigma) * r``
    * TBS backhaul (8):   ``d_sa,t <= (P_s*B_s,t)^(1/varsigma) * r``  (satellite: ``r >= snr_sat^(-1/varsigma)``)
    * interference (23c): ``d_ai,t <= (B_i,t*I0/Bint_j,t)^(1/varsigma) * r * d_aj,t``
    * energy (22h):       ``sum_t d_ai,t^varsigma / B_i,t <= (E0/dt) * r^varsigma``

    The last two are not convex; they are restricted at the current iterate (r0, c0) by
    global bounds that are exact there: ``d_aj >= u.(c - c_j)`` (norm tangent),
    ``s*n >= s + n - 1 - (s-n)^2/4`` for the product of ``s = r/r0`` and
    ``n = u.(c-c_j)/d0`` (equality at s = n = 1), and ``s^varsigma >= 1 + varsigma*(s-1)``.
    The current plan is feasible with s = 1, so the step never loses; unlike the fixed-power
    step it can trade power against position in one move, which removes the stall of the
    alternation when interference or energy couple the slots.
    """

    dpp_max_slots = JOINT_DPP_MAX_SLOTS

    def __init__(self, model: LinkModel, *, solver_opts: dict):
        super().__init__(model, linearization="norm", solver_opts=solver_opts)
        n = model.slots
        c = self._c
        ship_km = model.ship_m / KM
        tbs_km = np.tile(model.tbs_m / KM, (n, 1))
        s = cp.Variable(name="r_over_r0", nonneg=True)
        self._s = s
        cons = self.cons
        s_vec = s * np.ones(n)
        # P_max and backhaul: distance <= (coefficient) * r0 * s
        self._pmax_r = cp.Parameter(n, nonneg=True)
        cons.append(cp.SOC(cp.multiply(self._pmax_r, s_vec), c - ship_km, axis=1))
        if model.backhaul_kind == "tbs":
            self._bh_r = cp.Parameter(n, nonneg=True)
            cons.append(cp.SOC(cp.multiply(self._bh_r, s_vec), c - tbs_km, axis=1))
        else:
            self._sat_s_min = cp.Parameter(nonneg=True)
            cons.append(s >= self._sat_s_min)
        # Interference, per user j: d_ai <= m0*(s + n - 1) - m0/4*(s - n)^2, n = u.(c - c_j)/D.
        self._interf = []
        for _ in range(model.satellite_m.shape[1]):
            m0 = cp.Parameter(n, nonneg=True)
            m0_dir = cp.Parameter((n, 3))      # m0 * u / D
            m0_off = cp.Parameter(n)           # m0 * u.c_j / D
            sq_m0 = cp.Parameter(n, nonneg=True)
            sq_dir = cp.Parameter((n, 3))      # sqrt(m0) * u / D
            sq_off = cp.Parameter(n)           # sqrt(m0) * u.c_j / D
            m0_n = cp.sum(cp.multiply(m0_dir, c), axis=1) - m0_off
            y = cp.multiply(sq_m0, s_vec) - (cp.sum(cp.multiply(sq_dir, c), axis=1) - sq_off)
            rhs = cp.multiply(m0, s_vec) + m0_n - m0 - 0.25 * cp.square(y)
            cons.append(cp.norm(c - ship_km, 2, axis=1) <= rhs)
            self._interf.append((m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off))
        # Energy: sum_t w_t * d_t^varsigma <= 1 + varsigma*(s - 1)   (normalised by its budget)
        self._energy_w = cp.Parameter(n, nonneg=True)
        dist = cp.norm(c - ship_km, 2, axis=1)
        cons.append(cp.sum(cp.multiply(self._energy_w, cp.power(dist, model.exponent)))
                    <= 1.0 + model.exponent * (s - 1.0))
        self._prob = cp.Problem(cp.Minimize(s), cons)
        assert self._prob.is_dcp(dpp=True)

    def solve(self, ref: Trajectory, ref_min_snr: float) -> StepOutcome:
        """One joint step from a feasible plan with trajectory ``ref`` and min SNR ``ref_min_snr``."""
        m = self.model
        self._set_kinematic_parameters(ref)
        ref_km = np.asarray(ref.pos_m, dtype=float) / KM
        inv = 1.0 / m.exponent
        r0 = ref_min_snr ** -inv  # r = Q^(-1/varsigma), distances in metres
        self._pmax_r.value = (m.access_coef * m.max_power_w) ** inv * r0 / KM
        if m.backhaul_kind == "tbs":
            self._bh_r.value = m.backhaul_coef ** inv * r0 / KM
        else:
            self._sat_s_min.value = m.satellite_backhaul_snr ** -inv / r0
        for j, (m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off) in enumerate(self._interf):
            cj = m.satellite_m[:, j, :] / KM
            uj, dist = _unit_rows(ref_km - cj)
            kappa = (m.access_coef * m.interference_limit_w / m.interference_coef[:, j]) ** inv
            m0v = kappa * r0 * dist  # km: the right side at the reference point
            along = np.sum(uj * cj, axis=1)
            m0.value = m0v
            m0_dir.value = (m0v / dist)[:, None] * uj
            m0_off.value = m0v / dist * along
            sq_m0.value = np.sqrt(m0v)
            sq_dir.value = (np.sqrt(m0v) / dist)[:, None] * uj
            sq_off.value = np.sqrt(m0v) / dist * along
        budget_w = m.energy_budget_j / m.slot_s
        # sum_t Q0 (KM*d)^varsigma / B_t <= budget * s^varsigma   with Q0 = r0^-varsigma
        self._energy_w.value = ref_min_snr * KM ** m.exponent / m.access_coef / budget_w
        status = self._run(self._prob)
        if status not in USABLE or self._c.value is None or self._s.value is None:
            return StepOutcome(status=status, ok=False)
        s_val = max(float(self._s.value), 1e-12)
        return StepOutcome(status=status, ok=True, trajectory=self._trajectory(),
                           min_snr=ref_min_snr * s_val ** -m.exponent)
