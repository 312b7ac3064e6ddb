"""Longitudinal control like ArduPlane's TECS, reduced to what shapes a flown path.

* Speed: the demand is the commanded airspeed clamped to [AIRSPEED_MIN, AIRSPEED_MAX];
  the airspeed follows it with time constant TECS_TIME_CONST, its rate limited by
  ArduPlane's defaults ``+0.5*g*TECS_CLMB_MAX/V`` and ``-0.5*g*TECS_SINK_MIN/V`` and by the
  scenario's a_max.
* Height: the demand slopes linearly along each leg from the previous waypoint's altitude to
  the next one's (ArduPlane's glide slope); the climb rate is the slope feed-forward plus
  ``(h_demand - h)/TECS_TIME_CONST``, limited to [-TECS_SINK_MAX, TECS_CLMB_MAX] and to the
  pitch limits.
"""

from __future__ import annotations

import math

__all__ = ["G_M_S2", "speed_rate", "climb_rate"]

G_M_S2 = 9.80665


def speed_rate(v_m_s: float, v_demand_m_s: float, *, time_const_s: float, climb_max_m_s: float,
               sink_min_m_s: float, accel_max_m_s2: float) -> float:
    """dV/dt [m/s^2] towards the demand, within TECS's and the scenario's limits."""
    up = min(0.5 * G_M_S2 * climb_max_m_s / max(v_m_s, 1.0), accel_max_m_s2)
    down = min(0.5 * G_M_S2 * sink_min_m_s / max(v_m_s, 1.0), accel_max_m_s2)
    return max(-down, min(up, (v_demand_m_s - v_m_s) / time_const_s))


def climb_rate(h_m: float, h_demand_m: float, feedforward_m_s: float, v_m_s: float, *, time_const_s: float,
               climb_max_m_s: float, sink_max_m_s: float, pitch_max_deg: float, pitch_min_deg: float) -> float:
    """dh/dt [m/s] to track a height demand moving at ``feedforward_m_s``."""
    up = min(climb_max_m_s, v_m_s * math.sin(math.radians(pitch_max_deg)))
    down = min(sink_max_m_s, v_m_s * math.sin(math.radians(-pitch_min_deg)))
    return max(-down, min(up, feedforward_m_s + (h_demand_m - h_m) / time_const_s))
