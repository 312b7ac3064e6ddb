"""Longitudinal control like ArduPlane's TECS (``libraries/AP_TECS/AP_TECS.cpp``), reduced to
what shapes a flown path and its timing.

Speed (``_update_speed_demand``): the commanded airspeed is clamped to [AIRSPEED_MIN,
AIRSPEED_MAX]; the demand TECS works with, ``TAS_dem_adj``, moves towards it no faster than
``+0.5*g*TECS_CLMB_MAX/V`` and ``-0.5*g*TECS_SINK_MIN/V`` ("50 % of the maximum energy rate").  TECS feeds the
demand's rate forward, so the airspeed follows the
ramp itself; an error between airspeed and demand (after a takeoff at full throttle, say)
decays through both energy loops, the throttle's (total energy) and the pitch's (energy
balance), each with TECS_TIME_CONST, i.e. with ``TECS_TIME_CONST/2``.

Height (``_update_height_demand``): the waypoint's target height (sloped along the leg, see
:func:`slope_target_m`) is averaged over two samples, rate limited to
[-TECS_SINK_MAX, TECS_CLMB_MAX], and low-pass filtered with TECS_HDEM_TCONST; the filtered
demand's rate is fed forward and the height error corrected with TECS_TIME_CONST.  The climb
rate is limited by TECS_CLMB_MAX / TECS_SINK_MAX and the pitch limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["G_M_S2", "eas2tas", "isa_eas2tas", "speed_rate_limits_m_s2", "pitot_bias_factor", "tas_of_command_m_s",
           "reading_of_tas_m_s", "SpeedLoop", "HeightDemand", "climb_rate_m_s", "slope_target_m",
           "transit_climb_m"]

SPEED_ERROR_TCONST_FRACTION = 0.25
"""An airspeed error decays with this fraction of TECS_TIME_CONST (see the module docstring)."""

G_M_S2 = 9.80665
"""Standard gravity [m/s^2] (ArduPilot's GRAVITY_MSS)."""


ISA_LAPSE_K_M = 0.0065
ISA_GAS_CONSTANT = 287.26
SSL_AIR_DENSITY = 1.225
SSL_PRESSURE_PA = 101325.0
ISA_TEMPERATURE_C = 15.0


def isa_eas2tas(alt_amsl_m: float) -> float:
    """True over equivalent airspeed of the ISA (1976) atmosphere at ``alt_amsl_m``.

    ``AP_Baro::get_EAS2TAS_for_alt_amsl``: what ArduPilot SITL's physics flies and its pitot divides by.
    """
    h = max(min(alt_amsl_m, 11000.0), -500.0)
    pressure = SSL_PRESSURE_PA * (1.0 - ISA_LAPSE_K_M * h / 288.15) ** 5.25588
    temp_k = ISA_TEMPERATURE_C + 273.15 - ISA_LAPSE_K_M * h
    return math.sqrt(SSL_AIR_DENSITY / (pressure / (ISA_GAS_CONSTANT * temp_k)))


def eas2tas(p: AutopilotParams, alt_amsl_m: float, air: Air | None = None) -> float:
    """True airspeed flown over the airspeed ArduPlane holds, at ``alt_amsl_m``.

    Airspeed commands, AIRSPEED_MIN/MAX and the airspeed ArduPlane reports are the airspeed its
    sensor reads, an equivalent airspeed (EAS); the aircraft moves through the air at the true
    airspeed ``TAS = EAS * sqrt(rho_0 / rho)`` (``AP_Baro::get_EAS2TAS``): +1.5 % at 1 km, +16 % at
    3 km.  Pressure from the ISA standard atmosphere, temperature from BARO_GND_TEMP (15 degC, the
    ISA, when 0) with the ISA lapse rate — or the ``air``'s own sea-level temperature when it has one
    (the air the aircraft really flies in: ISA + 20 degC at 3 km is 3.6 % more true airspeed for the
    same EAS).

    The sensor itself: the aircraft holds the airspeed its sensor *reads*, so a sensor that reads
    low flies the aircraft fast.  ArduPilot reads ``sqrt(ARSPD_RATIO * pressure)`` from a pitot
    whose true ratio is PERF_ARSPD_RATIO (``AP_Airspeed``): the aircraft flies
    ``sqrt(PERF_ARSPD_RATIO / ARSPD_RATIO)`` of the commanded EAS (SITL: SIM_ARSPD_RATIO 1.99 against
    ARSPD_RATIO 2, -0.25 %); and with PERF_ARSPD_EAS2TAS = 1 the sensor reads the equivalent
    airspeed divided by the ISA EAS2TAS at
    the aircraft's altitude, as ArduPilot SITL's simulated pitot does (``SITL_State::_update_airspeed``
    in ``sitl_airspeed.cpp`` takes the EAS of ``SIM_Aircraft::update_eas_airspeed`` for a true
    airspeed and divides it by ``get_EAS2TAS_for_alt_amsl`` once more): SITL's plane flies
    EAS2TAS(h) faster than commanded, 0.7 % at 150 m, 2 % at 400 m, 7 % at 1.4 km — the bias the
    simulator once absorbed in a fitted ratio of 1.005.  A real sensor: 0.
    """
    h = max(min(alt_amsl_m, 11000.0), -500.0)
    pressure = SSL_PRESSURE_PA * (1.0 - ISA_LAPSE_K_M * h / 288.15) ** 5.25588
    ground_c = p.BARO_GND_TEMP if p.BARO_GND_TEMP != 0.0 else ISA_TEMPERATURE_C
    if air is not None and air.sea_level_temperature_c is not None:
        ground_c = air.sea_level_temperature_c
    temp_k = ground_c + 273.15 - ISA_LAPSE_K_M * h
    ratio = math.sqrt(SSL_AIR_DENSITY / (pressure / (ISA_GAS_CONSTANT * temp_k)))
    sensor = isa_eas2tas(h) ** p.PERF_ARSPD_EAS2TAS if p.PERF_ARSPD_EAS2TAS else 1.0
    return math.sqrt(p.PERF_ARSPD_RATIO / p.ARSPD_RATIO) * ratio * sensor


def pitot_bias_factor(p: AutopilotParams, eas_m_s: float) -> float:
    """How much faster than its reading the aircraft flies because of a zero-offset bias of its pitot:
    ``sqrt(1 + ARSPD_RATIO * PERF_ARSPD_BIAS_PA / EAS^2)``.

    ArduPilot reads ``EAS^2 = ARSPD_RATIO * (dp - offset)`` with the offset calibrated at rest.  ArduPilot
    SITL's sensor adds uniform noise of +-SIM_ARSPD_RND Pa to the pressure and reports its magnitude
    (``sitl_airspeed.cpp``: ``sqrtf(fabsf(ratio * (dp + noise * rand_float())))``): at rest the noise is
    rectified, its mean RND/2 is taken for the zero, and in flight every reading is RND/2 Pa low — 0.4 %
    at 16 m/s, 0.2 % at 22 m/s (measured on SITL's straight flights: 0.37 % and 0.18 %).  A real,
    calibrated sensor: 0."""
    if p.PERF_ARSPD_BIAS_PA == 0.0:
        return 1.0
    e = max(eas_m_s, 1.0)
    return math.sqrt(1.0 + p.ARSPD_RATIO * p.PERF_ARSPD_BIAS_PA / (e * e))


def tas_of_command_m_s(p: AutopilotParams, command_eas_m_s: float, eas2tas_ratio: float) -> float:
    """The true airspeed [m/s] TECS settles at for an airspeed command [m/s, EAS] (clamped to the airspeed
    range), with ``eas2tas_ratio`` from :func:`eas2tas` at the aircraft's altitude and the sensor's bias."""
    eas = p.clamp_airspeed_m_s(command_eas_m_s)
    return eas * eas2tas_ratio * pitot_bias_factor(p, eas)


def reading_of_tas_m_s(p: AutopilotParams, tas_m_s: float, eas2tas_ratio: float) -> float:
    """The airspeed the aircraft's sensor reads [m/s, EAS] at a true airspeed: :func:`tas_of_command_m_s`'s
    inverse, ``sqrt((TAS / ratio)^2 - ARSPD_RATIO * PERF_ARSPD_BIAS_PA)``."""
    e = tas_m_s / eas2tas_ratio
    if p.PERF_ARSPD_BIAS_PA == 0.0:
        return e
    return math.sqrt(max(e * e - p.ARSPD_RATIO * p.PERF_ARSPD_BIAS_PA, 0.0))


def speed_rate_limits_m_s2(p: AutopilotParams, airspeed_m_s: float) -> tuple[float, float]:
    """(acceleration, deceleration) limits [m/s^2] of TECS's speed demand at this airspeed."""
    v = max(airspeed_m_s, 1.0)
    return 0.5 * G_M_S2 * p.TECS_CLMB_MAX / v, 0.5 * G_M_S2 * p.TECS_SINK_MIN / v


@dataclass
class SpeedLoop:
    """TECS's rate-limited speed demand and the airspeed that follows it.

    demand_m_s : float — ``TAS_dem_adj``, true airspeed [m/s]
    airspeed_m_s : float — the aircraft's true airspeed [m/s]
    """

    demand_m_s: float
    airspeed_m_s: float

    def step(self, p: AutopilotParams, target_eas_m_s: float, dt_s: float, eas2tas_ratio: float = 1.0) -> float:
        """Advance by ``dt_s`` towards the commanded (equivalent) airspeed; returns dV/dt [m/s^2].

        The state is in true airspeed: the command and its limits are converted with ``eas2tas_ratio``.
        """
        target = tas_of_command_m_s(p, target_eas_m_s, eas2tas_ratio)
        up, down = speed_rate_limits_m_s2(p, self.airspeed_m_s)
        delta = target - self.demand_m_s
        rate = max(-down, min(up, delta / dt_s))
        self.demand_m_s += rate * dt_s
        dvdt = rate + (self.demand_m_s - self.airspeed_m_s) / (SPEED_ERROR_TCONST_FRACTION * p.TECS_TIME_CONST)
        self.airspeed_m_s += dvdt * dt_s
        return dvdt


def slope_target_m(p: AutopilotParams, prev_alt_m: float, next_alt_m: float, proportion: float) -> float:
    """ArduPlane's target altitude along a leg (``setup_alt_slope`` / ``set_target_altitude_proportion``).

    The target moves linearly from the previous waypoint's altitude to the next one's with
    the fraction of the leg flown, unless the change is smaller than ALT_SLOPE_MIN, in which
    case the next altitude is the target at once.
    """
    offset = next_alt_m - prev_alt_m
    if p.ALT_SLOPE_MIN <= 0 or abs(offset) < p.ALT_SLOPE_MIN:
        return next_alt_m
    frac = min(max(proportion, 0.0), 1.0)
    return next_alt_m - offset * (1.0 - frac)


@dataclass
class HeightDemand:
    """TECS's height demand: two-point average, rate limit, first-order filter (TECS_HDEM_TCONST)."""

    input_prev_m: float
    rate_limited_m: float
    filtered_m: float
    post_takeoff_offset_m: float = 0.0

    @classmethod
    def at(cls, height_m: float, *, climb_m_s: float = 0.0, p: AutopilotParams | None = None) -> "HeightDemand":
        """A demand starting at ``height_m``; after a takeoff TECS adds ``climb * TECS_HDEM_TCONST``
        (decaying with the filter) so the aircraft does not push its nose down to level off."""
        offset = climb_m_s * p.TECS_HDEM_TCONST if p is not None else 0.0
        return cls(input_prev_m=height_m, rate_limited_m=height_m, filtered_m=height_m,
                   post_takeoff_offset_m=offset)

    def step(self, p: AutopilotParams, target_m: float, dt_s: float) -> tuple[float, float]:
        """(height demand [m], its rate [m/s]) after ``dt_s`` with the waypoint target ``target_m``."""
        avg = 0.5 * (target_m + self.input_prev_m)
        self.input_prev_m = target_m
        step_m = avg - self.rate_limited_m
        self.rate_limited_m += max(-p.TECS_SINK_MAX * dt_s, min(p.TECS_CLMB_MAX * dt_s, step_m))
        tconst = max(p.TECS_HDEM_TCONST, dt_s)
        rate = (self.rate_limited_m - self.filtered_m) / tconst
        coef = min(dt_s / (dt_s + tconst), 1.0)
        self.filtered_m = self.rate_limited_m * coef + (1.0 - coef) * self.filtered_m
        self.post_takeoff_offset_m *= 1.0 - coef
        return self.filtered_m + self.post_takeoff_offset_m, rate


def climb_rate_m_s(p: AutopilotParams, height_m: float, demand_m: float, demand_rate_m_s: float,
                   airspeed_m_s: float) -> float:
    """dh/dt [m/s]: the demand's rate fed forward plus the height error over TECS_TIME_CONST, limited."""
    up = min(p.TECS_CLMB_MAX, airspeed_m_s * math.sin(math.radians(p.PTCH_LIM_MAX_DEG)))
    down = min(p.TECS_SINK_MAX, airspeed_m_s * math.sin(math.radians(-p.PTCH_LIM_MIN_DEG)))
    return max(-down, min(up, demand_rate_m_s + (demand_m - height_m) / p.TECS_TIME_CONST))


TRANSIT_CLIMB_FRACTION = 0.8


def transit_climb_m(p: AutopilotParams, distance_m: float, tas_m_s: float) -> float:
    """Height [m] TECS climbs along a transit of ``distance_m`` [m] flown at ``tas_m_s``: its climb rate is
    at most TECS_CLMB_MAX, of which the exporter counts on TRANSIT_CLIMB_FRACTION (the rest is margin for
    the turn onto the transit and the speed changes); more height must come from the full-throttle
    NAV_TAKEOFF."""
    return TRANSIT_CLIMB_FRACTION * p.TECS_CLMB_MAX * distance_m / tas_m_s
