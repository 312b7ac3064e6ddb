"""The air a plan flies in: the wind by altitude, the air temperature, the forecast's uncertainty.

Conventions (stated once, here):

* the wind is the air's velocity over the ground, ``(east, north)`` [m/s] in the local frame;
  a forecast's *meteorological* direction ``wind_from_deg`` is where the wind blows **from**,
  clockwise from true north (as SITL's SIM_WIND_DIR, METAR and GRIB's u/v give it): a wind of
  10 m/s from 270 deg (a westerly) is ``(+10, 0)``;
* by altitude: layers ``(alt_amsl_m, east, north)``, linear between layers and constant above
  the highest and below the lowest; one layer is a constant wind, none is still air;
* the air temperature is the International Standard Atmosphere's lapse (6.5 K/km) from a
  sea-level temperature, ``T(h) = T0 + 273.15 - 0.0065 h`` [K]; without one the vehicle's own
  assumption holds (ArduPilot's BARO_GND_TEMP, else the ISA's 15 degC);
* the uncertainty ``uncertainty_m_s`` bounds the true wind's difference from the forecast
  (any direction): the plan keeps that much airspeed in hand at both ends of its speed band.

:class:`Air` is what the flight model (:mod:`uavplan.arduplane`) flies in and the planner plans
for; the scenario's ``[weather]`` section (:class:`uavplan.model.scenario.Weather`) makes one.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

__all__ = ["Air", "STILL_AIR", "wind_from_to_en_m_s", "en_to_wind_from", "ISA_LAPSE_K_M", "ISA_TEMPERATURE_C"]

ISA_LAPSE_K_M = 0.0065
"""The ISA's temperature lapse rate [K/m] (troposphere)."""
ISA_TEMPERATURE_C = 15.0
"""The ISA's sea-level temperature [degC]."""


def wind_from_to_en_m_s(speed_m_s: float, from_deg: float) -> tuple[float, float]:
    """(east, north) [m/s] of a wind of ``speed_m_s`` blowing from ``from_deg`` (meteorological)."""
    rad = math.radians(from_deg)
    east, north = -speed_m_s * math.sin(rad), -speed_m_s * math.cos(rad)
    tiny = 1e-12 * max(1.0, speed_m_s)      # 270 deg gives north = 1.5e-15, not 0
    return (0.0 if abs(east) < tiny else east, 0.0 if abs(north) < tiny else north)


def en_to_wind_from(east_m_s: float, north_m_s: float) -> tuple[float, float]:
    """(speed [m/s], from [deg, 0-360)) of a wind ``(east, north)`` [m/s]."""
    speed = math.hypot(east_m_s, north_m_s)
    return speed, (math.degrees(math.atan2(-east_m_s, -north_m_s)) % 360.0 if speed > 0 else 0.0)


