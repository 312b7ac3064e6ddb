"""The propulsion energy of a flight: thrust, throttle and battery current along what the aircraft flies.

The seed paper budgets only the radio's energy E0 and assumes the fuel "large enough"; a small electric UAV
flies half an hour.  This is the model the endurance budget is built on, calibrated against ArduPlane SITL; the
planner's budget, the check and ``fly``'s bingo point use it.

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

from uavplan.arduplane.tecs import (
    G_M_S2,
    ISA_GAS_CONSTANT,
    ISA_LAPSE_K_M,
    ISA_TEMPERATURE_C,
    SSL_AIR_DENSITY,
    SSL_PRESSURE_PA,
)
from uavplan.units import coulomb_to_mah

__all__ = ["Propulsion", "SitlBattery", "Electrics", "SITL_PLANE", "SITL_BATTERY", "fit_propulsion",
           "consumed_mah", "FlightSamples", "airframe_of", "isa_eas2tas_array",
           "current_a", "track_current_a"]

_Q_FLOOR_PA = 1.0      # below ~1.3 m/s EAS (on the runway) the induced term is not defined: no lift needed


def _polar_terms(mass_kg: float, eas_m_s, tas_m_s, climb_m_s, load_factor, accel_m_s2) -> np.ndarray:
    """The polar's three terms per sample, (..., 3): q [Pa], n^2 / q [1/Pa], m g climb / TAS + m dV/dt [N] —
    thrust is their dot product with (cd0_area_m2, induced_n_pa, climb_factor); q at the sea-level density
    equivalent airspeed is defined at."""
    eas = np.asarray(eas_m_s, dtype=float)
    q_pa = np.maximum(0.5 * SSL_AIR_DENSITY * eas * eas, _Q_FLOOR_PA)
    n = np.asarray(load_factor, dtype=float)
    energy_rate = (mass_kg * G_M_S2 * np.asarray(climb_m_s, dtype=float)
                   / np.maximum(np.asarray(tas_m_s, dtype=float), 1.0)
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


@dataclass(frozen=True)
class Electrics:
    """Where the battery current goes (the vehicle's BATT_CAPACITY and PERF_* parameters).

    ``prop_efficiency`` 0 is ArduPilot SITL's plane, whose current is a function of the throttle alone
    (:class:`SitlBattery`); otherwise the motor draws the shaft power (thrust x true airspeed) over
    ``prop_efficiency`` (propeller x motor x ESC), the avionics ``avionics_w``, and the relay radio its transmit
    power over ``radio_efficiency`` — all from the battery at ``voltage_v``."""

    capacity_mah: float
    voltage_v: float
    prop_efficiency: float
    avionics_w: float
    radio_efficiency: float

    def current_a(self, throttle, shaft_w, radio_w=0.0):
        """Battery current [A] for a throttle [0..1] (SITL's law) or a shaft power [W], plus the radio's."""
        radio_a = np.asarray(radio_w, dtype=float) / self.radio_efficiency / self.voltage_v
        if self.prop_efficiency == 0.0:
            return SitlBattery(voltage_v=self.voltage_v, capacity_mah=self.capacity_mah).current_a(throttle) + radio_a
        motor_w = np.maximum(np.asarray(shaft_w, dtype=float), 0.0) / self.prop_efficiency
        return (motor_w + self.avionics_w) / self.voltage_v + radio_a


def airframe_of(params) -> tuple[Propulsion, Electrics]:
    """The airframe's polar and electrics from its parameters (:class:`uavplan.model.vehicle.AutopilotParams`:
    PERF_MASS_KG, PERF_CD0_AREA_M2, PERF_INDUCED_N_PA, PERF_CLIMB_FACTOR, PERF_THRUST_MAX_N; BATT_CAPACITY,
    PERF_BATT_VOLTAGE, PERF_PROP_EFF, PERF_AVIONICS_W, PERF_RADIO_EFF)."""
    prop = Propulsion(mass_kg=params.PERF_MASS_KG, cd0_area_m2=params.PERF_CD0_AREA_M2,
                      induced_n_pa=params.PERF_INDUCED_N_PA, climb_factor=params.PERF_CLIMB_FACTOR,
                      thrust_max_n=params.PERF_THRUST_MAX_N)
    elec = Electrics(capacity_mah=params.BATT_CAPACITY, voltage_v=params.PERF_BATT_VOLTAGE,
                     prop_efficiency=params.PERF_PROP_EFF, avionics_w=params.PERF_AVIONICS_W,
                     radio_efficiency=params.PERF_RADIO_EFF)
    return prop, elec


def isa_eas2tas_array(alt_amsl_m) -> np.ndarray:
    """:func:`uavplan.arduplane.tecs.isa_eas2tas` of an array of altitudes."""
    h = np.clip(np.asarray(alt_amsl_m, dtype=float), -500.0, 11000.0)
    pressure = SSL_PRESSURE_PA * (1.0 - ISA_LAPSE_K_M * h / 288.15) ** 5.25588
    temp_k = ISA_TEMPERATURE_C + 273.15 - ISA_LAPSE_K_M * h
    return np.sqrt(SSL_AIR_DENSITY / (pressure / (ISA_GAS_CONSTANT * temp_k)))


def current_a(params, eas_m_s, tas_m_s, climb_m_s, bank_deg, accel_m_s2, *, full_throttle=False, radio_w=0.0):
    """Battery current [A] (arrays broadcast) of the airframe of ``params`` flying at that EAS, TAS, climb, bank
    and acceleration; ``full_throttle`` where the autopilot holds full throttle whatever the airframe needs
    (ArduPlane's NAV_TAKEOFF climbs at TKOFF_THR_MAX); ``radio_w`` the relay's transmit power [W]."""
    prop, elec = airframe_of(params)
    load = 1.0 / np.cos(np.radians(np.asarray(bank_deg, dtype=float)))
    thrust = np.clip(prop.thrust_n(eas_m_s, tas_m_s, climb_m_s, load, accel_m_s2), 0.0, prop.thrust_max_n)
    thrust = np.where(np.asarray(full_throttle, dtype=bool), prop.thrust_max_n, thrust)
    return elec.current_a(thrust / prop.thrust_max_n, thrust * np.asarray(tas_m_s, dtype=float), radio_w)


def track_current_a(track, params, *, datum_amsl_m: float = 0.0, full_throttle=None, radio_w=None) -> np.ndarray:
    """:func:`current_a` at each sample of a flight (:class:`uavplan.arduplane.flight.FlownTrack`, or a recorded
    one: its EAS, climb, bank and altitude; TAS from the ISA at the altitude, the acceleration from the EAS)."""
    t = np.asarray(track.t_s, dtype=float)
    eas = np.asarray(track.airspeed_m_s, dtype=float)
    tas = eas * isa_eas2tas_array(datum_amsl_m + np.asarray(track.pos_local_m, dtype=float)[:, 2])
    accel = np.gradient(eas, t) if t.size > 1 else np.zeros_like(t)
    return current_a(params, eas, tas, np.asarray(track.climb_m_s, dtype=float),
                     np.asarray(track.bank_deg, dtype=float), accel,
                     full_throttle=False if full_throttle is None else full_throttle,
                     radio_w=0.0 if radio_w is None else radio_w)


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
