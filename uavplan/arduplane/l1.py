"""Lateral guidance like ArduPilot's ``AP_L1_Control``, and ArduPlane's waypoint switching.

Vectors are (north, east) pairs in metres, as in AP_L1_Control; ``cross(a, b) = a_n*b_e - a_e*b_n``
is positive when b points to the right of a.  A positive lateral acceleration turns right.

* L1 distance ``L1 = damping * period * Vg / pi``; ``a_lat = 4 damping^2 Vg^2 sin(Nu) / L1``.
* Nu: towards A when far behind it (``along/|PA| < -0.7071`` and ``|PA| > L1``), towards B
  when more than 3 s past it, else ``Nu = asin(clamp(xtrack/L1, +-0.7071)) + atan2(xtrack_vel,
  along_vel)`` — the 45 degree capture clamp — and ``|Nu| <= pi/2``.
* Heading hold (``update_heading_hold``, NAV_TAKEOFF): ``a_lat = 2 sin(Nu) Vg omega`` with
  ``omega = 2 pi / NAVL1_PERIOD`` and Nu the heading error.
* Loiter (``update_loiter``, RTL's and GUIDED's circle): capture by L1 towards the centre from
  outside, else a PD law on the radial error (``Kx = omega^2``, ``Kv = 2 damping omega``) plus
  the centripetal demand ``V_t^2 / max(R/2, R + err)``; the radius scaled by EAS2TAS^2.
* A waypoint is reached inside ``min(WP_RADIUS, L1) * min(turn, 90 deg)/90 deg`` or once
  past the line through it perpendicular to the leg.
"""

from __future__ import annotations

import math

__all__ = ["l1_distance_m", "l1_lateral_accel", "heading_hold_accel", "loiter_accel", "acceptance_radius_m",
           "passed_finish_line", "turn_angle_deg"]

_SIN45 = 0.7071067811865476


def l1_distance_m(period_s: float, damping: float, groundspeed_m_s: float) -> float:
    """The L1 distance [m]: ``damping * period * groundspeed / pi`` (``AP_L1_Control``, 0.3183099 = 1/pi)."""
    return damping * period_s * groundspeed_m_s / math.pi


def l1_lateral_accel(pn: float, pe: float, an: float, ae: float, bn: float, be: float, vn: float, ve: float,
                     period_s: float, damping: float) -> tuple[float, float]:
    """(lateral acceleration demand [m/s^2], L1 distance [m]) to track A -> B from P at ground velocity V."""
    vg = math.hypot(vn, ve)
    if vg < 0.1:
        return 0.0, 1.0
    l1 = max(l1_distance_m(period_s, damping, vg), 1.0)
    abn, abe = bn - an, be - ae
    ab_len = math.hypot(abn, abe)
    if ab_len < 1e-3:  # degenerate leg: steer straight at B
        abn, abe = bn - pn, be - pe
        ab_len = max(math.hypot(abn, abe), 1e-3)
    un, ue = abn / ab_len, abe / ab_len
    pan, pae = pn - an, pe - ae
    dist_a = math.hypot(pan, pae)
    along = pan * un + pae * ue
    if dist_a > l1 and along / max(dist_a, 1.0) < -_SIN45:
        tn, te = -pan / dist_a, -pae / dist_a
        nu = math.atan2(vn * te - ve * tn, vn * tn + ve * te)
    elif along > ab_len + vg * 3.0:
        pbn, pbe = pn - bn, pe - be
        d = max(math.hypot(pbn, pbe), 1e-3)
        tn, te = -pbn / d, -pbe / d
        nu = math.atan2(vn * te - ve * tn, vn * tn + ve * te)
    else:
        xtrack_vel = vn * ue - ve * un
        along_vel = vn * un + ve * ue
        nu2 = math.atan2(xtrack_vel, along_vel)
        xtrack = pan * ue - pae * un
        nu1 = math.asin(max(-_SIN45, min(_SIN45, xtrack / l1)))
        nu = nu1 + nu2
    nu = max(-math.pi / 2, min(math.pi / 2, nu))
    return 4.0 * damping * damping * vg * vg / l1 * math.sin(nu), l1


def heading_hold_accel(hold_heading_rad: float, heading_rad: float, vn: float, ve: float, period_s: float) -> float:
    """Lateral acceleration demand [m/s^2] that holds ``hold_heading_rad`` (AP_L1_Control::update_heading_hold)."""
    nu = (hold_heading_rad - heading_rad + math.pi) % (2 * math.pi) - math.pi
    return 2.0 * math.sin(nu) * math.hypot(vn, ve) * (2 * math.pi / period_s)


def loiter_accel(pn: float, pe: float, cn: float, ce: float, vn: float, ve: float, radius_m: float,
                 direction: int, period_s: float, damping: float) -> float:
    """Lateral acceleration demand [m/s^2] to circle (cn, ce) at ``radius_m``, clockwise for
    ``direction = 1`` (AP_L1_Control::update_loiter; the caller scales the radius)."""
    omega = 2.0 * math.pi / period_s
    kx, kv = omega * omega, 2.0 * damping * omega
    k_l1 = 4.0 * damping * damping
    vg = max(math.hypot(vn, ve), 1.0)
    l1 = l1_distance_m(period_s, damping, vg)
    an, ae = pn - cn, pe - ce                     # centre -> aircraft
    dist = math.hypot(an, ae)
    if dist > 0.1:
        un, ue = an / dist, ae / dist
    else:
        un, ue = (vn / vg, ve / vg)
    xtrack_vel_cap = un * ve - ue * vn            # A_air_unit % groundspeed
    ltrack_vel_cap = -(vn * un + ve * ue)         # radial inbound speed
    nu = max(-math.pi / 2, min(math.pi / 2, math.atan2(xtrack_vel_cap, ltrack_vel_cap)))
    acc_cap = k_l1 * vg * vg / l1 * math.sin(nu)
    err = dist - radius_m
    acc_pd = err * kx + (-ltrack_vel_cap) * kv
    vel_tangent = xtrack_vel_cap * direction
    if ltrack_vel_cap < 0.0 and vel_tangent < 0.0:
        acc_pd = max(acc_pd, 0.0)
    acc_ctr = vel_tangent * vel_tangent / max(0.5 * radius_m, radius_m + err)
    acc_circ = direction * (acc_pd + acc_ctr)
    if err > 0.0 and direction * acc_cap < direction * acc_circ:
        return acc_cap
    return acc_circ


def turn_angle_deg(an: float, ae: float, bn: float, be: float, cn: float, ce: float) -> float:
    """Heading change at B between legs A->B and B->C [deg], 0..180."""
    h1 = math.atan2(be - ae, bn - an)
    h2 = math.atan2(ce - be, cn - bn)
    d = abs((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)
    return math.degrees(d)


def acceptance_radius_m(wp_radius_m: float, l1_m: float, turn_deg: float) -> float:
    """ArduPlane's turn distance: ``min(WP_RADIUS, L1)`` scaled by ``min(turn, 90)/90``."""
    return min(wp_radius_m, l1_m) * min(abs(turn_deg), 90.0) / 90.0


def passed_finish_line(pn: float, pe: float, an: float, ae: float, bn: float, be: float) -> bool:
    """Whether P is past the line through B perpendicular to A->B."""
    return (pn - bn) * (bn - an) + (pe - be) * (be - ae) >= 0.0