@dataclass(frozen=True)
class Air:
    """The atmosphere of a flight.

    layers : tuple of (alt_amsl_m, east_m_s, north_m_s), altitude increasing — the wind
    sea_level_temperature_c : float or None — T0 of the ISA lapse; None: the vehicle's assumption
    uncertainty_m_s : float — the forecast's error bound (any direction) [m/s]
    source : str — where it came from ("", "scenario", a GRIB2 file, a vehicle's WIND message, ...)
    """

    layers: tuple[tuple[float, float, float], ...] = ()
    sea_level_temperature_c: float | None = None
    uncertainty_m_s: float = 0.0
    source: str = ""

    def __post_init__(self) -> None:
        layers = tuple(tuple(float(v) for v in layer) for layer in self.layers)
        alts = [layer[0] for layer in layers]
        if any(b <= a for a, b in zip(alts, alts[1:])):
            raise ValueError(f"wind layers must have increasing altitudes, got {alts}")
        object.__setattr__(self, "layers", layers)

    @classmethod
    def constant(cls, east_m_s: float, north_m_s: float, **kw) -> "Air":
        """A wind that is the same at every altitude (none: still air)."""
        if east_m_s == 0.0 and north_m_s == 0.0:
            return cls(**kw)
        return cls(layers=((0.0, float(east_m_s), float(north_m_s)),), **kw)

    @property
    def calm(self) -> bool:
        """No wind anywhere."""
        return all(e == 0.0 and n == 0.0 for _, e, n in self.layers)

    @property
    def still_isa(self) -> bool:
        """Still air at the vehicle's own temperature assumption, no uncertainty: today's default."""
        return self.calm and self.sea_level_temperature_c is None and self.uncertainty_m_s == 0.0

    def wind_en_m_s(self, alt_amsl_m: float) -> tuple[float, float]:
        """(east, north) wind [m/s] at ``alt_amsl_m`` (linear between layers, constant beyond)."""
        layers = self.layers
        if not layers:
            return (0.0, 0.0)
        if len(layers) == 1 or alt_amsl_m <= layers[0][0]:
            return (layers[0][1], layers[0][2])
        if alt_amsl_m >= layers[-1][0]:
            return (layers[-1][1], layers[-1][2])
        k = bisect.bisect_right(layers, alt_amsl_m, key=lambda layer: layer[0])
        (a0, e0, n0), (a1, e1, n1) = layers[k - 1], layers[k]
        f = (alt_amsl_m - a0) / (a1 - a0)
        return (e0 + f * (e1 - e0), n0 + f * (n1 - n0))

    def max_wind_m_s(self, alt_lo_m: float = -math.inf, alt_hi_m: float = math.inf) -> float:
        """The strongest wind [m/s] between two altitudes AMSL (at a layer or an end: the wind is linear between)."""
        alts = [a for a, _, _ in self.layers if alt_lo_m <= a <= alt_hi_m]
        alts += [a for a in (alt_lo_m, alt_hi_m) if math.isfinite(a)]
        return max((math.hypot(*self.wind_en_m_s(a)) for a in alts), default=0.0)

    def with_wind_error(self, east_m_s: float, north_m_s: float) -> "Air":
        """The same air with ``(east, north)`` added to the wind at every altitude."""
        if east_m_s == 0.0 and north_m_s == 0.0:
            return self
        layers = self.layers or ((0.0, 0.0, 0.0),)
        return Air(layers=tuple((a, e + east_m_s, n + north_m_s) for a, e, n in layers),
                   sea_level_temperature_c=self.sea_level_temperature_c, uncertainty_m_s=self.uncertainty_m_s,
                   source=f"{self.source} + error" if self.source else "error")

    def with_constant_wind(self, east_m_s: float, north_m_s: float, source: str = "") -> "Air":
        """This air's temperature with a constant wind instead of its own."""
        return Air.constant(east_m_s, north_m_s, sea_level_temperature_c=self.sea_level_temperature_c,
                            uncertainty_m_s=self.uncertainty_m_s, source=source)

    def as_dict(self) -> dict:
        """The record in ``result.json`` / ``check.json``: layers with speed and direction too."""
        layers = []
        for a, e, n in self.layers:
            speed, frm = en_to_wind_from(e, n)
            layers.append({"alt_amsl_m": round(a, 3), "wind_en_m_s": [round(e, 4), round(n, 4)],
                           "wind_speed_m_s": round(speed, 4), "wind_from_deg": round(frm, 3)})
        return {"wind_layers": layers, "sea_level_temperature_c": self.sea_level_temperature_c,
                "wind_uncertainty_m_s": self.uncertainty_m_s, "source": self.source}

    def describe(self) -> str:
        """One line for the summaries."""
        if self.calm:
            wind = "still air"
        elif len(self.layers) == 1:
            speed, frm = en_to_wind_from(*self.layers[0][1:])
            wind = f"wind {speed:.1f} m/s from {frm:.0f} deg"
        else:
            parts = [f"{en_to_wind_from(e, n)[0]:.1f} m/s from {en_to_wind_from(e, n)[1]:.0f} deg at {a:.0f} m"
                     for a, e, n in self.layers]
            wind = "wind " + ", ".join(parts)
        temp = ("ISA" if self.sea_level_temperature_c is None else
                f"ISA{self.sea_level_temperature_c - ISA_TEMPERATURE_C:+.1f} degC")
        unc = f", forecast uncertainty +-{self.uncertainty_m_s:g} m/s" if self.uncertainty_m_s else ""
        return f"{wind}, {temp}{unc}" + (f" ({self.source})" if self.source else "")


STILL_AIR = Air()
"""Still air at the vehicle's temperature assumption: what every plan flew before weather."""
