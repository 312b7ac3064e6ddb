"""The joint SCA step of the ``autopilot`` flight model: one convex program over the waypoints.

Variables (scaled): waypoints ``c`` (T+1, 3) in km, ``s = r/r0`` with ``r = Q^(-1/varsigma)``,
and per slot the worst access distance ``D_k`` in km.  The power is implicit — the minimal
power reaching the common target Q at the slot's worst window point, ``P_k = Q D_k^varsigma / B_k``
— as in :class:`uavplan.optimise.trajectory.JointStep`, but every link is evaluated on the flown
representation (:mod:`uavplan.optimise.flown`) instead of at the samples:

* access: ``D_k >= |q - s(q)| + v_s*tau + eps`` at every window point q of slot k (SOC);
* P_max: ``D_k <= (B_k P_max)^(1/varsigma) r``;
* TBS backhaul: ``|q - c_s| + eps <= (P_s B_s,k)^(1/varsigma) r`` at every window point (SOC);
* interference: ``D_k <= (B_k I0 / Bint_k)^(1/varsigma) r n`` for every piece of the window and
  both its ends, with ``n`` the distance to the user along the piece's separating direction at
  the reference (the half-space it keeps the UAV in; exact at the reference, a lower bound of
  the true distance on the whole piece) minus ``v_s*tau + eps``; the product ``r n`` restricted by
  the same tangent bound as the sample-point step;
* energy: ``sum_k D_k^varsigma / B_k <= (E0/dt) r^varsigma``, the right side by its tangent;
* the leg limits of :mod:`uavplan.optimise.waypoints`, the non-convex ones (``|d_k| >= v_min dt`` and the
  speed-change bounds) by tangents ``u_k . d_k <= |d_k|`` at the reference.

Every restriction is exact at the reference, so the reference is feasible with s = 1 and a
step never loses; the exact robust power step (:mod:`uavplan.optimise.flown`) scores the result.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uavplan.model.channel import LinkModel
from uavplan.optimise.conic import USABLE, solve_problem
from uavplan.optimise.flown import FlownRepresentation
from uavplan.optimise.waypoints import turn_chord_m

__all__ = ["LegJointStep", "LegStepOutcome", "LEG_DPP_MAX_SLOTS"]

KM = 1000.0
LEG_DPP_MAX_SLOTS = 60
"""Above this many slots the problem is re-canonicalised each solve (DPP compilation would cost more)."""


class LegStepOutcome:
    """status : str; ok : bool; pos_m : (T+1, 3) or None; s : float (r/r0 reached)."""

    def __init__(self, status: str, ok: bool, pos_m: np.ndarray | None = None, s: float = 1.0):
        self.status, self.ok, self.pos_m, self.s = status, ok, pos_m, s


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    return v / np.maximum(n, 1e-12)[..., None], n


class LegJointStep:
    """Built once per representation with cvxpy parameters; :meth:`solve` takes one SCA step."""

    def __init__(self, model: LinkModel, rep: FlownRepresentation, *, solver_opts: dict):
        self.model, self.rep = model, rep
        env = rep.envelope
        n = model.slots
        dt = model.slot_s
        self.solves = 0
        self._opts = dict(solver_opts, ignore_dpp=n > LEG_DPP_MAX_SLOTS)
        c = cp.Variable((n + 1, 3), name="waypoints_km")
        s = cp.Variable(name="r_over_r0", nonneg=True)
        dist = cp.Variable(n, name="worst_access_km", nonneg=True)
        self._c, self._s, self._dist = c, s, dist
        d_ground = c[1:] - c[:-1]
        d = d_ground
        self._wind = self._u_wind = None
        if env.windy:   # the leg limits bound the air's displacement: the ground's minus the wind's
            self._wind = cp.Parameter((n, 3), name="wind_km")
            self._u_wind = cp.Parameter(n, name="leg_dir_dot_wind_km")     # u_k . wind_k, kept DPP
            d = d_ground - self._wind
        W = rep.weights
        q = W @ c                                            # (N, 3) window points, km
        slot = rep.point_slot
        cons = []
        # --- leg limits ---
        cons.append(cp.SOC(np.full(n, env.speed_max_m_s * dt / KM), d, axis=1))
        self._u = cp.Parameter((n, 3), name="leg_dir")
        along = cp.sum(cp.multiply(self._u, d_ground), axis=1)       # u_k . d_k: the tangent of |d_k|
        if self._u_wind is not None:
            along = along - self._u_wind
        cons.append(along >= env.speed_min_m_s * dt / KM)
        ds = env.speed_change_m_s * dt / KM
        if n > 1:
            cons.append(cp.norm(d[1:], 2, axis=1) <= along[:-1] + ds)
            cons.append(cp.norm(d[:-1], 2, axis=1) <= along[1:] + ds)
            cons.append(cp.SOC(np.full(n - 1, turn_chord_m(env, dt) / KM), d[1:] - d[:-1], axis=1))
        cons += [d[:, 2] <= env.climb_max_m_s * dt / KM, d[:, 2] >= -env.sink_max_m_s * dt / KM,
                 c[:, 2] >= (model.altitude_min_m + env.altitude_margin_m) / KM,
                 c[:, 2] <= (model.altitude_max_m - env.altitude_margin_m) / KM]
        # the lead-in / lead-out points (window points before c_0 and after c_T) keep the altitude limits too
        cons += [q[:, 2] >= (model.altitude_min_m + env.altitude_margin_m) / KM,
                 q[:, 2] <= (model.altitude_max_m - env.altitude_margin_m) / KM]
        # --- access: D_k >= |q - ship| + margin at every window point ---
        ship_km = rep.ship_m / KM
        cons.append(cp.SOC(dist[slot] - rep.access_margin_m / KM, q - ship_km, axis=1))
        self._pmax_r = cp.Parameter(n, nonneg=True, name="pmax_r")
        cons.append(dist <= cp.multiply(self._pmax_r, s))
        # --- backhaul ---
        if model.backhaul_kind == "tbs":
            self._bh_r = cp.Parameter(n, nonneg=True, name="bh_r")
            tbs_km = np.tile(model.tbs_m / KM, (rep.n_points, 1))
            cons.append(cp.SOC(cp.multiply(self._bh_r[slot], s) - rep.backhaul_margin_m / KM, q - tbs_km, axis=1))
        else:
            self._sat_s_min = cp.Parameter(nonneg=True, name="sat_s_min")
            cons.append(s >= self._sat_s_min)
        # --- interference: forms = both ends of every piece of every window, per user ---
        n_users = model.satellite_m.shape[1]
        ends = np.concatenate([rep.segments[:, 0], rep.segments[:, 1]])
        self._form_point = ends
        self._form_segment = np.concatenate([np.arange(len(rep.segments))] * 2)
        self._form_slot = rep.point_slot[ends]
        n_forms = len(ends)
        self._interf = []
        q_forms = W[ends] @ c                                # (F, 3)
        for _ in range(n_users):
            m0 = cp.Parameter(n_forms, nonneg=True)
            m0_dir = cp.Parameter((n_forms, 3))
            m0_off = cp.Parameter(n_forms)
            sq_m0 = cp.Parameter(n_forms, nonneg=True)
            sq_dir = cp.Parameter((n_forms, 3))
            sq_off = cp.Parameter(n_forms)
            s_vec = s * np.ones(n_forms)
            m0_n = cp.sum(cp.multiply(m0_dir, q_forms), axis=1) - m0_off
            y = cp.multiply(sq_m0, s_vec) - (cp.sum(cp.multiply(sq_dir, q_forms), axis=1) - sq_off)
            rhs = cp.multiply(m0, s_vec) + m0_n - m0 - 0.25 * cp.square(y)
            cons.append(dist[self._form_slot] <= rhs)
            self._interf.append((m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off))
        # --- energy ---
        self._energy_w = cp.Parameter(n, nonneg=True, name="energy_w")
        cons.append(cp.sum(cp.multiply(self._energy_w, cp.power(dist, model.exponent)))
                    <= 1.0 + model.exponent * (s - 1.0))
        self._prob = cp.Problem(cp.Minimize(s), cons)

    def solve(self, ref_m: np.ndarray, ref_min_snr: float) -> LegStepOutcome:
        """One step from the flyable waypoints ``ref_m`` (T+1, 3) whose guaranteed min SNR is ``ref_min_snr``."""
        m, rep = self.model, self.rep
        inv = 1.0 / m.exponent
        ref_m = np.asarray(ref_m, dtype=float)
        legs = np.diff(ref_m, axis=0)
        if self._wind is not None:
            winds = self.rep.envelope.leg_winds_m(ref_m, m.slot_s)
            self._wind.value = winds / KM
            legs = legs - winds
        self._u.value, _ = _unit(legs)
        if self._u_wind is not None:
            self._u_wind.value = np.sum(self._u.value * self._wind.value, axis=1)
        r0 = ref_min_snr ** -inv
        self._pmax_r.value = (m.access_coef * m.max_power_w) ** inv * r0 / KM
        if m.backhaul_kind == "tbs":
            self._bh_r.value = m.backhaul_coef ** inv * r0 / KM
        else:
            self._sat_s_min.value = m.satellite_backhaul_snr ** -inv / r0
        pts = rep.points_m(ref_m)
        for j, (m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off) in enumerate(self._interf):
            rel = pts - rep.user_m[:, j, :]                   # (N, 3) m
            a = rel[rep.segments[:, 0]]
            b = rel[rep.segments[:, 1]]
            # separating direction of each piece at the reference: towards its closest point
            seg = b - a
            ss = np.sum(seg * seg, axis=1)
            t = np.clip(np.where(ss > 0, -np.sum(a * seg, axis=1) / np.where(ss > 0, ss, 1.0), 0.0), 0.0, 1.0)
            u_seg, _ = _unit(a + t[:, None] * seg)
            u = u_seg[self._form_segment]
            users_km = rep.user_m[self._form_point, j, :] / KM
            along_km = np.sum(u * users_km, axis=1) + rep.user_margin_m / KM  # u.q - along = n*L0
            l0_km = np.sum(u * pts[self._form_point] / KM, axis=1) - along_km
            l0_km = np.maximum(l0_km, 1e-9)
            kappa = (m.access_coef * m.interference_limit_w / m.interference_coef[:, j]) ** inv
            m0v = kappa[self._form_slot] * r0 * l0_km          # km: the right side at the reference
            m0.value = m0v
            m0_dir.value = (m0v / l0_km)[:, None] * u
            m0_off.value = m0v / l0_km * along_km
            sq = np.sqrt(m0v)
            sq_m0.value = sq
            sq_dir.value = (sq / l0_km)[:, None] * u
            sq_off.value = sq / l0_km * along_km
        budget_w = m.energy_budget_j / m.slot_s
        self._energy_w.value = ref_min_snr * KM ** m.exponent / m.access_coef / budget_w
        self.solves += 1
        status = solve_problem(self._prob, self._opts)
        if status not in USABLE or self._c.value is None or self._s.value is None:
            return LegStepOutcome(status, False)
        return LegStepOutcome(status, True, self._c.value * KM, max(float(self._s.value), 1e-12))
