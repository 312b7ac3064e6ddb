"""Kinematic fixed-wing state and one integration step (explicit Euler), flown with the laws of
:mod:`uavplan.arduplane` (TECS speed and height, roll response, NAV_TAKEOFF).

Position (north, east, up; local frame, m), true airspeed, heading from north (clockwise), bank
(positive turns right) and climb rate.  ``heading' = g n sin(bank) / V`` (n the load factor the airframe
pulls, :func:`load_factor`); the air velocity's direction (the course through the air) follows the heading
with the airframe's slip lag PERF_SLIP_TCONST; the ground velocity is the air velocity
``V cos(gamma) (cos chi, sin chi)`` plus the wind.  The bank follows ArduPlane's roll controller
(desired rate = error / RLL2SRV_TCONST, limited to RLL2SRV_RMAX) through the airframe's roll-rate lag
PERF_ROLL_RATE_TCONST.  PERF_ROLL_RATE_TCONST 0.19 s and PERF_SLIP_TCONST 0.22 s were fitted to ArduPilot
SITL's plane flying a weave at 25 Hz (roll within 0.9 deg rms of its log, against 2.3 deg for a first-order
roll; the slip ``course - yaw = 0.22 s x yaw rate`` within 0.95 deg rms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from uavplan.arduplane.takeoff import TakeoffRoll
from uavplan.arduplane.tecs import G_M_S2, HeightDemand, SpeedLoop, climb_rate_m_s, eas2tas, reading_of_tas_m_s
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import STILL_AIR, Air

__all__ = ["Aircraft", "load_factor"]


@dataclass
class Aircraft:
    """The simulated aircraft."""

    north_m: float
    east_m: float
    up_m: float
    speed: SpeedLoop
    heading_rad: float
    bank_rad: float = 0.0
    course_rad: float = math.nan    # the air velocity's direction: it lags the heading by the slip (nan: = heading)
    roll_rate_rad_s: float = 0.0
    climb_m_s: float = 0.0
    height: HeightDemand | None = None
    takeoff: TakeoffRoll | None = field(default=None)
    datum_amsl_m: float = 0.0     # altitude of the local frame's z = 0 above mean sea level
    air: Air = STILL_AIR          # the wind and the temperature it flies in
    progress: float = 1.0         # the horizontal share of the air path's speed lost to nothing but a porpoise
    _ratio_alt_m: float = field(default=math.inf, repr=False)
    _ratio: float = field(default=1.0, repr=False)

    def __post_init__(self) -> None:
        if math.isnan(self.course_rad):
            self.course_rad = self.heading_rad

    def eas2tas(self, p: AutopilotParams) -> float:
        """TAS/EAS here, recomputed every 2 m of height."""
        if abs(self.up_m - self._ratio_alt_m) > 2.0:
            self._ratio_alt_m = self.up_m
            self._ratio = eas2tas(p, self.datum_amsl_m + self.up_m, self.air)
        return self._ratio

    def reported_airspeed_m_s(self, p: AutopilotParams) -> float:
        """The airspeed ArduPlane reads and commands refer to [m/s, EAS] (its sensor's, bias included)."""
        return reading_of_tas_m_s(p, self.speed.airspeed_m_s, self.eas2tas(p))

    @property
    def airspeed_m_s(self) -> float:
        return self.speed.airspeed_m_s

    def wind_en_m_s(self) -> tuple[float, float]:
        """(east, north) wind [m/s] where the aircraft is (the project's wind convention, as :class:`Air`'s)."""
        return self.air.wind_en_m_s(self.datum_amsl_m + self.up_m)

    def ground_velocity(self, wind_e_m_s: float, wind_n_m_s: float) -> tuple[float, float]:
        """(north, east) ground velocity [m/s] (MAVLink's vx, vy) in the (east, north) wind ``wind_e_m_s``,
        ``wind_n_m_s``."""
        v = self.speed.airspeed_m_s
        ratio = self.climb_m_s / v if v > 0 else 0.0
        cos_g = math.sqrt(max(0.0, 1.0 - ratio * ratio)) * self.progress
        return (v * cos_g * math.cos(self.course_rad) + wind_n_m_s,
                v * cos_g * math.sin(self.course_rad) + wind_e_m_s)

    def start_takeoff(self) -> None:
        self.takeoff = TakeoffRoll()
        self.height = None

    def end_takeoff(self, p: AutopilotParams) -> None:
        """TECS takes over: its height demand starts here, with the post-takeoff offset."""
        self.takeoff = None
        self.height = HeightDemand.at(self.up_m, climb_m_s=self.climb_m_s, p=p)

    def step(self, p: AutopilotParams, *, bank_demand_rad: float, airspeed_target_m_s: float,
             height_target_m: float, ground_vel: tuple[float, float], dt_s: float,
             roll_limit_rad: float, roll_rate_rad_s: float) -> tuple[float, float]:
        """Advance by ``dt_s``; returns (dV/dt [m/s^2], heading rate [rad/s])."""
        phi_dem = max(-roll_limit_rad, min(roll_limit_rad, bank_demand_rad))
        # AP_RollController: the roll rate demanded is the angle error over RLL2SRV_TCONST, limited to
        # RLL2SRV_RMAX; the airframe's roll rate follows it with its rate loop's lag PERF_ROLL_RATE_TCONST
        # (a second-order roll response: it overshoots a step in the bank demand, as SITL's plane does)
        rate_dem = (phi_dem - self.bank_rad) / p.RLL2SRV_TCONST
        rate_dem = max(-roll_rate_rad_s, min(roll_rate_rad_s, rate_dem))
        if p.PERF_ROLL_RATE_TCONST > 0.0:
            self.roll_rate_rad_s += (rate_dem - self.roll_rate_rad_s) * min(dt_s / p.PERF_ROLL_RATE_TCONST, 1.0)
        else:
            self.roll_rate_rad_s = rate_dem
        self.bank_rad += self.roll_rate_rad_s * dt_s
        psidot = G_M_S2 * _turn_factor(p, self.bank_rad) / max(self.speed.airspeed_m_s, 1.0)
        if self.takeoff is not None:
            if not self.takeoff.airborne:
                psidot, self.bank_rad, self.roll_rate_rad_s = 0.0, 0.0, 0.0  # on the ground: wings level
            dvdt, self.climb_m_s = self.takeoff.step(p, self.speed.airspeed_m_s, self.climb_m_s, dt_s)
            self.speed.airspeed_m_s += dvdt * dt_s
            # TECS resets TAS_dem_adj to the demand during a takeoff
            self.speed.demand_m_s = p.clamp_airspeed_m_s(airspeed_target_m_s) * self.eas2tas(p)
        else:
            dvdt = self.speed.step(p, airspeed_target_m_s, dt_s, self.eas2tas(p))
            if self.height is None:
                self.height = HeightDemand.at(self.up_m)
            demand_m, rate_m_s = self.height.step(p, height_target_m, dt_s)
            self.climb_m_s = climb_rate_m_s(p, self.up_m, demand_m, rate_m_s, self.speed.airspeed_m_s)
        self.progress = porpoise_progress(p, self.speed.airspeed_m_s, self.eas2tas(p)) if self.takeoff is None else 1.0
        self.heading_rad += psidot * dt_s
        # the airframe slips in a turn: its air velocity follows the heading with PERF_SLIP_TCONST (on the ground
        # and with 0, at once)
        if p.PERF_SLIP_TCONST > 0.0 and (self.takeoff is None or self.takeoff.airborne):
            self.course_rad += (self.heading_rad - self.course_rad) * min(dt_s / p.PERF_SLIP_TCONST, 1.0)
        else:
            self.course_rad = self.heading_rad
        self.up_m += self.climb_m_s * dt_s
        self.north_m += ground_vel[0] * dt_s
        self.east_m += ground_vel[1] * dt_s
        return dvdt, psidot



def porpoise_progress(p: AutopilotParams, tas_m_s: float, eas2tas_ratio: float) -> float:
    """The share of the airspeed left for horizontal progress by the airframe's porpoise: below its clean airspeed
    (PERF_CLEAN_AIRSPEED, EAS) ArduPlane's TECS holds the speed but the airframe's pitch oscillates (a phugoid its
    loops excite), climbing and sinking by PERF_PORPOISE_CLIMB_M_S rms about the level path — a path that long
    covers ``1 - sigma^2 / (2 V^2)`` of the ground a level one does (the mean of cos(gamma)); 1 above it, and for
    an airframe that does not porpoise (0)."""
    sigma = p.PERF_PORPOISE_CLIMB_M_S
    if sigma <= 0.0 or p.PERF_CLEAN_AIRSPEED <= 0.0 or tas_m_s <= 1.0:
        return 1.0
    if tas_m_s / eas2tas_ratio >= p.PERF_CLEAN_AIRSPEED:
        return 1.0
    return max(0.5, 1.0 - 0.5 * (sigma / tas_m_s) ** 2)


def load_factor(p: AutopilotParams, bank_rad: float) -> float:
    """The load factor the airframe pulls in a bank: ``n = 1 + PERF_TURN_LOAD (1/cos(bank) - 1)``
    (PERF_TURN_LOAD 1: a coordinated turn, ``1/cos(bank)``; 0: lift equal to the weight, as ArduPilot
    SITL's plane flies).  The one owner of this number: the turn, the envelope and the reports."""
    return 1.0 + p.PERF_TURN_LOAD * (1.0 / math.cos(bank_rad) - 1.0)


def _turn_factor(p: AutopilotParams, bank_rad: float) -> float:
    """Horizontal acceleration over g in a bank: ``n sin(bank)`` (``tan(bank)`` coordinated, ``sin(bank)``
    with lift equal to the weight)."""
    return load_factor(p, bank_rad) * math.sin(bank_rad)
