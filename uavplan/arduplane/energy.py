"""The propulsion energy of a flight: thrust, throttle and battery current along what the aircraft flies.

The seed paper budgets only the radio's energy E0 and assumes the fuel "large enough"; a small electric UAV
flies half an hour.  This is the model the endurance budget is built on (issue 24, first part: the model and
its calibration against ArduPlane SITL; planning, the check and ``fly`` come next).

**Thrust required** (the fixed-wing drag polar, Zeng & Zhang 2017's ``c1 v^3 + c2 / v`` in level flight once
multiplied by the speed), with the dynamic pressure ``q = rho0 EAS^2 / 2`` [Pa]::

    T = cd0_area_m2 * q  +  induced_n_pa * n^2 / q  +  climb_factor * (m g climb / TAS + m dV/dt)

parasitic drag, induced drag at load factor ``n = 1 / cos(bank)`` (a level turn), and the power to climb
and to accelerate, divided by the speed.  ``climb_factor`` is the share of the potential and kinetic energy
rate the throttle pays for (below 1 where TECS trades pitch for part of it).

**Throttle** ``T / thrust_max_n``, clipped to [0, 1] (a full-throttle takeoff is 1).

**Battery current** of ArduPilot SITL's ``plane`` model (``libraries/SITL/SIM_Plane.cpp``,
``calculate_forces``): ``V = SIM_BATT_VOLTAGE - 0.7 thr``, ``I = 50 thr^2 V / SIM_BATT_VOLTAGE`` [A]; its
thrust is ``thr x mass g / hover_throttle`` with ``mass`` 2 kg and ``hover_throttle`` 0.7 (``SIM_Plane.h``).
ArduPlane's battery monitor integrates that current into the consumed mAh it reports (BATTERY_STATUS).

:data:`SITL_PLANE` is the polar of that vehicle, fitted by :func:`fit_propulsion` to eight ArduPlane 4.7
SITL flights (``tests/fixtures/sitl/*/flight_log.csv``: 15-24 m/s, 125-780 m, straight legs, loops, a
weave; the logged throttle times SITL's thrust scale is the thrust).  Fitted on seven and predicting the
eighth, each flight's consumption comes within 4.3 % of what SITL's own current law gives for its logged
throttle (``tests/uavplan/arduplane/test_energy.py``; ``python benchmarks/energy_vs_sitl.py`` prints them
side by side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uavplan.arduplane.tecs import G_M_S2, SSL_AIR_DENSITY
from uavplan.units import coulomb_to_mah

__all__ = ["Propulsion", "SitlBattery", "SITL_PLANE", "SITL_BATTERY", "fit_propulsion",
           "consumed_mah", "FlightSamples", "track_consumed_mah"]

_Q_FLOOR_PA = 1.0      # below ~1.3 m/s EAS (on the runway) the induced term is not defined: no lift needed


def _polar_terms(mass_kg: float, eas_m_s, tas_m_s, climb_m_s, load_factor, accel_m_s2) -> np.ndarray:
    """The polar's three terms per sample, (..., 3): q [Pa], n^2 / q [1/Pa], m g climb / TAS + m dV/dt [N] —
    thrust is their dot product with (cd0_area_m2, induced_n_pa, climb_factor); q at the sea-level density
    equivalent airspeed is defined at."""
    eas = np.asarray(eas_m_s, dtype=float)
    q_pa = np.maximum(0.5 * SSL_AIR_DENSITY * eas * eas, _Q_FLOOR_PA)
    n = np.asarray(load_factor, dtype=float)
    energy_rate = (mass_kg * G_M_S2 * np.asarray(climb_m_s, dtype=float) / np.maximum(np.asarray(tas_m_s, dtype=float), 1.0)
                   + mass_kg * np.asarray(accel_m_s2, dtype=float))
    return np.stack(np.broadcast_arrays(q_pa, n * n / q_pa, energy_rate), axis=-1)


@dataclass(frozen=True)
class Propulsion:
    """The thrust an airframe needs and the throttle it takes (see the module docstring)."""

    mass_kg: float
    cd0_area_m2: float           # parasitic drag coefficient x wing area [m^2]
    induced_n_pa: float          # (n W)^2 / (pi e AR S) at n = 1 [N Pa]
    climb_factor: float          # share of the climb and acceleration power the throttle pays [-]
    thrust_max_n: float          # thrust at full throttle [N]

    def thrust_n(self, eas_m_s, tas_m_s, climb_m_s, load_factor=1.0, accel_m_s2=0.0):
        """Thrust required [N] (arrays broadcast): parasitic + induced + climb and acceleration."""
        terms = _polar_terms(self.mass_kg, eas_m_s, tas_m_s, climb_m_s, load_factor, accel_m_s2)
        return terms @ np.array([self.cd0_area_m2, self.induced_n_pa, self.climb_factor])

    def throttle(self, eas_m_s, tas_m_s, climb_m_s, load_factor=1.0, accel_m_s2=0.0):
        """Throttle [0..1] for that thrust."""
        return np.clip(self.thrust_n(eas_m_s, tas_m_s, climb_m_s, load_factor, accel_m_s2) / self.thrust_max_n,
                       0.0, 1.0)


@dataclass(frozen=True)
class SitlBattery:
    """ArduPilot SITL's plane battery (``SIM_Plane.cpp``): current from throttle; capacity as BATT_CAPACITY."""

    voltage_v: float = 12.6              # SIM_BATT_VOLTAGE
    capacity_mah: float = 3300.0         # BATT_CAPACITY (ArduPlane's default; SITL's plane ignores SIM_BATT_CAP_AH)
    amps_at_full_throttle_a: float = 50.0

    def current_a(self, throttle):
        """Battery current [A] at ``throttle`` [0..1]."""
        thr = np.clip(np.asarray(throttle, dtype=float), 0.0, 1.0)
        volts = self.voltage_v - 0.7 * thr
        return self.amps_at_full_throttle_a * thr * thr * volts / self.voltage_v


