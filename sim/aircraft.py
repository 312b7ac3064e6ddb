"""Kinematic fixed-wing state and one integration step (explicit Euler).

State ``[north_m, east_m, up_m, airspeed_m_s, heading_rad, bank_rad, climb_m_s]`` (a list, for
speed).  Heading is from north, clockwise; a positive bank turns right:
``heading' = g tan(bank) / V`` (coordinated turn, radius ``V^2 / (g tan(bank))``).  The ground
velocity is the air velocity ``V cos(gamma) (cos psi, sin psi)`` plus the wind.
"""

from __future__ import annotations

import math

from .energy import G_M_S2, climb_rate, speed_rate
from .params import GuidanceParams

__all__ = ["N", "E", "H", "V", "PSI", "PHI", "HDOT", "ground_velocity", "step"]

N, E, H, V, PSI, PHI, HDOT = range(7)


def ground_velocity(s: list, wind_n: float, wind_e: float) -> tuple[float, float]:
    """(north, east) ground velocity [m/s]."""
    v = s[V]
    cos_g = math.sqrt(max(0.0, 1.0 - (s[HDOT] / v) ** 2)) if v > 0 else 1.0
    return v * cos_g * math.cos(s[PSI]) + wind_n, v * cos_g * math.sin(s[PSI]) + wind_e


def step(s: list, p: GuidanceParams, *, bank_demand_rad: float, v_demand_m_s: float, h_demand_m: float,
         climb_ff_m_s: float, max_climb: bool, vn: float, ve: float, dt_s: float,
         roll_limit_rad: float, roll_rate_rad_s: float) -> tuple[float, float]:
    """Advance the state by ``dt_s``; returns (dV/dt [m/s^2], heading rate [rad/s])."""
    phi_dem = -roll_limit_rad if bank_demand_rad < -roll_limit_rad else (
        roll_limit_rad if bank_demand_rad > roll_limit_rad else bank_demand_rad)
    phidot = (phi_dem - s[PHI]) / p.RLL2SRV_TCONST
    if phidot > roll_rate_rad_s:
        phidot = roll_rate_rad_s
    elif phidot < -roll_rate_rad_s:
        phidot = -roll_rate_rad_s
    s[PHI] += phidot * dt_s
    psidot = G_M_S2 * math.tan(s[PHI]) / max(s[V], 1.0)
    s[PSI] += psidot * dt_s
    dvdt = speed_rate(s[V], v_demand_m_s, time_const_s=p.TECS_TIME_CONST, climb_max_m_s=p.TECS_CLMB_MAX,
                      sink_min_m_s=p.TECS_SINK_MIN, accel_max_m_s2=p.ACCEL_MAX_M_S2)
    s[V] += dvdt * dt_s
    if max_climb:
        s[HDOT] = min(p.TECS_CLMB_MAX, s[V] * math.sin(math.radians(p.PTCH_LIM_MAX_DEG)))
    else:
        s[HDOT] = climb_rate(s[H], h_demand_m, climb_ff_m_s, s[V], time_const_s=p.TECS_TIME_CONST,
                             climb_max_m_s=p.TECS_CLMB_MAX, sink_max_m_s=p.TECS_SINK_MAX,
                             pitch_max_deg=p.PTCH_LIM_MAX_DEG, pitch_min_deg=p.PTCH_LIM_MIN_DEG)
    s[H] += s[HDOT] * dt_s
    s[N] += vn * dt_s
    s[E] += ve * dt_s
    return dvdt, psidot
