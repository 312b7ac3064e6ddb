"""The simulated vehicle's battery, as ArduPlane's battery monitor reports it and its failsafe acts on it.

A pure core (no I/O): :meth:`SimBattery.update` integrates the energy model's current
(:func:`uavplan.arduplane.energy.current_a`, the airframe of the vehicle's parameters) over the flight the
simulator flies, times ``drain`` (1 = as modelled; 1.3 = a battery that drains 30 % faster than the plan
assumes, for tests of ``fly``'s warnings and bingo).  What it reports is what ArduPlane reports
(``AP_BattMonitor``): the consumed charge [mAh] (BATTERY_STATUS.current_consumed), the remaining capacity
[%] (SYS_STATUS.battery_remaining, BATTERY_STATUS.battery_remaining), the current [A] and the voltage
[V] (SITL's plane: SIM_BATT_VOLTAGE − 0.7 thr).

The failsafe (``AP_BattMonitor::check_failsafes``, ``Plane::handle_battery_failsafe``): once the remaining
capacity falls below BATT_LOW_MAH (BATT_CRT_MAH), the low (critical) failsafe triggers once, and its
action BATT_FS_LOW_ACT (BATT_FS_CRT_ACT) is taken: 1 RTL, 2 land (DO_LAND_START when the mission has one,
else RTL — here RTL), 0 none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from uavplan.arduplane.energy import current_a
from uavplan.model.vehicle import AutopilotParams

__all__ = ["SimBattery", "FAILSAFE_ACTIONS"]

FAILSAFE_ACTIONS = {0: "none", 1: "RTL", 2: "land", 3: "terminate", 4: "QLand", 5: "parachute", 6: "loiter to QLand"}
"""BATT_FS_LOW_ACT / BATT_FS_CRT_ACT of ArduPlane (``ArduPlane/Parameters.cpp``)."""


@dataclass
class SimBattery:
    """Charge drawn since arming, the current and the failsafe state of the simulated vehicle's battery."""

    params: AutopilotParams              # BATT_*, PERF_* airframe and electrics
    drain: float = 1.0                   # the current drawn, in multiples of the model's
    consumed_mah: float = 0.0
    current_a: float = 0.0
    voltage_v: float = 0.0
    failsafe: str = ""                   # "", "low", "critical": the worst triggered
    _last_t_s: float | None = None
    _last_eas_m_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.1 <= self.drain <= 10.0:
            raise ValueError(f"battery drain {self.drain!r}: must be within [0.1, 10] times the model's current")
        self.voltage_v = self.params.PERF_BATT_VOLTAGE

    @property
    def capacity_mah(self) -> float:
        return self.params.BATT_CAPACITY

    @property
    def remaining_mah(self) -> float:
        return self.capacity_mah - self.consumed_mah

    @property
    def remaining_pct(self) -> int:
        """SYS_STATUS.battery_remaining: 0-100 %."""
        return int(max(0.0, min(100.0, 100.0 * self.remaining_mah / self.capacity_mah)))

    def update(self, t_s: float, *, drawing: bool, eas_m_s: float = 0.0, tas_m_s: float = 0.0, climb_m_s: float = 0.0,
               bank_deg: float = 0.0, accel_m_s2: float = 0.0, full_throttle: bool = False,
               radio_w: float = 0.0) -> str | None:
        """Integrate the current drawn since the last update (the one it found then, held) up to ``t_s`` [s], then
        take the current now; ``drawing`` False on the ground outside a takeoff, disarmed or landed (no throttle).
        The caller updates every few tenths of a second.  Returns the failsafe that triggers now ("low",
        "critical") or None."""
        if self._last_t_s is not None and t_s > self._last_t_s:
            self.consumed_mah += self.current_a * (t_s - self._last_t_s) / 3.6
        self._last_t_s = t_s
        if drawing:
            amps = float(current_a(self.params, eas_m_s, tas_m_s, climb_m_s, bank_deg, accel_m_s2,
                                   full_throttle=full_throttle, radio_w=radio_w))
            self.current_a = amps * self.drain
        else:
            self.current_a = 0.0
        p = self.params
        if p.PERF_PROP_EFF == 0.0:       # SITL's plane: the voltage sags with the throttle
            thr = min(1.0, (self.current_a / self.drain / 50.0) ** 0.5) if self.current_a > 0 else 0.0
            self.voltage_v = p.PERF_BATT_VOLTAGE - 0.7 * thr
        return self._check_failsafe()

    def update_flight(self, t_s: float, aircraft, *, drawing: bool) -> str | None:
        """:meth:`update` from the simulator's aircraft (:class:`uavplan.arduplane.aircraft.Aircraft`): its reported
        airspeed, true airspeed, climb and bank, the acceleration since the last update, full throttle on the
        takeoff."""
        eas = aircraft.reported_airspeed_m_s(self.params)
        dt = t_s - self._last_t_s if self._last_t_s is not None and t_s > self._last_t_s else None
        accel = (eas - self._last_eas_m_s) / dt if dt else 0.0
        self._last_eas_m_s = eas
        return self.update(t_s, drawing=drawing, eas_m_s=eas, tas_m_s=aircraft.speed.airspeed_m_s,
                           climb_m_s=aircraft.climb_m_s, bank_deg=math.degrees(aircraft.bank_rad), accel_m_s2=accel,
                           full_throttle=aircraft.takeoff is not None)

    def _check_failsafe(self) -> str | None:
        p = self.params
        if p.BATT_CRT_MAH > 0 and self.remaining_mah < p.BATT_CRT_MAH and self.failsafe != "critical":
            self.failsafe = "critical"
            return "critical"
        if p.BATT_LOW_MAH > 0 and self.remaining_mah < p.BATT_LOW_MAH and self.failsafe == "":
            self.failsafe = "low"
            return "low"
        return None

    def action(self, which: str) -> str:
        """The action the vehicle's parameters take for a failsafe: "RTL", "land", "none", ..."""
        act = self.params.BATT_FS_CRT_ACT if which == "critical" else self.params.BATT_FS_LOW_ACT
        return FAILSAFE_ACTIONS.get(int(act), "none")

    def status_text(self, which: str) -> str:
        """AP_BattMonitor's STATUSTEXT: "Battery 1 is low 11.90V used 2640 mAh"."""
        return f"Battery 1 is {which} {self.voltage_v:.2f}V used {self.consumed_mah:.0f} mAh"