def consumed_mah(t_s, current_a) -> np.ndarray:
    """The charge drawn from the first sample to each [mAh] (trapezoids over the samples' times)."""
    t = np.asarray(t_s, dtype=float)
    i = np.asarray(current_a, dtype=float)
    if t.size == 0:
        return np.zeros(0)
    steps_c = 0.5 * (i[1:] + i[:-1]) * np.diff(t)
    return coulomb_to_mah(np.concatenate([[0.0], np.cumsum(steps_c)]))


@dataclass(frozen=True)
class FlightSamples:
    """A recorded flight's samples a polar is fitted to: time [s], EAS, TAS [m/s], climb [m/s], bank [deg],
    throttle [0..1] (arrays of one length)."""

    t_s: np.ndarray
    eas_m_s: np.ndarray
    tas_m_s: np.ndarray
    climb_m_s: np.ndarray
    roll_deg: np.ndarray
    throttle: np.ndarray

    def steady(self) -> np.ndarray:
        """The samples that say what the airframe needs: airborne, flying, throttle neither 0 nor full
        (saturated samples say only that it needed at least, or at most, that)."""
        return ((self.eas_m_s > 8.0) & (self.throttle > 0.005) & (self.throttle < 0.995)
                & np.isfinite(self.roll_deg) & np.isfinite(self.climb_m_s))

    def acceleration_m_s2(self) -> np.ndarray:
        return np.gradient(self.eas_m_s, self.t_s) if self.t_s.size > 1 else np.zeros_like(self.t_s)

    def load_factor(self) -> np.ndarray:
        """n = 1 / cos(bank): a level turn."""
        return 1.0 / np.cos(np.radians(self.roll_deg))

    def model_throttle(self, propulsion: Propulsion) -> np.ndarray:
        """The throttle ``propulsion`` needs at each sample."""
        return propulsion.throttle(self.eas_m_s, self.tas_m_s, self.climb_m_s, self.load_factor(),
                                   self.acceleration_m_s2())


def track_consumed_mah(track, propulsion: Propulsion, battery: SitlBattery) -> tuple[np.ndarray, np.ndarray]:
    """(time since the track's first sample [s], charge drawn since [mAh]) along a simulated flight
    (:class:`uavplan.arduplane.flight.FlownTrack`: its EAS, climb and bank; TAS taken as EAS, within 4 %
    below 800 m)."""
    t = np.asarray(track.t_s, dtype=float)
    eas = np.asarray(track.airspeed_m_s, dtype=float)
    flown = FlightSamples(t_s=t, eas_m_s=eas, tas_m_s=eas, climb_m_s=np.asarray(track.climb_m_s, dtype=float),
                          roll_deg=np.asarray(track.bank_deg, dtype=float), throttle=np.full(t.shape, np.nan))
    return t - (t[0] if t.size else 0.0), consumed_mah(t, battery.current_a(flown.model_throttle(propulsion)))


def fit_propulsion(flights: list[FlightSamples], *, mass_kg: float, thrust_max_n: float) -> Propulsion:
    """Least-squares polar (cd0_area_m2, induced_n_pa, climb_factor) from flights whose thrust is known: the
    logged throttle x ``thrust_max_n`` (SITL's thrust is exactly that)."""
    rows, thrust = [], []
    for f in flights:
        ok = f.steady()
        if not np.any(ok):
            continue
        rows.append(_polar_terms(mass_kg, f.eas_m_s, f.tas_m_s, f.climb_m_s, f.load_factor(),
                                 f.acceleration_m_s2())[ok])
        thrust.append(f.throttle[ok] * thrust_max_n)
    if not rows:
        raise ValueError("no steady samples to fit a propulsion polar to (airborne, throttle between 0 and full)")
    coef, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(thrust), rcond=None)
    return Propulsion(mass_kg=mass_kg, cd0_area_m2=float(coef[0]), induced_n_pa=float(coef[1]),
                      climb_factor=float(coef[2]), thrust_max_n=thrust_max_n)


SITL_MASS_KG = 2.0
SITL_THRUST_MAX_N = SITL_MASS_KG * G_M_S2 / 0.7     # SIM_Plane: thrust_scale = mass g / hover_throttle
SITL_PLANE = Propulsion(mass_kg=SITL_MASS_KG, cd0_area_m2=0.04401, induced_n_pa=75.19, climb_factor=0.8522,
                        thrust_max_n=SITL_THRUST_MAX_N)
"""ArduPilot SITL's ``plane`` (ArduPlane 4.7, plane.parm), fitted to the eight fixture flights (see above)."""
SITL_BATTERY = SitlBattery()
