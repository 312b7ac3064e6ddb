"""The flown representation of a plan, and the minimum it guarantees along it.

An autopilot does not fly the optimiser's samples: it flies straight legs between the
exported waypoints, at the commanded speeds, while the ship and the protected users move on.
The ``autopilot`` flight model plans on exactly that representation:

* T + 1 waypoints ``c_0 .. c_T`` (local frame, m); waypoint k is reached at ``t_k = k*dt``
  (``c_T`` ends the service at ``T*dt``); between two waypoints the UAV moves on the straight
  leg at constant speed; before ``c_0`` and after ``c_T`` it flies the first and the last leg's
  line (the exporter puts a lead-in and a lead-out waypoint there);
* slot k, ``[t_k, t_{k+1})``, transmits the constant power ``P_k`` (a clock schedule);
* the ship moves on the straight lines through its slot samples; before the first and after
  the last sample it may be taken to go on along the first / last segment or to stop there —
  the guarantee covers both; a protected user keeps its slot's offset from the ship;
* **timing robustness**: the autopilot may be up to ``tau`` seconds early or late, i.e. at
  clock time t in slot k the UAV is anywhere the plan puts it in ``[t - tau, t + tau]``;
* **position margin**: the flown path stays within ``eps`` metres of the representation
  (turns cut short, altitude lag; measured on the autopilot model, :mod:`uavplan.arduplane.envelope`).

What is guaranteed, exactly (not at sample points): within a slot's window
``[t_k - tau, t_{k+1} + tau]`` the UAV and the ship both move piecewise linearly with breaks
only at waypoint times, so their distance is a convex function of time on each piece and its
maximum is attained at a *window point* (the window's ends and the waypoints inside).  With
the ship moving at most ``v_s`` and the position margin,

    ``d_access(t) <= max_points |q - s(q)| + v_s*tau + eps``     (access SNR >= Q)
    ``d_backhaul(t) <= max_points |q - c_s| + eps``               (backhaul SNR >= Q)
    ``d_user(t) >= min_pieces dist(0, segment) - v_s*tau - eps``  (interference <= I0)

hold for *every* instant of the slot and every arrival error up to tau.  So the guaranteed
minimum SNR is ``min_k P_k * B_k * D_k^-varsigma`` with D_k the first bound, and nothing can
happen between the window points that these bounds do not cover.  The end-to-end rate is
``min(access, backhaul)``; both stay >= Q.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from uavplan.arduplane.envelope import FlightEnvelope
from uavplan.model.channel import LinkModel

__all__ = ["FlightEnvelope", "FlownRepresentation", "ship_position_at", "segment_distance_m"]


def sampled_position_at(samples_m: np.ndarray, slot_s: float, t_s) -> np.ndarray:
    """(N, ...) — a position sampled at the slot times (``samples_m[k]`` at ``k*dt``, shape (T, ...)) at
    times ``t_s`` [s]: piecewise linear through the samples, extrapolated along the first and last segment."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    n = samples_m.shape[0]
    u = t / slot_s
    k = np.clip(np.floor(u).astype(int), 0, n - 2)
    frac = (u - k).reshape((-1,) + (1,) * (samples_m.ndim - 1))
    return samples_m[k] + frac * (samples_m[k + 1] - samples_m[k])


def ship_position_at(model: LinkModel, t_s) -> np.ndarray:
    """(N, 3) — served ship [m] at times ``t_s`` [s] (:func:`sampled_position_at` of ``ship_m``)."""
    return sampled_position_at(model.ship_m, model.slot_s, t_s)


