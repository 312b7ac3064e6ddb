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

Two assemblies of the same program.  :class:`LegJointStep` (what the planner runs) writes the
conic program for Clarabel directly — ``A x + s = b, s in K`` from numpy/scipy arrays — and
shares what repeats: a window point at one instant belongs to the windows of every slot whose
window holds it (with tau = 5 s and 1 s slots, eleven), so its access and backhaul cones are
written once (an access epigraph ``a_u >= |q_u - ship_u|`` and one linear row ``D_k >= a_u +
margin`` per slot; the backhaul cone with the smallest of those slots' coefficients), and the
altitude limits are kept only at the points outside the waypoints' convex hull (the lead-in and
lead-out extrapolations).  :class:`LegJointStepCvxpy` is the same program written in cvxpy, one
constraint per (slot, point), as the reference the tests hold the direct assembly to.
"""


from __future__ import annotations

import math
import threading
import warnings
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp

from uavplan.model import airspace as air
from uavplan.model.channel import LinkModel
from uavplan.optimise.fence import segment_supporting_rows
from uavplan.optimise.flown import FlownRepresentation
from uavplan.optimise.waypoints import turn_chord_m

__all__ = ["LegJointStep", "LegJointStepCvxpy", "LegStepOutcome", "LEG_DPP_MAX_SLOTS", "Entry"]

KM = 1000.0
LEG_DPP_MAX_SLOTS = 60
"""Above this many slots the cvxpy reference is re-canonicalised each solve (DPP compilation would cost more)."""

# Clarabel's statuses as cvxpy names them (cvxpy's CLARABEL.STATUS_MAP), so both assemblies answer alike
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate", "PrimalInfeasible": "infeasible",
           "DualInfeasible": "unbounded", "AlmostPrimalInfeasible": "infeasible_inaccurate",
           "AlmostDualInfeasible": "unbounded_inaccurate", "MaxIterations": "user_limit", "MaxTime": "user_limit"}
_USABLE = ("optimal", "optimal_inaccurate")


class LegStepOutcome:
    """status : str; ok : bool; pos_m : (T+1, 3) or None; s : float (r/r0 reached); worst_access_km : (T,) or
    None (the step's D_k)."""

    def __init__(self, status: str, ok: bool, pos_m: np.ndarray | None = None, s: float = 1.0,
                 worst_access_km: np.ndarray | None = None):
        self.status, self.ok, self.pos_m, self.s = status, ok, pos_m, s
        self.worst_access_km = worst_access_km


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    return v / np.maximum(n, 1e-12)[..., None], n


@dataclass
class _Forms:
    """The interference forms: both ends of every piece of every window (per protected user)."""

    point: np.ndarray      # (F,) window point of the form
    segment: np.ndarray    # (F,) its piece
    slot: np.ndarray       # (F,) the slot whose window it is

    @classmethod
    def of(cls, rep: FlownRepresentation) -> "_Forms":
        ends = np.concatenate([rep.segments[:, 0], rep.segments[:, 1]])
        return cls(point=ends, segment=np.concatenate([np.arange(len(rep.segments))] * 2), slot=rep.point_slot[ends])


@dataclass(frozen=True)
class Entry:
    """The leg a flying vehicle is on when its service is re-planned: from ``prev_m`` to ``first_m`` (local, m),
    the waypoint it is committed to.  The re-plan's first waypoint is pinned there, and its first leg keeps the
    speed-change and turn limits against this one (in the air, the wind at its altitudes)."""

    prev_m: np.ndarray
    first_m: np.ndarray

    def air_leg_m(self, envelope, slot_s: float) -> np.ndarray:
        """(3,) the incoming leg's displacement through the air over one slot [m]."""
        pts = np.vstack([self.prev_m, self.first_m]).astype(float)
        d = pts[1] - pts[0]
        return d - envelope.leg_winds_m(pts, slot_s)[0] if envelope.windy else d


@dataclass
class _Reference:
    """Everything a step takes from its reference (the tangents, the scaled coefficients; km)."""

    wind_km: np.ndarray | None     # (T, 3) the air's displacement over each leg at z = 0 of its linearisation, or None
    u: np.ndarray                  # (T, 3) leg directions (in the air)
    u_wind: np.ndarray | None      # (T,) u_k . wind_k
    wind_dz: np.ndarray | None     # (T, 3) the air's displacement per km of the leg's middle altitude, or None
    u_wind_dz: np.ndarray | None   # (T,) u_k . wind_dz_k
    pmax_r: np.ndarray             # (T,)
    bh_r: np.ndarray | None        # (T,) TBS backhaul, or None
    sat_s_min: float | None        # satellite backhaul: s >= this
    interference: list[tuple[np.ndarray, ...]]   # per user: m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off (per form)
    energy_w: np.ndarray           # (T,)


def _reference(model: LinkModel, rep: FlownRepresentation, forms: _Forms, ref_m: np.ndarray,
               ref_min_snr: float, directions: np.ndarray | None = None) -> _Reference:
    """The restriction's coefficients at the reference waypoints ``ref_m`` (T+1, 3) [m] whose guaranteed
    min SNR is ``ref_min_snr`` — the one computation both assemblies use.  ``directions`` (T, 3), unit: the
    tangents of the non-convex leg limits taken along these instead of the reference's own legs (through the air).
    Any unit vector u gives a restriction of the same limits (``u . d <= |d|``), so the step's answer keeps them
    exactly either way; only the reference's own directions make the reference itself feasible."""
    m = model
    inv = 1.0 / m.exponent
    ref_m = np.asarray(ref_m, dtype=float)
    legs = np.diff(ref_m, axis=0)
    wind_km = u_wind = wind_dz = u_wind_dz = None
    if rep.envelope.windy:
        winds = rep.envelope.leg_winds_m(ref_m, m.slot_s)
        wind_km = winds / KM
        legs = legs - winds
        # a wind that changes with altitude, to first order at the reference's leg altitudes: the air's
        # displacement is wind_km + wind_dz (z_mid - z_mid_ref); kept as an offset and a slope in z_mid
        wind_dz = rep.envelope.leg_wind_gradients(ref_m, m.slot_s)
        if wind_dz is not None:
            z_mid_km = 0.5 * (ref_m[1:, 2] + ref_m[:-1, 2]) / KM
            wind_km = wind_km - wind_dz * z_mid_km[:, None]
    u, _ = _unit(legs if directions is None else np.asarray(directions, dtype=float))
    if wind_km is not None:
        u_wind = np.sum(u * wind_km, axis=1)
    if wind_dz is not None:
        u_wind_dz = np.sum(u * wind_dz, axis=1)
    r0 = ref_min_snr ** -inv
    pmax_r = (m.access_coef * m.max_power_w) ** inv * r0 / KM
    bh_r = sat_s_min = None
    if m.backhaul_kind == "tbs":
        bh_r = m.backhaul_coef ** inv * r0 / KM
    else:
        sat_s_min = m.satellite_backhaul_snr ** -inv / r0
    pts = rep.points_m(ref_m)
    interference: list[tuple[np.ndarray, ...]] = []
    for j in range(m.satellite_m.shape[1]):
        rel = pts - rep.user_m[:, j, :]                   # (N, 3) m
        a = rel[rep.segments[:, 0]]
        b = rel[rep.segments[:, 1]]
        # separating direction of each piece at the reference: towards its closest point
        seg = b - a
        ss = np.sum(seg * seg, axis=1)
        t = np.clip(np.where(ss > 0, -np.sum(a * seg, axis=1) / np.where(ss > 0, ss, 1.0), 0.0), 0.0, 1.0)
        u_seg, _ = _unit(a + t[:, None] * seg)
        uf = u_seg[forms.segment]
        users_km = rep.user_m[forms.point, j, :] / KM
        along_km = np.sum(uf * users_km, axis=1) + rep.user_margin_m / KM  # u.q - along = n*L0
        l0_km = np.sum(uf * pts[forms.point] / KM, axis=1) - along_km
        l0_km = np.maximum(l0_km, 1e-9)
        kappa = (m.access_coef * m.interference_limit_w / m.interference_coef[:, j]) ** inv
        m0 = kappa[forms.slot] * r0 * l0_km          # km: the right side at the reference
        sq = np.sqrt(m0)
        interference.append((m0, (m0 / l0_km)[:, None] * uf, m0 / l0_km * along_km,
                             sq, (sq / l0_km)[:, None] * uf, sq / l0_km * along_km))
    budget_w = m.energy_budget_j / m.slot_s
    energy_w = ref_min_snr * KM ** m.exponent / m.access_coef / budget_w
    return _Reference(wind_km=wind_km, u=u, u_wind=u_wind, wind_dz=wind_dz, u_wind_dz=u_wind_dz, pmax_r=pmax_r,
                      bh_r=bh_r, sat_s_min=sat_s_min, interference=interference, energy_w=energy_w)


class _Program:
    """Rows of ``A x + s = b, s in K`` gathered cone block by cone block; an affine expression is a pair
    ``(G, h)`` (sparse rows over x, constants), constrained as ``G x + h in K`` (so ``A = -G``, ``b = h``)."""

    def __init__(self, nx: int) -> None:
        self.nx = nx
        self.G: list[sp.csr_matrix] = []
        self.h: list[np.ndarray] = []
        self.cones: list = []

    def zero(self, G, h) -> None:
        """``G x + h = 0``."""
        G = sp.csr_matrix(G)
        self.G.append(G)
        self.h.append(np.broadcast_to(np.asarray(h, dtype=float), (G.shape[0],)))
        self.cones.append(clarabel.ZeroConeT(G.shape[0]))

    def nonneg(self, G, h) -> None:
        """``G x + h >= 0`` (elementwise)."""
        G = sp.csr_matrix(G)
        if G.shape[0]:
            self.G.append(G)
            self.h.append(np.broadcast_to(np.asarray(h, dtype=float), (G.shape[0],)))
            self.cones.append(clarabel.NonnegativeConeT(G.shape[0]))

    def _rows(self, parts: list[tuple]) -> int:
        """Append cones of ``len(parts)`` rows each, row i of every part in cone i; returns the number of cones."""
        n = parts[0][0].shape[0]
        if n == 0:
            return 0
        d = len(parts)
        blocks = [sp.coo_matrix(G) for G, _ in parts]
        rows = np.concatenate([blk.row * d + j for j, blk in enumerate(blocks)])
        cols = np.concatenate([blk.col for blk in blocks])
        vals = np.concatenate([blk.data for blk in blocks])
        self.G.append(sp.csr_matrix((vals, (rows, cols)), shape=(n * d, self.nx)))
        self.h.append(np.stack([np.broadcast_to(np.asarray(h, dtype=float), (n,)) for _, h in parts], axis=1).ravel())
        return n

    def soc(self, parts: list[tuple]) -> None:
        """One second-order cone per row: ``|(x_1, ..., x_d)| <= t`` with ``parts = [(G_t, h_t), (G_1, h_1), ...]``."""
        self.cones += [clarabel.SecondOrderConeT(len(parts))] * self._rows(parts)

    def solve(self, objective: np.ndarray, settings) -> tuple[str, np.ndarray | None]:
        A = -sp.vstack(self.G, format="csc")
        b = np.concatenate(self.h)
        P = sp.csc_matrix((self.nx, self.nx))
        try:
            sol = clarabel.DefaultSolver(P, objective, A, b, self.cones, settings).solve()
        except BaseException as exc:  # noqa: BLE001 - a panic in the solver is a failed step, as cvxpy's SolverError
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            return "solver_error", None
        status = _STATUS.get(str(sol.status), "solver_error")
        return status, (np.asarray(sol.x) if status in _USABLE else None)


POWER_MAX_DENOMINATOR = 1024
"""The path-loss exponent of the energy cone is written as the nearest fraction p/q with q at most this — cvxpy's
own limit for a float power, so both assemblies state the same constraint (1.5 = 3/2 and 2.01 = 201/100 exactly)."""


def _power_tower(exponent: float) -> tuple[Fraction, list[tuple]]:
    """``e >= D^(p/q)`` as second-order cones (a geometric-mean tower): ``D <= (e^q 1^(p-q) D^(2^L-p))^(1/2^L)``
    over a binary tree of ``u^2 <= v w`` nodes; returns p/q and the nodes (left, right) — each ``"e"``, ``"one"``,
    ``"D"`` or the index of an earlier node — the last node's u being D itself."""
    frac = Fraction(exponent).limit_denominator(POWER_MAX_DENOMINATOR)
    p, q = frac.numerator, frac.denominator
    levels = max(1, math.ceil(math.log2(p)))
    nodes: list[tuple] = []

    def build(leaves: list):
        if all(x == leaves[0] for x in leaves):
            return leaves[0]
        half = len(leaves) // 2
        left, right = build(leaves[:half]), build(leaves[half:])
        nodes.append((left, right))
        return len(nodes) - 1

    build(["e"] * q + ["one"] * (p - q) + ["D"] * (2 ** levels - p))
    return frac, nodes


DIRECT_SETTINGS = {"iterative_refinement_enable": False}
"""Clarabel settings of the direct assembly beyond the shared ones: no iterative refinement of the KKT solves.  The
refinement polishes each interior-point iteration's linear solve to 1e-13 after the static regularisation; the step
needs no such polish — its answer is scored by the exact robust bound and kept only when it improves — and the same
steps come out (objective within 1e-8 relative on the 279-slot sortie's programs, the same interior-point iterations)
1.5x faster (benchmarks/solvers.py --clarabel)."""


def _clarabel_settings(solver_opts: dict):
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for key, value in DIRECT_SETTINGS.items():
        setattr(settings, key, value)
    for key, value in solver_opts.items():
        if key not in ("solver", "ignore_dpp", "verbose", "warm_start"):
            setattr(settings, key, value)
    return settings


class LegJointStep:
    """One SCA step, written for Clarabel directly (see the module docstring); :meth:`solve` takes a step."""

    def __init__(self, model: LinkModel, rep: FlownRepresentation, *, solver_opts: dict, entry: Entry | None = None,
                 fence=None):
        self.model, self.rep = model, rep
        self.entry = entry
        self.fence = fence                 # uavplan.optimise.fence.Fence, or None
        self.solves = 0
        self._count = threading.Lock()     # runs from several starts share one step (threads)
        self._settings = _clarabel_settings(solver_opts)
        self._forms = _Forms.of(rep)
        n = model.slots
        self._nc = 3 * (n + 1)
        # window points at one instant (and, for access, one ship position) share their cones
        key = np.column_stack([rep.point_time_s, rep.ship_m])
        _, self._access_point, access_of = np.unique(key, axis=0, return_index=True, return_inverse=True)
        self._n_access = len(self._access_point)                   # one point of each (instant, ship position)
        _, self._time_point, self._time_of = np.unique(rep.point_time_s, return_index=True, return_inverse=True)
        self._time_of = self._time_of.ravel()                      # and of each instant
        # the (slot, access point) pairs: D_k >= a_u + margin
        self._pairs = np.unique(np.column_stack([rep.point_slot, access_of.ravel()]), axis=0)
        self._exponent = float(model.exponent)
        frac, self._tower = _power_tower(self._exponent)
        self._energy_epigraph = frac != 1
        # variables: waypoints (km, row-major), s, D (per slot), a (per access point), e >= D^varsigma (per slot)
        # and the tower's inner nodes (per slot)
        self._s = self._nc
        self._d = self._s + 1
        self._a = self._d + n
        self._e = self._a + self._n_access
        self._node = self._e + n
        self._nx = self._node + n * max(len(self._tower) - 1, 0) if self._energy_epigraph else self._e
        W = sp.csr_matrix(rep.weights)
        self._q = [self._coords(W, j) for j in range(3)]          # window point coordinate j: (N, nx)
        diff = sp.diags([-np.ones(n), np.ones(n)], [0, 1], shape=(n, n + 1), format="csr")
        self._dleg = [self._coords(diff, j) for j in range(3)]   # leg displacement coordinate j: (T, nx)
        self._objective = np.zeros(self._nx)
        self._objective[self._s] = 1.0
        # the lead-in / lead-out points (outside the waypoints' hull) keep the altitude limits too
        self._outside = self._time_point[np.min(rep.weights[self._time_point], axis=1) < 0.0]
        f = self._forms
        self._form_rows = (self._unit_rows(np.full(len(f.point), self._s)), self._unit_rows(self._d + f.slot),
                           [self._q[j][f.point] for j in range(3)])      # s, D_slot and q of every form

    def _coords(self, M: sp.csr_matrix, j: int) -> sp.csr_matrix:
        """Rows ``M @ c[:, j]`` as sparse rows over x."""
        M = sp.coo_matrix(M)
        return sp.csr_matrix((M.data, (M.row, 3 * M.col + j)), shape=(M.shape[0], self._nx))

    def _unit_rows(self, idx: np.ndarray | int, coef=1.0) -> sp.csr_matrix:
        idx = np.atleast_1d(idx)
        return sp.csr_matrix((np.broadcast_to(np.asarray(coef, dtype=float), idx.shape), (np.arange(len(idx)), idx)),
                             shape=(len(idx), self._nx))

    def solve(self, ref_m: np.ndarray, ref_min_snr: float, directions: np.ndarray | None = None) -> LegStepOutcome:
        """One step from the flyable waypoints ``ref_m`` (T+1, 3) whose guaranteed min SNR is ``ref_min_snr``
        (``directions``: the leg limits' tangents, see :func:`_reference`)."""
        n = self.model.slots
        ref = _reference(self.model, self.rep, self._forms, ref_m, ref_min_snr, directions)
        prog = _Program(self._nx)
        self._leg_rows(prog, ref)
        self._link_rows(prog, ref)
        self._interference_rows(prog, ref)
        self._energy_rows(prog, ref)
        if self.fence is not None:
            self._fence_rows(prog, ref_m)
        with self._count:
            self.solves += 1
        status, x = prog.solve(self._objective, self._settings)
        if x is None:
            return LegStepOutcome(status, False)
        return LegStepOutcome(status, True, x[:self._nc].reshape(n + 1, 3) * KM, max(float(x[self._s]), 1e-12),
                              x[self._d:self._d + n].copy())

    def _leg_rows(self, prog: _Program, ref: _Reference) -> None:
        """The leg limits (speed, speed change, turn, climb, sink) and the altitude limits."""
        m, env = self.model, self.rep.envelope
        n, dt = m.slots, m.slot_s
        wind = ref.wind_km if ref.wind_km is not None else np.zeros((n, 3))
        dl = [(self._dleg[j], -wind[:, j]) for j in range(3)]     # the air's displacement of each leg
        if ref.wind_dz is not None:      # ... in a wind that changes with altitude, to first order in z_mid
            z_mid = 0.5 * (self._unit_rows(np.arange(n) * 3 + 2) + self._unit_rows(np.arange(1, n + 1) * 3 + 2))
            dl = [(G - sp.diags(ref.wind_dz[:, j]) @ z_mid, h) for j, (G, h) in enumerate(dl)]
        along_G: Any = sum(sp.diags(ref.u[:, j]) @ dl[j][0] for j in range(3))      # a scipy.sparse matrix
        along_h = -(ref.u_wind if ref.u_wind is not None else np.zeros(n))
        prog.soc([(sp.csr_matrix((n, self._nx)), np.full(n, env.speed_max_m_s * dt / KM))] + dl)
        prog.nonneg(along_G, along_h - env.speed_min_m_s * dt / KM)
        ds = env.speed_change_m_s * dt / KM
        if n > 1:
            prog.soc([(along_G[:-1], along_h[:-1] + ds)] + [(G[1:], h[1:]) for G, h in dl])
            prog.soc([(along_G[1:], along_h[1:] + ds)] + [(G[:-1], h[:-1]) for G, h in dl])
            prog.soc([(sp.csr_matrix((n - 1, self._nx)), np.full(n - 1, turn_chord_m(env, dt) / KM))]
                     + [(G[1:] - G[:-1], h[1:] - h[:-1]) for G, h in dl])
        if self.entry is not None:
            self._entry_rows(prog, dl, along_G, along_h, ds)
        gz, hz = dl[2]
        prog.nonneg(-gz, env.climb_max_m_s * dt / KM - hz)
        prog.nonneg(gz, env.sink_max_m_s * dt / KM + hz)
        z_lo = (m.altitude_min_m + env.altitude_margin_m) / KM
        z_hi = (m.altitude_max_m - env.altitude_margin_m) / KM
        for G in (self._unit_rows(np.arange(n + 1) * 3 + 2), self._q[2][self._outside]):
            prog.nonneg(G, -z_lo)
            prog.nonneg(-G, z_hi)

    def _entry_rows(self, prog: _Program, dl: list, along_G, along_h, ds: float) -> None:
        """A re-plan's first waypoint where the vehicle is committed to (the pin), and the first leg against the
        leg into it: ``|d_0| <= |d_in| + ds``, ``u_0 . d_0 >= |d_in| - ds`` (the tangent), ``|d_0 - d_in| <= chord``."""
        e, env, dt = self.entry, self.rep.envelope, self.model.slot_s
        assert e is not None                # (a re-plan's)
        prog.zero(self._unit_rows(np.arange(3)), -np.asarray(e.first_m, dtype=float) / KM)
        d_in = e.air_leg_m(env, dt) / KM
        length = float(np.linalg.norm(d_in))
        none = sp.csr_matrix((1, self._nx))
        first = [(G[:1], h[:1]) for G, h in dl]
        prog.soc([(none, length + ds)] + first)
        prog.nonneg(along_G[:1], along_h[:1] - (length - ds))
        prog.soc([(none, turn_chord_m(env, dt) / KM)] + [(G, h - d_in[j]) for j, (G, h) in enumerate(first)])

    def _fence_rows(self, prog: _Program, ref_m: np.ndarray) -> None:
        """The airspace (:mod:`uavplan.optimise.fence`): the flown representation clears every zone by the fence's
        clearance — a convex inclusion by its edges and an inclusion circle by a cone at every point (one per
        instant), an exclusion and a vessel's stand-off at both ends of every segment, behind the line separating
        the segment from the zone at the reference."""
        fence, tp, seg = self.fence, self._time_point, self.rep.segments
        pts = self.rep.points_m(ref_m)
        qx, qy = self._q[0][tp], self._q[1][tp]
        n = len(tp)
        cl = fence.clearance_m
        ends = [(self._q[0][seg[:, e]], self._q[1][seg[:, e]]) for e in (0, 1)]

        def outside(normal: np.ndarray, offset_m: np.ndarray, shift_m=(None, None)) -> None:
            """normal . (q - shift) >= offset + clearance at both ends of every segment."""
            for (gx, gy), sh in zip(ends, shift_m):
                h = -(offset_m + cl) / KM - (0.0 if sh is None else np.sum(normal * sh, axis=1) / KM)
                prog.nonneg(sp.diags(normal[:, 0]) @ gx + sp.diags(normal[:, 1]) @ gy, h)

        for z in fence.zones:
            if z.inclusion and z.is_circle:
                prog.soc([(sp.csr_matrix((n, self._nx)), np.full(n, (z.radius_m - cl) / KM)),
                          (qx, -z.center_m[0] / KM), (qy, -z.center_m[1] / KM)])
            elif z.inclusion:
                normals, offsets = air.half_planes(z.vertices_m)
                for (ax, ay), b in zip(normals, offsets):
                    prog.nonneg(-(ax * qx + ay * qy), np.full(n, (b - cl) / KM))
            else:
                outside(*segment_supporting_rows(z, pts[seg[:, 0]], pts[seg[:, 1]]))
        if fence.standoff_m > 0:       # relative to each vessel, moving between the segment's ends
            users = self.rep.user_m
            for j in range(users.shape[1]):
                ua, ub = users[seg[:, 0], j, :2], users[seg[:, 1], j, :2]
                rel = air.circle("stand-off", (0.0, 0.0), fence.standoff_m, False)
                normal, offset = segment_supporting_rows(rel, pts[seg[:, 0], :2] - ua, pts[seg[:, 1], :2] - ub)
                outside(normal, offset, (ua, ub))

    def _link_rows(self, prog: _Program, ref: _Reference) -> None:
        """Access (a_u >= |q_u - ship_u| once per instant and ship position; D_k >= a_u + margin per slot),
        P_max and the backhaul."""
        m, rep = self.model, self.rep
        n = m.slots
        ap = self._access_point
        ship_km = rep.ship_m[ap] / KM
        prog.soc([(self._unit_rows(self._a + np.arange(self._n_access)), 0.0)]
                 + [(self._q[j][ap], -ship_km[:, j]) for j in range(3)])
        prog.nonneg(self._unit_rows(self._d + self._pairs[:, 0]) - self._unit_rows(self._a + self._pairs[:, 1]),
                    -rep.access_margin_m / KM)
        prog.nonneg(self._unit_rows(np.full(n, self._s), ref.pmax_r) - self._unit_rows(self._d + np.arange(n)), 0.0)
        if ref.bh_r is None:
            assert ref.sat_s_min is not None        # a satellite backhaul's bound instead
            prog.nonneg(self._unit_rows(self._s), -ref.sat_s_min)
            return
        tp = self._time_point
        coef = np.full(len(tp), np.inf)             # the smallest coefficient of the slots holding the instant
        np.minimum.at(coef, self._time_of, ref.bh_r[rep.point_slot])
        tbs_km = np.asarray(m.tbs_m, dtype=float) / KM
        prog.soc([(self._unit_rows(np.full(len(tp), self._s), coef), -rep.backhaul_margin_m / KM)]
                 + [(self._q[j][tp], -tbs_km[j]) for j in range(3)])

    def _interference_rows(self, prog: _Program, ref: _Reference) -> None:
        """``0.25 y^2 <= R`` as ``|(y, R - 1)| <= R + 1`` per form and protected user."""
        s_f, d_f, qf = self._form_rows
        for m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off in ref.interference:
            R_G = sp.diags(m0) @ s_f + sum(sp.diags(m0_dir[:, j]) @ qf[j] for j in range(3)) - d_f
            R_h = -m0_off - m0
            y_G = sp.diags(sq_m0) @ s_f - sum(sp.diags(sq_dir[:, j]) @ qf[j] for j in range(3))
            prog.soc([(R_G, R_h + 1.0), (y_G, sq_off), (R_G, R_h - 1.0)])

    def _energy_rows(self, prog: _Program, ref: _Reference) -> None:
        """``sum_k w_k D_k^varsigma <= 1 + varsigma (s - 1)``, ``e_k >= D_k^(p/q)`` by the tower."""
        n = self.model.slots
        k = np.arange(n)
        spent = self._d
        if self._energy_epigraph:
            spent = self._e
            sym: dict[str | int, Any] = {"e": self._unit_rows(self._e + k), "D": self._unit_rows(self._d + k),
                                         "one": sp.csr_matrix((n, self._nx))}
            const: dict[str | int, float] = {"e": 0.0, "D": 0.0, "one": 1.0}
            for i, (left, right) in enumerate(self._tower):     # u^2 <= v w  as  |(2u, v - w)| <= v + w
                u = sym["D"] if i == len(self._tower) - 1 else self._unit_rows(self._node + i * n + k)
                sym[i], const[i] = u, 0.0
                v, w = sym[left], sym[right]
                prog.soc([(v + w, const[left] + const[right]), (2.0 * u, 0.0), (v - w, const[left] - const[right])])
        used = sp.csr_matrix((ref.energy_w, (np.zeros(n, dtype=int), spent + k)), shape=(1, self._nx))
        prog.nonneg(self._unit_rows(self._s, self._exponent) - used, 1.0 - self._exponent)


class LegJointStepCvxpy:
    """The same step written in cvxpy, one constraint per (slot, window point): the reference formulation
    the tests hold :class:`LegJointStep` to."""

    def __init__(self, model: LinkModel, rep: FlownRepresentation, *, solver_opts: dict):
        import cvxpy as cp

        self.model, self.rep = model, rep
        env = rep.envelope
        n = model.slots
        dt = model.slot_s
        self.solves = 0
        self._forms = _Forms.of(rep)
        self._opts = dict(solver_opts, ignore_dpp=n > LEG_DPP_MAX_SLOTS)
        c = cp.Variable((n + 1, 3), name="waypoints_km")
        s = cp.Variable(name="r_over_r0", nonneg=True)
        dist = cp.Variable(n, name="worst_access_km", nonneg=True)
        self._c, self._s, self._dist = c, s, dist
        d_ground = c[1:] - c[:-1]
        z_mid = 0.5 * (c[1:, 2] + c[:-1, 2])
        d = self._air_legs(env, d_ground, z_mid, n)
        W = rep.weights
        q = W @ c                                            # (N, 3) window points, km
        slot = rep.point_slot
        cons: list[cp.Constraint] = []
        # --- leg limits ---
        cons.append(cp.SOC(np.full(n, env.speed_max_m_s * dt / KM), d, axis=1))
        self._u = cp.Parameter((n, 3), name="leg_dir")
        along = cp.sum(cp.multiply(self._u, d_ground), axis=1)       # u_k . d_k: the tangent of |d_k|
        if self._u_wind is not None:
            along = along - self._u_wind
        if self._u_wind_dz is not None:
            along = along - cp.multiply(self._u_wind_dz, z_mid)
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
        n_forms = len(self._forms.point)
        self._interf = []
        q_forms = W[self._forms.point] @ c                   # (F, 3)
        for _ in range(model.satellite_m.shape[1]):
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
            cons.append(dist[self._forms.slot] <= rhs)
            self._interf.append((m0, m0_dir, m0_off, sq_m0, sq_dir, sq_off))
        # --- energy ---
        self._energy_w = cp.Parameter(n, nonneg=True, name="energy_w")
        with warnings.catch_warnings():      # cvxpy says it writes 2.01 as 201/100: so does the direct assembly
            warnings.filterwarnings("ignore", message="Power atom with exponent")
            power = cp.power(dist, model.exponent)
        cons.append(cp.sum(cp.multiply(self._energy_w, power)) <= 1.0 + model.exponent * (s - 1.0))
        self._prob = cp.Problem(cp.Minimize(s), cons)

    def _air_legs(self, env, d_ground, z_mid, n: int):
        """Each leg's displacement through the air, what the leg limits bound: the ground's less the wind's (the
        parameters ``wind_km``, ``u . wind``; in a wind that changes with altitude also its first-order term in
        the leg's middle altitude, ``wind_dz``, ``u . wind_dz``); the ground's in still air."""
        import cvxpy as cp

        self._wind = self._u_wind = self._wind_dz = self._u_wind_dz = None
        if not env.windy:
            return d_ground
        self._wind = cp.Parameter((n, 3), name="wind_km")
        self._u_wind = cp.Parameter(n, name="leg_dir_dot_wind_km")     # u_k . wind_k, kept DPP
        d = d_ground - self._wind
        if len(env.air.layers) > 1:
            self._wind_dz = cp.Parameter((n, 3), name="wind_dz")
            self._u_wind_dz = cp.Parameter(n, name="leg_dir_dot_wind_dz")
            d = d - cp.multiply(self._wind_dz, cp.reshape(z_mid, (n, 1), order="C") @ np.ones((1, 3)))
        return d

    def solve(self, ref_m: np.ndarray, ref_min_snr: float, directions: np.ndarray | None = None) -> LegStepOutcome:
        """One step from the flyable waypoints ``ref_m`` (T+1, 3) whose guaranteed min SNR is ``ref_min_snr``
        (``directions``: the leg limits' tangents, see :func:`_reference`)."""
        from uavplan.optimise.conic import USABLE, solve_problem

        ref = _reference(self.model, self.rep, self._forms, ref_m, ref_min_snr, directions)
        if self._wind is not None:
            assert self._u_wind is not None         # (made with it)
            self._wind.value = ref.wind_km
            self._u_wind.value = ref.u_wind
        if self._wind_dz is not None:
            assert self._u_wind_dz is not None
            self._wind_dz.value = ref.wind_dz if ref.wind_dz is not None else np.zeros((self.model.slots, 3))
            self._u_wind_dz.value = ref.u_wind_dz if ref.u_wind_dz is not None else np.zeros(self.model.slots)
        self._u.value = ref.u
        self._pmax_r.value = ref.pmax_r
        if ref.bh_r is not None:
            self._bh_r.value = ref.bh_r
        else:
            self._sat_s_min.value = ref.sat_s_min
        for params, values in zip(self._interf, ref.interference):
            for par, val in zip(params, values):
                par.value = val
        self._energy_w.value = ref.energy_w
        self.solves += 1
        status = solve_problem(self._prob, self._opts)
        if status not in USABLE or self._c.value is None or self._s.value is None:
            return LegStepOutcome(status, False)
        return LegStepOutcome(status, True, self._c.value * KM, max(float(self._s.value), 1e-12),
                              np.array(self._dist.value))

    def violation(self, pos_m: np.ndarray, s: float, worst_access_km: np.ndarray) -> float:
        """The largest violation of this program's constraints (as set by the last :meth:`solve`) at a point."""
        self._c.value, self._s.value, self._dist.value = np.asarray(pos_m) / KM, s, np.asarray(worst_access_km)
        return max(float(np.max(con.violation())) for con in self._prob.constraints)
