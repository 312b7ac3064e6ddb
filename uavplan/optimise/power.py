"""Power step for a fixed trajectory: the closed form (fast) and the paper's LP (eq. 6).

For a fixed trajectory the slot SNRs are ``snr_t = g_t * P_t`` with g_t the access SNR per
watt, and each slot has a power cap ``u_t = min(P_max, backhaul cap, interference cap)``
(eqs. 22e, 8, 23c).  The energy budget couples the slots: ``sum_t P_t * dt <= E0`` (22h).

Closed form (docs/MODEL.md §3).  The max-min SNR is ``Q* = min(min_t g_t*u_t, (E0/dt)/sum_t 1/g_t)``.
The LP's optimum is not unique when a slot is not a bottleneck, so the rule is fixed as
**progressive filling**: ``snr_t = min(g_t*u_t, lambda)`` with lambda the largest level
whose energy fits E0 (lambda = inf when even full caps fit).  It is the lexicographic
max-min allocation: it attains Q* and then raises every other slot as far as the budget
allows, which never lowers the minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavplan.errors import SolverError
from uavplan.optimise._cvxpy import cp
from uavplan.optimise.conic import USABLE, solve_problem

__all__ = ["PowerAllocation", "closed_form_power", "PowerLP", "CAP_NAMES"]

CAP_NAMES = ("max", "backhaul", "interference")


@dataclass(frozen=True, kw_only=True)
class PowerAllocation:
    """Result of a power step.

    power_w : (T,) float — transmit power per slot [W]
    snr : (T,) float — average access SNR per slot (linear)
    min_snr : float — min_t snr_t (linear)
    level : float — progressive-filling level lambda (linear SNR; inf if energy is slack)
    binding : (T,) str — what limits each slot: "max", "backhaul", "interference" or "energy"
    """

    power_w: np.ndarray
    snr: np.ndarray
    min_snr: float
    level: float
    binding: np.ndarray


def combined_cap(caps_w: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-slot minimum of the caps and the name of the cap that attains it."""
    stack = np.vstack([caps_w[name] for name in CAP_NAMES])
    which = np.argmin(stack, axis=0)
    return stack[which, np.arange(stack.shape[1])], np.asarray(CAP_NAMES)[which]


def closed_form_power(gain: np.ndarray, caps_w: dict[str, np.ndarray], *, energy_budget_j: float,
                      slot_s: float) -> PowerAllocation:
    """Progressive-filling power allocation (exact max-min of the LP in eq. 6).

    Parameters
    ----------
    gain : (T,) float — access SNR per watt g_t [1/W]
    caps_w : dict of (T,) float — power caps [W] named as in :data:`CAP_NAMES`
    energy_budget_j : float — E0 [J]
    slot_s : float — dt [s]
    """
    gain = np.asarray(gain, dtype=float)
    cap_w, binding = combined_cap(caps_w)
    snr_cap = gain * cap_w
    budget_w = energy_budget_j / slot_s  # sum_t P_t may not exceed this
    if np.sum(cap_w) <= budget_w:
        level = np.inf
    else:
        order = np.argsort(snr_cap)
        s_sorted = snr_cap[order]
        inv_g = 1.0 / gain[order]
        cap_sorted = cap_w[order]
        # Energy used at level s_sorted[k]: slots below k at their caps, the rest at the level.
        below = np.concatenate(([0.0], np.cumsum(cap_sorted)[:-1]))
        above = np.cumsum(inv_g[::-1])[::-1]
        energy_at = below + s_sorted * above
        # energy_at is non-decreasing and its last entry (all caps) exceeds the budget, so
        # the level lies in [s_sorted[k-1], s_sorted[k]) for the first k that overshoots.
        k = int(np.argmax(energy_at > budget_w))
        level = (budget_w - below[k]) / above[k]
    snr = np.minimum(snr_cap, level)
    power_w = snr / gain
    binding = np.where(snr_cap > level, "energy", binding)
    return PowerAllocation(power_w=power_w, snr=snr, min_snr=float(np.min(snr)), level=float(level),
                           binding=binding)


class PowerLP:
    """The paper's power subproblem (eq. 6) as a parametrised cvxpy LP, built once.

    maximise Q  s.t.  Q <= g_t*P_t,  0 <= P_t <= u_t,  sum_t P_t*dt <= E0.
    Variables are scaled (Q by the mean gain) so that the LP is well conditioned.
    """

    def __init__(self, n_slots: int, *, energy_budget_j: float, slot_s: float, solver_opts: dict):
        self._gain = cp.Parameter(n_slots, nonneg=True)
        self._cap = cp.Parameter(n_slots, nonneg=True)
        self._power = cp.Variable(n_slots, nonneg=True)
        self._q = cp.Variable()
        cons = [self._q <= cp.multiply(self._gain, self._power),
                self._power <= self._cap,
                cp.sum(self._power) <= energy_budget_j / slot_s]
        self._prob = cp.Problem(cp.Maximize(self._q), cons)
        self._opts = solver_opts
        self._budget_w = energy_budget_j / slot_s
        self.solves = 0

    def solve(self, gain: np.ndarray, caps_w: dict[str, np.ndarray]) -> np.ndarray:
        """Optimal powers [W] for slot gains ``gain`` [1/W] and caps ``caps_w`` [W]."""
        scale = float(np.mean(gain))
        cap_w, _ = combined_cap(caps_w)
        self._gain.value = np.asarray(gain) / scale
        self._cap.value = cap_w
        status = solve_problem(self._prob, self._opts)
        self.solves += 1
        if status not in USABLE or self._power.value is None:
            raise SolverError(f"power LP (eq. 6): solver status {status}")
        # Interior-point output may sit a hair outside the box; clip to the true bounds.
        power_w = np.clip(self._power.value, 0.0, cap_w)
        total_w = power_w.sum()
        if total_w > self._budget_w:
            power_w *= self._budget_w / total_w
        return power_w