def users_position_at(model: LinkModel, t_s, slot_of_t: np.ndarray | None = None) -> np.ndarray:
    """(N, M, 3) — the protected users [m] at times ``t_s``: each on its own sampled track, or (placed
    patterns, ``users_follow_ship``) the ship's position plus the slot's offset (``slot_of_t``)."""
    if not model.users_follow_ship:
        return sampled_position_at(model.satellite_m, model.slot_s, t_s)
    t = np.atleast_1d(np.asarray(t_s, dtype=float))
    if slot_of_t is None:
        slot_of_t = np.clip((t // model.slot_s).astype(int), 0, model.slots - 1)
    offsets = model.satellite_m - model.ship_m[:, None, :]            # (T, M, 3)
    return ship_position_at(model, t)[:, None, :] + offsets[slot_of_t]


def segment_distance_m(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) — distance from the origin to the segments [a, b] (arrays of (..., 3))."""
    d = b - a
    dd = np.sum(d * d, axis=-1)
    s = np.where(dd > 0, -np.sum(a * d, axis=-1) / np.where(dd > 0, dd, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(a + s[..., None] * d, axis=-1)


class FlownRepresentation:
    """Window points of every slot as affine maps of the T + 1 waypoints, and exact robust bounds.

    Attributes
    ----------
    weights : (N, T+1) float — window point n is ``weights[n] @ waypoints``
    point_slot : (N,) int — the slot whose window contains point n
    point_time_s : (N,) float — the plan time of point n [s]
    ship_m : (N, 3) float — the ship at that time
    segments : (S, 2) int — consecutive window points of one slot (a piece of its window)
    segment_slot : (S,) int
    ship_speed_m_s : float — the ship's largest speed v_s
    access_margin_m : float — ``v_s*tau + eps``, added to access distances
    user_margin_m : float — ``v_s*tau + eps``, taken from protected-user distances
    backhaul_margin_m : float — ``eps``
    """

    def __init__(self, model: LinkModel, envelope: FlightEnvelope):
        self.model = model
        self.envelope = envelope
        n = model.slots
        dt = model.slot_s
        tau = envelope.timing_margin_s
        rows: list[np.ndarray] = []
        slots: list[int] = []
        times: list[float] = []
        clamped: list[bool] = []
        segments: list[tuple[int, int]] = []
        seg_slot: list[int] = []
        t_last = (n - 1) * dt  # the last ship sample
        for k in range(n):
            t_lo, t_hi = k * dt - tau, (k + 1) * dt + tau
            inner = [j * dt for j in range(n + 1) if t_lo < j * dt < t_hi]
            pts = [t_lo] + inner + [t_hi]
            # beyond its samples the ship may be taken to go on or to stop: guarantee both
            variants = (False, True) if (t_lo < 0 or t_hi > t_last) else (False,)
            for clamp in variants:
                first = len(rows)
                for t in pts:
                    rows.append(self._affine(t, n, dt))
                    slots.append(k)
                    times.append(t)
                    clamped.append(clamp)
                for i in range(first, len(rows) - 1):
                    segments.append((i, i + 1))
                    seg_slot.append(k)
        self.weights = np.array(rows)
        self._weights_csr = sp.csr_matrix(self.weights)      # two waypoints per row: points_m in O(N)
        self.point_slot = np.array(slots, dtype=int)
        self.point_time_s = np.array(times)
        ship_t = np.where(np.array(clamped), np.clip(self.point_time_s, 0.0, t_last), self.point_time_s)
        self.ship_m = ship_position_at(model, ship_t)
        self.segments = np.array(segments, dtype=int)
        self.segment_slot = np.array(seg_slot, dtype=int)
        ship_vel = np.diff(model.ship_m, axis=0) / dt
        self.ship_speed_m_s = float(np.max(np.linalg.norm(ship_vel, axis=1))) if len(ship_vel) else 0.0
        user_speed = self.ship_speed_m_s
        if not model.users_follow_ship and model.satellite_m.shape[0] > 1:
            user_speed = float(np.max(np.linalg.norm(np.diff(model.satellite_m, axis=0), axis=2))) / dt
        eps = envelope.position_margin_m
        self.access_margin_m = self.ship_speed_m_s * tau + eps
        self.user_margin_m = user_speed * tau + eps
        self.backhaul_margin_m = eps
        # the protected users at each point's time: the slot's offset from the ship, or their own tracks
        self.user_m = users_position_at(model, ship_t, self.point_slot)   # (N, M, 3)

    @staticmethod
    def _affine(t: float, n: int, dt: float) -> np.ndarray:
        """Weights over c_0..c_T of the plan position at time t (lines extended past both ends)."""
        w = np.zeros(n + 1)
        u = t / dt
        j = int(min(max(np.floor(u), 0), n - 1))
        frac = u - j
        w[j] += 1.0 - frac
        w[j + 1] += frac
        return w

    @property
    def n_points(self) -> int:
        return self.weights.shape[0]

    def points_m(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(N, 3) — window points of the waypoints (T+1, 3) [m]."""
        return self._weights_csr @ np.asarray(waypoints_m, dtype=float)

    # -- exact robust bounds --------------------------------------------------------
    def access_distance_m(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(T,) — the largest UAV-ship distance a slot can see, margins included [m]."""
        d = np.linalg.norm(self.points_m(waypoints_m) - self.ship_m, axis=1)
        out = np.full(self.model.slots, -np.inf)
        np.maximum.at(out, self.point_slot, d)
        return out + self.access_margin_m

    def backhaul_distance_m(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(T,) — the largest UAV-TBS distance in each slot's window, margin included [m]."""
        d = np.linalg.norm(self.points_m(waypoints_m) - self.model.tbs_m, axis=1)
        out = np.full(self.model.slots, -np.inf)
        np.maximum.at(out, self.point_slot, d)
        return out + self.backhaul_margin_m

    def user_distance_m(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(T, M) — the smallest UAV-user distance a slot can see, margins taken off [m] (>= 0)."""
        rel = self.points_m(waypoints_m)[:, None, :] - self.user_m         # (N, M, 3)
        a, b = rel[self.segments[:, 0]], rel[self.segments[:, 1]]
        seg = segment_distance_m(a, b)                                     # (S, M)
        out = np.full((self.model.slots, seg.shape[1]), np.inf)
        np.minimum.at(out, self.segment_slot, seg)
        return np.maximum(out - self.user_margin_m, 0.0)

    def gain(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(T,) — guaranteed access SNR per watt of each slot [1/W]."""
        return self.model.access_coef * self.access_distance_m(waypoints_m) ** -self.model.exponent

    def backhaul_snr(self, waypoints_m: np.ndarray) -> np.ndarray:
        """(T,) — guaranteed backhaul SNR of each slot (linear)."""
        m = self.model
        if m.backhaul_kind == "satellite":
            return np.full(m.slots, m.satellite_backhaul_snr)
        return m.backhaul_coef * self.backhaul_distance_m(waypoints_m) ** -m.exponent

    def power_caps_w(self, waypoints_m: np.ndarray) -> dict[str, np.ndarray]:
        """Per-slot power caps [W] on the representation: ``max``, ``backhaul``, ``interference``."""
        m = self.model
        g = self.gain(waypoints_m)
        d_user = self.user_distance_m(waypoints_m)
        interference = np.min(m.interference_limit_w * d_user ** m.exponent / m.interference_coef, axis=1)
        return {"max": np.full(m.slots, m.max_power_w), "backhaul": self.backhaul_snr(waypoints_m) / g,
                "interference": interference}

    def guaranteed_snr(self, waypoints_m: np.ndarray, power_w: np.ndarray) -> np.ndarray:
        """(T,) — the end-to-end SNR ``min(access, backhaul)`` each slot guarantees with ``power_w`` (linear)."""
        return np.minimum(np.asarray(power_w) * self.gain(waypoints_m), self.backhaul_snr(waypoints_m))

    def worst_interference_w(self, waypoints_m: np.ndarray, power_w: np.ndarray) -> np.ndarray:
        """(T,) — the largest interference power [W] a slot's protected users can see."""
        m = self.model
        d_user = np.maximum(self.user_distance_m(waypoints_m), 1e-9)
        return np.max(np.asarray(power_w)[:, None] * m.interference_coef * d_user ** -m.exponent, axis=1)
