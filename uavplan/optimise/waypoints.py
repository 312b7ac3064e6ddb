"""Waypoint trajectories of the ``autopilot`` flight model: limits and feasible starts.

A plan is T + 1 waypoints ``c_0 .. c_T`` (local frame, m), one per slot boundary; leg k goes
from ``c_k`` to ``c_{k+1}`` in one slot.  Its chord velocity ``d_k / dt`` (``d_k = c_{k+1} - c_k``)
is what the autopilot flies.  The limits of a :class:`~uavplan.arduplane.envelope.FlightEnvelope`:

* leg speed ``|d_k|/dt`` in [speed_min, speed_max];
* speed change ``| |d_{k+1}| - |d_k| | <= speed_change * dt`` (what TECS's rate limit completes
  within part of a slot);
* turn: ``|d_{k+1} - d_k| <= 2 * speed_min * dt * sin(turn_max/2)`` — since both legs are at least
  ``speed_min*dt`` long, the heading change at a waypoint is then at most turn_max;
* climb ``-sink_max*dt <= z_{k+1} - z_k <= climb_max*dt``;
* altitude within ``[z_min + margin, z_max - margin]`` at every waypoint (legs are straight, so
  in between too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavplan.arduplane.envelope import FlightEnvelope
from uavplan.model.channel import LinkModel
from uavplan.optimise.flown import ship_position_at

__all__ = ["Waypoints", "leg_residuals", "turn_chord_m", "waypoint_starts", "LEG_TOL"]

LEG_TOL = 1e-6
"""Relative violation of a leg limit above which a waypoint set is not flyable."""


@dataclass(frozen=True, kw_only=True)
class Waypoints:
    """pos_m : (T+1, 3) float — waypoints [m], local frame; waypoint k at t = k*dt."""

    pos_m: np.ndarray

def turn_chord_m(envelope: FlightEnvelope, slot_s: float) -> float:
    """Largest ``|d_{k+1} - d_k|`` [m] that keeps the heading change within turn_max."""
    return 2.0 * envelope.speed_min_m_s * slot_s * math.sin(math.radians(envelope.turn_max_deg) / 2.0)


def leg_residuals(model: LinkModel, envelope: FlightEnvelope, pos_m: np.ndarray) -> dict[str, float]:
    """Relative violation of each leg limit (0 = satisfied)."""
    dt = model.slot_s
    d = np.diff(np.asarray(pos_m, dtype=float), axis=0)
    if envelope.windy:
        d = d - envelope.leg_winds_m(pos_m, dt)     # the air's displacement: the limits are in the air
    length = np.linalg.norm(d[:, :], axis=1)
    lo, hi = envelope.speed_min_m_s * dt, envelope.speed_max_m_s * dt
    z = pos_m[:, 2]
    z_lo, z_hi = model.altitude_min_m + envelope.altitude_margin_m, model.altitude_max_m - envelope.altitude_margin_m
    dz = np.diff(z)
    res = {
        "leg_speed_min": float(max(0.0, 1.0 - np.min(length) / lo)),
        "leg_speed_max": float(max(0.0, np.max(length) / hi - 1.0)),
        "altitude_min": float(max(0.0, (z_lo - np.min(z)) / z_lo)),
        "altitude_max": float(max(0.0, (np.max(z) - z_hi) / z_hi)),
        "climb": float(max(0.0, np.max(dz) / (envelope.climb_max_m_s * dt) - 1.0)),
        "sink": float(max(0.0, np.max(-dz) / (envelope.sink_max_m_s * dt) - 1.0)),
    }
    if len(d) > 1:
        res["speed_change"] = float(max(0.0, np.max(np.abs(np.diff(length))) / (envelope.speed_change_m_s * dt) - 1.0))
        res["turn"] = float(max(0.0, np.max(np.linalg.norm(np.diff(d, axis=0), axis=1))
                                / turn_chord_m(envelope, dt) - 1.0))
    else:
        res["speed_change"] = res["turn"] = 0.0
    return res


def _feasible(model: LinkModel, envelope: FlightEnvelope, pos: np.ndarray) -> bool:
    return max(leg_residuals(model, envelope, pos).values()) <= LEG_TOL


def _straight(model: LinkModel, envelope: FlightEnvelope, fraction: float, z_m: float) -> np.ndarray:
    """The blend ``tbs + f (ship - tbs)`` at the slot boundaries, at altitude z."""
    t = np.arange(model.slots + 1) * model.slot_s
    pos = model.tbs_m + fraction * (ship_position_at(model, t) - model.tbs_m)
    pos[:, 2] = z_m
    return pos


def _orbit(model: LinkModel, envelope: FlightEnvelope, center0_m: np.ndarray, drift_m_s: np.ndarray,
           z_m: float) -> np.ndarray | None:
    """A circle flown at constant relative speed around a centre drifting at ``drift_m_s``.

    The relative speed is the middle of the speed range; the angle per slot keeps the turn
    at a waypoint within the limit and the drift small enough for the speed-change limit.
    In a wind the circle is flown in the air mass: its drift through the air (the wanted drift
    minus the wind) is what the limits bound, so a centre drifting against a strong wind is
    followed only as fast as the airspeed allows.  Returns None when no such circle fits the envelope.
    """
    dt = model.slot_s
    v_lo, v_hi = envelope.speed_min_m_s, envelope.speed_max_m_s
    v_rel = 0.5 * (v_lo + v_hi)
    # chord of the circle per slot at v_rel; its change per waypoint is 2 v_rel dt sin(phi/2)
    sin_half = min(1.0, 0.95 * turn_chord_m(envelope, dt) / (2.0 * v_rel * dt))
    phi = 2.0 * math.asin(sin_half)
    if phi <= 1e-6:
        return None
    drift = np.asarray(drift_m_s, dtype=float).copy()
    drift[2] = 0.0
    wind = np.zeros(3)
    wind[:2] = envelope.wind_en_m_s(envelope.datum_amsl_m + z_m)
    drift = drift - wind                       # the drift through the air
    w = float(np.linalg.norm(drift))
    # airspeed varies by +-w around v_rel and changes by at most w*phi per waypoint
    w_max = min(0.95 * 0.5 * (v_hi - v_lo), 0.95 * envelope.speed_change_m_s / max(phi, 1e-9))
    if w > w_max:
        drift *= w_max / w
    drift = drift + wind                       # over the ground
    chord = 2.0 * math.sin(phi / 2.0)
    radius = v_rel * dt / chord
    k = np.arange(model.slots + 1)
    ang = phi * k
    pos = np.zeros((model.slots + 1, 3))
    pos[:, 0] = center0_m[0] + radius * np.cos(ang) + drift[0] * k * dt
    pos[:, 1] = center0_m[1] + radius * np.sin(ang) + drift[1] * k * dt
    pos[:, 2] = z_m
    return pos if _feasible(model, envelope, pos) else None


def _weave(model: LinkModel, envelope: FlightEnvelope, z_m: float) -> np.ndarray | None:
    """A weave along the ship's course that keeps up with a ship slower than the speed floor, at a constant
    airspeed v: the heading steps by theta through theta, ..., a theta and back to 0, then to the other
    side, so that the mean forward speed ``v mean(cos psi)`` is the ship's — the smallest amplitude a, at
    the lowest v, whose theta (found by bisection) stays inside the turn limit — centred on the ship's
    track: an operator's "S-turns along the ship".  In a wind the weave is flown in the air mass: it keeps
    up with the ship's motion *through the air* (its velocity over the ground minus the wind at the weave's
    altitude), and the wind carries the whole pattern — a ship steaming into a 5 m/s headwind is a ship 5 m/s
    faster through the air, which a weave at the floor follows with shallow turns; over the ground the
    weave would fall behind.  None when no weave fits or the ship is fast enough through the air to fly
    straight."""
    dt = model.slot_s
    t_end = model.slots * dt
    ship0 = ship_position_at(model, [0.0])[0]
    wind = np.zeros(3)
    if envelope.windy:
        wind[:2] = envelope.wind_en_m_s(envelope.datum_amsl_m + z_m)
    course = ship_position_at(model, [t_end])[0] - ship0 - wind * t_end     # through the air
    speed = float(np.linalg.norm(course[:2])) / t_end
    v_lo, v_hi = envelope.speed_min_m_s, envelope.speed_max_m_s
    if speed >= v_lo or speed <= 0.0:
        return None
    chord = 0.95 * turn_chord_m(envelope, dt)          # the turn limit bounds the chord between legs

    def pattern(a: int, theta: float) -> np.ndarray:
        up = [k * theta for k in range(1, a + 1)] + [k * theta for k in range(a - 1, -1, -1)]
        return np.array(up + [-x for x in up])

    found = None
    for a in range(1, 8):                                 # the narrowest weave first, at the lowest speed
        for v in np.linspace(v_lo, v_hi, 25):
            theta_max = 2.0 * math.asin(min(1.0, chord / (2.0 * v * dt)))
            want = speed / v                              # mean(cos psi) that keeps up with the ship
            if not float(np.mean(np.cos(pattern(a, theta_max)))) <= want < 1.0:
                continue
            lo, hi = 0.0, theta_max                       # mean(cos) falls as theta grows: bisection
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if float(np.mean(np.cos(pattern(a, mid)))) > want else (lo, mid)
            found = (pattern(a, 0.5 * (lo + hi)), float(v))
            break
        if found:
            break
    if found is None:
        return None
    psi, v = found
    ux, uy = course[0] / np.linalg.norm(course[:2]), course[1] / np.linalg.norm(course[:2])
    heads = np.resize(psi, model.slots)
    steps = np.column_stack([np.cos(heads), np.sin(heads)]) * v * dt      # (along, across), in the air
    rel = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    rel[:, 1] -= rel[:len(psi), 1].mean()                                # centred on the track
    rel[:, 0] -= rel[:, 0].mean() - speed * 0.5 * t_end                  # level with the ship on average
    drift = wind[:2] * (np.arange(model.slots + 1) * dt)[:, None]         # the air mass carries the pattern
    pos = np.zeros((model.slots + 1, 3))
    pos[:, 0] = ship0[0] + rel[:, 0] * ux - rel[:, 1] * uy + drift[:, 0]
    pos[:, 1] = ship0[1] + rel[:, 0] * uy + rel[:, 1] * ux + drift[:, 1]
    pos[:, 2] = z_m
    return pos if _feasible(model, envelope, pos) else None


def waypoint_starts(model: LinkModel, envelope: FlightEnvelope,
                    fractions: dict[float, str]) -> list[tuple[str, np.ndarray]]:
    """Flyable starts: per blend fraction the straight blend if it is flyable, else an orbit
    drifting along it; and a stationary orbit above the middle of the ship's route."""
    z = model.altitude_min_m + envelope.altitude_margin_m
    out = []
    t_mid = 0.5 * model.slots * model.slot_s
    ship_v = (ship_position_at(model, [model.slots * model.slot_s])[0] - model.ship_m[0]) / (model.slots * model.slot_s)
    for f, name in fractions.items():
        pos = _straight(model, envelope, f, z)
        if _feasible(model, envelope, pos):
            out.append((name, pos))
            continue
        center = model.tbs_m + f * (model.ship_m[0] - model.tbs_m)
        orb = _orbit(model, envelope, center, f * ship_v, z)
        if orb is not None:
            out.append((f"{name} (orbit)", orb))
    mid = model.tbs_m + 1.0 * (ship_position_at(model, [t_mid])[0] - model.tbs_m)
    orb = _orbit(model, envelope, mid, np.zeros(3), z)
    if orb is not None:
        out.append(("orbit over the route's middle", orb))
    weave = _weave(model, envelope, z)
    if weave is not None:
        out.append(("weave along the ship's track", weave))
    return out
