"""Channel model (paper Sec. II-III): path loss, average SNR, backhaul and interference.

:func:`link_model` turns a :class:`~uavplan.model.scenario.Scenario` into a :class:`LinkModel`
of linear SI arrays, once.  Everything downstream (power step, trajectory step, baselines,
simulator) evaluates links through it.

Model, per slot t = 1..T (local frame, metres, watts):

* path loss ``L_dB = A0 + 10*varsigma*log10(d/d0) + X`` with X ~ N(0, sigma_X^2) per link
  and slot, drawn once from the seed and then known to the planner (large-scale CSI);
* average access SNR UAV->ship ``snr_t = P_t * B_i,t * d_ai,t^-varsigma`` with
  ``B_i,t = G_a*G_i*d0^varsigma*10^(-(A0+X_ai,t)/10) / sigma^2`` (eq. 4 and the B_i of eq. 21);
* TBS backhaul SNR at the UAV ``P_s * B_s,t * d_sa,t^-varsigma`` (eq. 8); a satellite
  backhaul is the constant ``snr_sat``;
* interference **power** at protected user j ``P_t * Bint_j,t * d_aj,t^-varsigma`` [W] with
  ``Bint_j,t = G_a*G_j*d0^varsigma*10^(-(A0+X_aj,t)/10)`` — no sigma^2: the paper's eq. 21c
  divides by sigma^2, which is dimensionally inconsistent with a limit I0 in W (docs/MODEL.md §1).

Random draws: ``numpy.random.default_rng(seed)`` gives, in this order, T access-link, T
backhaul-link and T*M interference-link shadowing values (standard normal times sigma_X);
random protected-user bearings come from ``default_rng([seed, 1])``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavplan.model.scenario import Scenario
from uavplan.units import db_to_lin, dbm_to_w

__all__ = ["LinkModel", "link_model"]


@dataclass(frozen=True, kw_only=True)
class LinkModel:
    """Linear-SI link budget of one scenario.  Arrays are per slot (T) or per slot and user (T, M).

    Attributes
    ----------
    slot_s : float — slot length dt [s]
    exponent : float — path-loss exponent varsigma
    ship_m : (T, 3) float — served ship [m], local frame
    tbs_m : (3,) float — TBS antenna [m], local frame
    satellite_m : (T, M, 3) float — protected users [m], local frame
    access_coef : (T,) float — B_i,t [m^varsigma / W]: access SNR = P * access_coef * d^-varsigma
    backhaul_coef : (T,) float — P_s*B_s,t [m^varsigma]: TBS backhaul SNR = backhaul_coef * d^-varsigma
    backhaul_kind : str — "tbs" or "satellite"
    satellite_backhaul_snr : float — linear SNR bound of a satellite backhaul
    interference_coef : (T, M) float — Bint_j,t [m^varsigma]: interference [W] = P * coef * d^-varsigma
    interference_limit_w, max_power_w, energy_budget_j : float
    rician_k : float
    speed_min_m_s, speed_max_m_s, accel_max_m_s2, altitude_min_m, altitude_max_m : float
    min_snr : float — the receiver's lowest usable SNR (linear)
    speed_between_slots : bool — also constrain the speed at slot midpoints
    users_follow_ship : bool — between slot samples a protected user keeps its slot's offset from the
        ship (the placed patterns); False: each moves on its own track (AIS), piecewise linear
    """

    slot_s: float
    exponent: float
    ship_m: np.ndarray
    tbs_m: np.ndarray
    satellite_m: np.ndarray
    access_coef: np.ndarray
    backhaul_coef: np.ndarray
    backhaul_kind: str
    satellite_backhaul_snr: float
    interference_coef: np.ndarray
    interference_limit_w: float
    max_power_w: float
    energy_budget_j: float
    rician_k: float
    speed_min_m_s: float
    speed_max_m_s: float
    accel_max_m_s2: float
    altitude_min_m: float
    altitude_max_m: float
    min_snr: float
    speed_between_slots: bool = True
    users_follow_ship: bool = True

    @property
    def slots(self) -> int:
        return self.ship_m.shape[0]

    @property
    def times_s(self) -> np.ndarray:
        """(T,) float — slot start times t_k = k*dt [s]; the ship is at ship_m[k] then."""
        return np.arange(self.slots) * self.slot_s

    def _distance_m(self, pos_m: np.ndarray, other_m: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.asarray(pos_m, dtype=float) - other_m, axis=-1)

    def access_gain(self, pos_m: np.ndarray) -> np.ndarray:
        """(T,) float — access SNR per watt g_t = B_i,t * d_ai,t^-varsigma [1/W]."""
        return self.access_coef * self._distance_m(pos_m, self.ship_m) ** -self.exponent

    def snr(self, pos_m: np.ndarray, power_w: np.ndarray) -> np.ndarray:
        """(T,) float — average access SNR (linear) at UAV positions ``pos_m`` (T, 3) [m]."""
        return np.asarray(power_w, dtype=float) * self.access_gain(pos_m)

    def backhaul_snr(self, pos_m: np.ndarray) -> np.ndarray:
        """(T,) float — backhaul SNR (linear) available at the UAV."""
        if self.backhaul_kind == "satellite":
            return np.full(self.slots, self.satellite_backhaul_snr)
        return self.backhaul_coef * self._distance_m(pos_m, self.tbs_m) ** -self.exponent

    def interference_w(self, pos_m: np.ndarray, power_w: np.ndarray) -> np.ndarray:
        """(T, M) float — mean interference power at each protected user [W] (eq. 23c)."""
        d_m = self._distance_m(np.asarray(pos_m, dtype=float)[:, None, :], self.satellite_m)
        return np.asarray(power_w, dtype=float)[:, None] * self.interference_coef * d_m ** -self.exponent

    def power_caps_w(self, pos_m: np.ndarray) -> dict[str, np.ndarray]:
        """Per-slot power caps [W] at ``pos_m``: ``max``, ``backhaul``, ``interference``.

        The backhaul cap makes the access SNR equal the backhaul SNR (eq. 8); the
        interference cap makes the worst protected user receive exactly I0 (eq. 23c).
        """
        gain = self.access_gain(pos_m)
        d_j_m = self._distance_m(np.asarray(pos_m, dtype=float)[:, None, :], self.satellite_m)
        interference_cap = np.min(self.interference_limit_w * d_j_m ** self.exponent
                                  / self.interference_coef, axis=1)
        return {
            "max": np.full(self.slots, self.max_power_w),
            "backhaul": self.backhaul_snr(pos_m) / gain,
            "interference": interference_cap,
        }


def link_model(scenario: Scenario) -> LinkModel:
    """Build the :class:`LinkModel` of a scenario (draws the shadowing from ``solver.seed``)."""
    ch = scenario.channel
    n_slots = scenario.time.slots
    ship_m = scenario.ship_positions_m()
    sat_m = scenario.satellite_positions_m(ship_m)
    n_users = sat_m.shape[1]
    rng = np.random.default_rng(scenario.solver.seed)
    x_access_db = ch.shadowing_std_db * rng.standard_normal(n_slots)
    x_backhaul_db = ch.shadowing_std_db * rng.standard_normal(n_slots)
    x_interf_db = ch.shadowing_std_db * rng.standard_normal((n_slots, n_users))
    d0_pow = ch.ref_distance_m ** ch.pathloss_exponent
    noise_w = float(dbm_to_w(ch.noise_dbm))
    g_a = scenario.uav.antenna_gain_dbi
    access = db_to_lin(g_a + scenario.ship.antenna_gain_dbi - ch.pathloss_db_at_ref - x_access_db) * d0_pow / noise_w
    backhaul = (float(dbm_to_w(scenario.tbs.tx_power_dbm))
                * db_to_lin(scenario.tbs.antenna_gain_dbi + g_a - ch.pathloss_db_at_ref - x_backhaul_db)
                * d0_pow / noise_w)
    interference = db_to_lin(g_a + scenario.satellite_users.antenna_gain_dbi
                             - ch.pathloss_db_at_ref - x_interf_db) * d0_pow
    return LinkModel(
        slot_s=scenario.time.slot_s,
        exponent=ch.pathloss_exponent,
        ship_m=ship_m,
        tbs_m=np.asarray(scenario.tbs.position_m, dtype=float),
        satellite_m=sat_m,
        access_coef=access,
        backhaul_coef=backhaul,
        backhaul_kind=scenario.backhaul.kind,
        satellite_backhaul_snr=float(db_to_lin(scenario.backhaul.satellite_snr_db)),
        interference_coef=interference,
        interference_limit_w=float(dbm_to_w(ch.interference_limit_dbm)),
        max_power_w=float(dbm_to_w(scenario.uav.max_tx_power_dbm)),
        energy_budget_j=scenario.uav.energy_budget_j,
        rician_k=ch.rician_k,
        speed_min_m_s=scenario.uav.speed_min_m_s,
        speed_max_m_s=scenario.uav.speed_max_m_s,
        accel_max_m_s2=scenario.uav.accel_max_m_s2,
        altitude_min_m=scenario.uav.altitude_min_m,
        altitude_max_m=scenario.uav.altitude_max_m,
        min_snr=float(db_to_lin(scenario.ship.min_snr_db)),
        speed_between_slots=scenario.uav.speed_between_slots,
        users_follow_ship=scenario.satellite_users.pattern != "ais",
    )
