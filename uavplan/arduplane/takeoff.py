"""ArduPlane's NAV_TAKEOFF (``ArduPlane/commands_logic.cpp``: ``do_takeoff`` / ``verify_takeoff``).

* The aircraft rolls and climbs along the heading it has when the takeoff starts (the GPS
  course is locked once it moves: ``steer_state.hold_course_cd``); the item's latitude and
  longitude are not used (``next_WP_loc = home + 10``).
* Throttle goes to maximum TKOFF_THR_DELAY tenths of a second after the start; TECS holds
  the pitch up, so the climb is flown at full throttle: the airframe's performance, not a
  parameter, sets it (``PERF_*``: acceleration from standstill, the airspeed and climb rate
  of the full-throttle climb, the airspeed at which it leaves the ground).
* The takeoff is complete once the height above home exceeds the item's altitude; then
  ``next_WP_loc = prev_WP_loc = current_loc`` and the next waypoint is flown *without*
  cross-tracking, straight from wherever the aircraft is (``auto_state.next_wp_crosstrack =
  false``), with TECS's height demand starting at the current height plus
  ``climb rate * TECS_HDEM_TCONST`` (``_post_TO_hgt_offset``).

Acceleration: ``dV/dt = PERF_TKOFF_ACCEL * (1 - (V/PERF_TKOFF_AIRSPEED)^2)`` (thrust falling
off against drag); after lift-off the climb rate builds up to PERF_TKOFF_CLIMB with the
rotation time constant ROTATE_TCONST_S.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavplan.model.vehicle import AutopilotParams

__all__ = ["TakeoffRoll", "ROTATE_TCONST_S"]

ROTATE_TCONST_S = 0.8
"""Time constant [s] of the climb rate's build-up after lift-off (SITL plane: ~2 s to full climb)."""


@dataclass
class TakeoffRoll:
    """State of a takeoff: time since its start [s] and whether the aircraft is airborne."""

    elapsed_s: float = 0.0
    airborne: bool = False

    def step(self, p: AutopilotParams, airspeed_m_s: float, climb_m_s: float, dt_s: float) -> tuple[float, float]:
        """(dV/dt [m/s^2], climb rate [m/s]) for the next ``dt_s``."""
        self.elapsed_s += dt_s
        if self.elapsed_s < 0.1 * p.TKOFF_THR_DELAY:
            return 0.0, 0.0
        ratio = airspeed_m_s / p.PERF_TKOFF_AIRSPEED
        dvdt = p.PERF_TKOFF_ACCEL * (1.0 - ratio * abs(ratio))
        if not self.airborne and airspeed_m_s >= p.PERF_ROTATE_AIRSPEED:
            self.airborne = True
        if not self.airborne:
            return dvdt, 0.0
        climb = climb_m_s + (p.PERF_TKOFF_CLIMB - climb_m_s) * min(1.0, dt_s / ROTATE_TCONST_S)
        return dvdt, climb
