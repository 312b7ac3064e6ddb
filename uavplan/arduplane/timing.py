"""Mission timing from the autopilot model: when a launched mission reaches its waypoints.

The exporter times its launch with :func:`time_to_waypoint_s` and the check reads the planned
launch lead back the same way, so both use the simulator's own flight of the mission — takeoff
at full throttle along the launch heading, the turn onto the transit, the climb spread along
it — and not a second, simpler formula.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from uavplan.arduplane.flight import fly_mission
from uavplan.arduplane.l1 import l1_distance_m
from uavplan.arduplane.mission import Mission
from uavplan.arduplane.tecs import SpeedLoop, eas2tas, reading_of_tas_m_s, tas_of_command_m_s
from uavplan.errors import MissionValidationError
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["time_to_waypoint_s", "leg_time_s", "ground_speed_m_s", "air_speed_m_s", "eas_for_time_m_s",
           "leg_speed_commands", "settled_tas_m_s", "lead_in_length_m", "speed_settle", "LEG_STEP_S"]

LEG_STEP_S = 0.1
"""Integration step [s] of the leg timing model."""


def time_to_waypoint_s(mission: Mission, frame: LocalFrame, params: AutopilotParams, seq: int, *,
                       launch_heading_deg: float = 0.0, dt_s: float = 0.02, air: Air | None = None) -> float:
    """Seconds from launch (arming in AUTO) to the arrival at waypoint ``seq``, in ``air`` (default calm).

    Arrival is the switch time plus the distance left at the switch over the ground speed
    (:attr:`uavplan.arduplane.flight.WaypointEvent.arrival_t_s`).
    """
    track = fly_mission(mission, frame, params, stop_after_seq=seq, launch_heading_deg=launch_heading_deg,
                        dt_s=dt_s, record_every=50, air=air)
    event = next((w for w in track.waypoints if w.seq == seq), None)
    if event is None or event.arrival_t_s is None:
        where = "calm air" if air is None or air.calm else f"the forecast wind ({air.describe()})"
        raise MissionValidationError(f"mission item {seq} is never reached in {where} ({track.ended}): "
                                     "the mission cannot be timed")
    return float(event.arrival_t_s)


def ground_speed_m_s(tas_m_s: float, wind_along_m_s: float, wind_cross_m_s: float) -> float:
    """Speed along a track [m/s] flown at ``tas_m_s`` in a wind with these components along and across
    it (the wind triangle: the crosswind is crabbed into); 0 when the crosswind exceeds the airspeed."""
    if wind_along_m_s == 0.0 and wind_cross_m_s == 0.0:
        return tas_m_s
    return max(wind_along_m_s + math.sqrt(max(tas_m_s * tas_m_s - wind_cross_m_s * wind_cross_m_s, 0.0)), 0.0)


def air_speed_m_s(ground_speed_m_s: float, wind_along_m_s: float, wind_cross_m_s: float) -> float:
    """The true airspeed [m/s] that makes ``ground_speed_m_s`` along a track in that wind."""
    if wind_along_m_s == 0.0 and wind_cross_m_s == 0.0:
        return ground_speed_m_s
    return math.hypot(ground_speed_m_s - wind_along_m_s, wind_cross_m_s)


def leg_time_s(p: AutopilotParams, loop: SpeedLoop, command_eas_m_s: float, length_m: float, alt0_amsl_m: float,
               alt1_amsl_m: float, *, dt_s: float = LEG_STEP_S, max_time_s: float = 3600.0,
               wind_along_m_s: float = 0.0, wind_cross_m_s: float = 0.0, air: Air | None = None) -> float:
    """Seconds to fly ``length_m`` along a straight leg with TECS's speed loop ``loop`` (advanced in place)
    commanded to ``command_eas_m_s``; the altitude (for EAS -> TAS, in ``air``'s temperature) moves
    linearly along the leg; the wind's components along and across the leg set the ground speed."""
    s = 0.0
    t = 0.0
    ratio = eas2tas(p, 0.5 * (alt0_amsl_m + alt1_amsl_m), air)  # over one leg the ratio changes by < 0.1 %
    while s < length_m and t < max_time_s:
        v0 = loop.airspeed_m_s
        loop.step(p, command_eas_m_s, dt_s, ratio)
        v = ground_speed_m_s(0.5 * (v0 + loop.airspeed_m_s), wind_along_m_s, wind_cross_m_s)
        if s + v * dt_s >= length_m:
            return t + (length_m - s) / max(v, 1e-6)
        s += v * dt_s
        t += dt_s
    return t


def eas_for_time_m_s(time_s_at: Callable[[float], float], target_s: float, lo_m_s: float, hi_m_s: float, *,
                     tol_m_s: float = 0.0, iterations: int = 40) -> float:
    """The airspeed command [m/s, EAS] in [lo, hi] that flies a stretch in ``target_s``: bisection on
    ``time_s_at(EAS)``, which falls as the EAS rises; ``hi`` when even ``hi`` is too slow, ``lo`` when even
    ``lo`` is too fast.  The one arrive-on-time solver: the exporter's leg commands and ``fly --on-time``."""
    lo, hi = lo_m_s, hi_m_s
    if time_s_at(hi) > target_s:
        return hi
    if time_s_at(lo) < target_s:
        return lo
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if time_s_at(mid) > target_s:
            lo = mid
        else:
            hi = mid
        if hi - lo < tol_m_s:
            break
    return 0.5 * (lo + hi)


def leg_speed_commands(p: AutopilotParams, lengths_m: np.ndarray, times_s: np.ndarray, alts_amsl_m: np.ndarray,
                       *, start_tas_m_s: float, max_overcommand_m_s: float | None = None,
                       wind_along_m_s: np.ndarray | None = None, wind_cross_m_s: np.ndarray | None = None,
                       air: Air | None = None,
                       tas_band_m_s: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """EAS commands, one per leg, that keep the waypoint arrivals on time under TECS's speed loop.

    ``lengths_m`` (K,) 3-D leg lengths, ``times_s`` (K,) planned leg times, ``alts_amsl_m`` (K+1,)
    waypoint altitudes; the aircraft enters the first leg at ``start_tas_m_s``, settled.  Leg by
    leg, flying the loop on from the previous leg's end state, the command is found by bisection
    (the leg time is monotone in it) so that the leg ends on time — catching up the lag a speed
    change ramping at TECS's rate leaves.  The command stays within ``max_overcommand_m_s``
    (true airspeed) of the leg's own average speed — catching up greedily over-commands and
    oscillates — and inside [AIRSPEED_MIN, AIRSPEED_MAX]; what it cannot catch up carries over to
    the next leg.  ``wind_along_m_s`` / ``wind_cross_m_s`` (K,) are each leg's wind components (the
    forecast's, at the leg's altitude), ``air`` the temperature.  Returns (commands [m/s EAS], arrival
    error at the end of each leg [s]).
    """
    lengths_m = np.asarray(lengths_m, dtype=float)
    w_along = np.zeros(len(lengths_m)) if wind_along_m_s is None else np.asarray(wind_along_m_s, dtype=float)
    w_cross = np.zeros(len(lengths_m)) if wind_cross_m_s is None else np.asarray(wind_cross_m_s, dtype=float)
    loop = SpeedLoop(demand_m_s=start_tas_m_s, airspeed_m_s=start_tas_m_s)
    commands = np.zeros(len(lengths_m))
    errors = np.zeros(len(lengths_m))
    late_s = 0.0
    for k, (length, t_plan) in enumerate(zip(lengths_m, times_s)):
        a0, a1 = float(alts_amsl_m[k]), float(alts_amsl_m[k + 1])
        ratio = eas2tas(p, 0.5 * (a0 + a1), air)
        target_s = t_plan - late_s
        along, cross = float(w_along[k]), float(w_cross[k])

        def time_for(u: float) -> float:
            trial = SpeedLoop(demand_m_s=loop.demand_m_s, airspeed_m_s=loop.airspeed_m_s)
            return leg_time_s(p, trial, u, length, a0, a1, wind_along_m_s=along, wind_cross_m_s=cross, air=air)

        lo, hi = p.AIRSPEED_MIN, p.AIRSPEED_MAX
        if tas_band_m_s is not None and tas_band_m_s[0] / ratio <= tas_band_m_s[1] / ratio:
            lo, hi = max(lo, tas_band_m_s[0] / ratio), min(hi, tas_band_m_s[1] / ratio)
            lo = min(lo, hi)
        if max_overcommand_m_s is not None:
            v_leg = air_speed_m_s(length / t_plan, along, cross)
            lo = max(lo, (v_leg - max_overcommand_m_s) / ratio)
            hi = min(hi, (v_leg + max_overcommand_m_s) / ratio)
            if lo > hi:
                lo = hi = p.clamp_airspeed_m_s(v_leg / ratio)
        u = eas_for_time_m_s(time_for, target_s, lo, hi, tol_m_s=2e-3)
        commands[k] = u
        late_s += leg_time_s(p, loop, u, length, a0, a1, wind_along_m_s=along, wind_cross_m_s=cross, air=air) - t_plan
        errors[k] = late_s
    return commands, errors


def settled_tas_m_s(p: AutopilotParams, command_eas_m_s: float, alt_amsl_m: float, air: Air | None = None) -> float:
    """The true airspeed TECS settles at for a command (clamped to the airspeed range)."""
    return tas_of_command_m_s(p, command_eas_m_s, eas2tas(p, alt_amsl_m, air))


SETTLED_M_S = 0.05
"""An airspeed this close to its demand counts as settled [m/s]."""


def speed_settle(p: AutopilotParams, from_tas_m_s: float, to_tas_m_s: float, eas2tas_ratio: float, *,
                 wind_along_m_s: float = 0.0, wind_cross_m_s: float = 0.0, dt_s: float = LEG_STEP_S,
                 max_time_s: float = 3600.0) -> tuple[float, float]:
    """(seconds, ground distance [m]) for TECS's speed loop to take the airspeed from ``from_tas_m_s``
    (settled) to within :data:`SETTLED_M_S` of ``to_tas_m_s`` (both true airspeeds), flown along a
    track with these wind components: the deceleration from a fast transit is limited to
    ``0.5 g TECS_SINK_MIN / V`` and takes minutes, and in a tailwind it covers more ground."""
    loop = SpeedLoop(demand_m_s=from_tas_m_s, airspeed_m_s=from_tas_m_s)
    target_eas = reading_of_tas_m_s(p, to_tas_m_s, eas2tas_ratio)
    target_tas = tas_of_command_m_s(p, target_eas, eas2tas_ratio)
    t = s = 0.0
    while abs(loop.airspeed_m_s - target_tas) > SETTLED_M_S and t < max_time_s:
        v0 = loop.airspeed_m_s
        loop.step(p, target_eas, dt_s, eas2tas_ratio)
        s += ground_speed_m_s(0.5 * (v0 + loop.airspeed_m_s), wind_along_m_s, wind_cross_m_s) * dt_s
        t += dt_s
    return t, s


def lead_in_length_m(p: AutopilotParams, first_tas_m_s: float, from_tas_m_s: float, slot_s: float, *,
                     eas2tas_ratio: float = 1.0, wind_along_m_s: float = 0.0, wind_cross_m_s: float = 0.0) -> float:
    """A straight approach long enough to settle the L1 track and the speed before service starts: at least
    one slot and three L1 distances (at the first leg's ground speed), and the ground TECS's speed loop
    covers from the transit's true airspeed ``from_tas_m_s`` to the first leg's ``first_tas_m_s``
    (:func:`speed_settle`, in the first leg's wind) plus two TECS time constants at the first leg's speed."""
    ground_m_s = max(ground_speed_m_s(first_tas_m_s, wind_along_m_s, wind_cross_m_s), 1.0)
    l1_m = l1_distance_m(p.NAVL1_PERIOD, p.NAVL1_DAMPING, ground_m_s)
    _, settle_m = speed_settle(p, from_tas_m_s, first_tas_m_s, eas2tas_ratio, wind_along_m_s=wind_along_m_s,
                               wind_cross_m_s=wind_cross_m_s)
    return max(ground_m_s * slot_s, 3.0 * l1_m, settle_m + ground_m_s * 2.0 * p.TECS_TIME_CONST)
