"""The endurance budget of a mission: what its flight draws from the battery, phase by phase, against what the
battery holds and the reserve the vehicle's failsafe keeps.

The flight is the one the simulator flies (:func:`uavplan.arduplane.flight.fly_mission`, in the forecast wind
for a plan, in the wind flown for a check) or a recorded one; the current at each instant is the energy
model's (:func:`uavplan.arduplane.energy.track_current_a`: the airframe's drag polar at the flown airspeed,
climb and bank, full throttle in the NAV_TAKEOFF climb as ArduPlane flies it, the relay radio's transmit power
during the service).

Phases (seconds from the launch): ``takeoff_and_climb`` (the NAV_TAKEOFF item), ``transit`` (to the service
start, the first timed waypoint's planned time), ``service`` (the ship's slots), ``return`` (to the landing
sequence's DO_LAND_START, or to the RTL's arrival home) and ``landing`` (the landing sequence; empty for RTL).

The **reserve** is what the plan must still have at home: ``[battery] reserve_mah`` when given, else the larger
of BATT_LOW_MAH and BATT_CRT_MAH when either is set (ArduPlane's battery failsafe acts when the remaining
capacity falls below them: a plan that reaches them turns home, or lands, mid-service), else PERF_RESERVE_PCT of
BATT_CAPACITY (20 %: the stated default).  The battery's capacity is BATT_CAPACITY, or ``[battery]
capacity_mah``.  Electric only: a fuel airframe (kg, specific consumption) is not modelled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uavplan.arduplane.energy import consumed_mah, track_current_a
from uavplan.arduplane.mission import MAV_CMD

__all__ = ["PHASES", "EnduranceBudget", "reserve_of", "mission_phases_s", "flight_endurance", "battery_refusal",
           "mission_endurance"]

PHASES = ("takeoff_and_climb", "transit", "service", "return", "landing")
PHASE_LABELS = {"takeoff_and_climb": "takeoff and climb", "transit": "transit", "service": "service",
                "return": "return", "landing": "landing"}


def reserve_of(params, reserve_mah: Any = "auto") -> tuple[float, str]:
    """(reserve [mAh], where it comes from) — see the module docstring."""
    if reserve_mah != "auto" and reserve_mah is not None:
        return float(reserve_mah), "[battery] reserve_mah"
    failsafe = max(params.BATT_LOW_MAH, params.BATT_CRT_MAH)
    if failsafe > 0:
        name = "BATT_LOW_MAH" if params.BATT_LOW_MAH >= params.BATT_CRT_MAH else "BATT_CRT_MAH"
        return float(failsafe), f"{name}, the battery failsafe's threshold"
    return (params.PERF_RESERVE_PCT / 100.0 * params.BATT_CAPACITY,
            f"PERF_RESERVE_PCT = {params.PERF_RESERVE_PCT:g} % of BATT_CAPACITY (no BATT_LOW_MAH/BATT_CRT_MAH set)")


@dataclass
class EnduranceBudget:
    """What a flight draws from the battery and what the battery holds (charges in mAh, times from launch)."""

    capacity_mah: float
    reserve_mah: float
    reserve_source: str
    t_s: np.ndarray                      # each sample's time from launch [s] (the flight's own clock)
    consumed_t_mah: np.ndarray           # charge drawn since launch at each sample [mAh]
    phases_s: dict[str, tuple[float, float]]
    radio_mah: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def consumed_mah(self) -> float:
        return float(self.consumed_t_mah[-1]) if self.consumed_t_mah.size else 0.0

    @property
    def margin_mah(self) -> float:
        """What is left at home beyond the reserve (negative: the flight eats into it, or beyond the battery)."""
        return self.capacity_mah - self.reserve_mah - self.consumed_mah

    def consumed_at(self, t_s: float) -> float:
        """Charge drawn from launch to ``t_s`` (seconds from launch) [mAh]."""
        return float(np.interp(t_s, self.t_s, self.consumed_t_mah)) if self.t_s.size else 0.0

    def phase_mah(self) -> dict[str, float]:
        return {name: self.consumed_at(b) - self.consumed_at(a) for name, (a, b) in self.phases_s.items()}

    def as_dict(self) -> dict[str, Any]:
        r = lambda x: round(float(x), 1)   # noqa: E731
        return {"capacity_mah": r(self.capacity_mah), "reserve_mah": r(self.reserve_mah),
                "reserve_source": self.reserve_source, "consumed_mah": r(self.consumed_mah),
                "margin_mah": r(self.margin_mah),
                "remaining_at_home_mah": r(self.capacity_mah - self.consumed_mah),
                "phases_mah": {k: r(v) for k, v in self.phase_mah().items()},
                "phases_s": {k: [round(a, 2), round(b, 2)] for k, (a, b) in self.phases_s.items()},
                "radio_mah": r(self.radio_mah),
                "duration_s": round(float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0, 2),
                "notes": list(self.notes)}


def mission_phases_s(track, items, lead_s: float, service_s: float) -> dict[str, tuple[float, float]]:
    """Each phase's (start, end) [s from launch] of a flight of the mission whose wire items are ``items``
    ((seq, item, position), :func:`uavplan.arduplane.flight.mission_points_local`)."""
    end = float(track.t_s[-1]) if len(track.t_s) else 0.0
    started = dict(track.nav_started_t_s)
    takeoff_seqs = [seq for seq, it, _ in items if it.command == MAV_CMD["NAV_TAKEOFF"]]
    takeoff_end = 0.0
    if takeoff_seqs:
        later = [t for seq, t in started.items() if seq > takeoff_seqs[0]]
        takeoff_end = min(later) if later else end
    land_start = [seq for seq, it, _ in items if it.command == MAV_CMD["DO_LAND_START"]]
    landing_t = end
    if land_start:
        later = [t for seq, t in started.items() if seq > land_start[0]]
        landing_t = min(later) if later else end
    clip = lambda x: min(max(x, 0.0), end)    # noqa: E731
    service0, service1 = clip(max(lead_s, takeoff_end)), clip(lead_s + service_s)
    return {"takeoff_and_climb": (0.0, clip(takeoff_end)), "transit": (clip(takeoff_end), service0),
            "service": (service0, service1), "return": (service1, max(service1, clip(landing_t))),
            "landing": (max(service1, clip(landing_t)), end)}


def _full_throttle(track, items) -> np.ndarray:
    takeoff = {seq for seq, it, _ in items if it.command == MAV_CMD["NAV_TAKEOFF"]}
    return np.isin(np.asarray(track.seq), list(takeoff)) if takeoff else np.zeros(len(track.t_s), dtype=bool)


def flight_endurance(track, items, params, *, lead_s: float, service_s: float, datum_amsl_m: float = 0.0,
                     radio_t_s=None, radio_w=None, reserve_mah: Any = "auto",
                     capacity_mah: Any = "auto") -> EnduranceBudget:
    """The budget of a flight (times of ``track`` from launch): the energy model's current integrated along it.

    ``radio_t_s``/``radio_w`` — the power schedule (mission time: 0 = service start; each row until the next),
    transmitted during the service only."""
    t = np.asarray(track.t_s, dtype=float)
    radio = np.zeros_like(t)
    if radio_t_s is not None and len(radio_t_s):
        mission_t = t - lead_s
        k = np.clip(np.searchsorted(np.asarray(radio_t_s, dtype=float), mission_t, side="right") - 1, 0, None)
        on = (mission_t >= float(radio_t_s[0])) & (mission_t <= service_s)
        radio = np.where(on, np.asarray(radio_w, dtype=float)[k], 0.0)
    current = track_current_a(track, params, datum_amsl_m=datum_amsl_m, full_throttle=_full_throttle(track, items),
                              radio_w=radio)
    drawn = consumed_mah(t, current)
    radio_only = consumed_mah(t, radio / params.PERF_RADIO_EFF / params.PERF_BATT_VOLTAGE)
    reserve, source = reserve_of(params, reserve_mah)
    capacity = params.BATT_CAPACITY if capacity_mah in ("auto", None) else float(capacity_mah)
    return EnduranceBudget(capacity_mah=capacity, reserve_mah=reserve, reserve_source=source,
                           t_s=t, consumed_t_mah=drawn,
                           phases_s=mission_phases_s(track, items, lead_s, service_s),
                           radio_mah=float(radio_only[-1]) if radio_only.size else 0.0)


def battery_refusal(budget: EnduranceBudget, *, wind: str = "the forecast wind") -> str | None:
    """Why the battery cannot fly this mission (None: it can): the flight needs more than the battery holds, or
    it fits only by spending the reserve."""
    if budget.margin_mah >= 0.0:
        return None
    phases = ", ".join(f"{PHASE_LABELS[k]} {v:.0f}" for k, v in budget.phase_mah().items() if v > 0.5)
    need = budget.consumed_mah
    usable = budget.capacity_mah - budget.reserve_mah
    if need <= budget.capacity_mah:
        what = (f"it fits only without the reserve: {budget.capacity_mah - need:.0f} mAh would be left at home, "
                f"below the {budget.reserve_mah:.0f} mAh reserve ({budget.reserve_source})")
    else:
        what = f"that is {need - budget.capacity_mah:.0f} mAh more than the battery holds"
    return (f"battery: the flight needs {need:.0f} mAh in {wind} ({phases}), the battery has {usable:.0f} mAh "
            f"usable (BATT_CAPACITY {budget.capacity_mah:.0f} mAh less the reserve {budget.reserve_mah:.0f} mAh); "
            f"{what}. Shorten the service ([time] slots), launch nearer ([launch] position_m), "
            "or give the vehicle's real battery (BATT_CAPACITY, [battery] capacity_mah)")


def mission_endurance(mission, scenario, params, *, track, lead_s: float, schedule=None) -> EnduranceBudget:
    """:func:`flight_endurance` of a flight of ``mission`` (times from launch) for ``scenario`` (its service
    length, datum and ``[battery]``), with the power schedule's radio (rows with ``t_s`` and ``power_w``)."""
    from uavplan.arduplane.flight import mission_points_local

    _, items = mission_points_local(mission, scenario.frame)
    rows = sorted(schedule or [], key=lambda r: r.t_s)
    return flight_endurance(track, items, params, lead_s=lead_s,
                            service_s=scenario.time.slots * scenario.time.slot_s,
                            datum_amsl_m=scenario.origin.alt_amsl_m,
                            radio_t_s=[r.t_s for r in rows] or None, radio_w=[r.power_w for r in rows] or None,
                            reserve_mah=scenario.battery.reserve_mah)
