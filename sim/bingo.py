"""Watching the battery in flight: the measured consumption against the plan's, and the bingo point.

A pure core (no I/O) for ``uavplan fly``: :meth:`BatteryWatch.step` takes what the vehicle reports (the
charge consumed since arming, BATTERY_STATUS.current_consumed) with its position and returns what to say
and whether to turn home.

* **The plan's consumption**: the charge the plan's flight draws by each second after the launch
  (:class:`~uavplan.arduplane.endurance.EnduranceBudget` of the mission flown in the forecast wind).
* **Running ahead**: the measured charge more than ``ahead_fraction`` (10 %) above the plan's at the same time
  after arming, and by at least ``ahead_min_fraction`` (1 %) of the capacity, is warned once; the measured
  rate over the plan's (``drain_ratio``, the last ``rate_window_s`` of flight) scales every prediction after.
* **Home from here**: RTL flies home at AIRSPEED_CRUISE and RTL_ALTITUDE: the charge to get home is the
  straight-line distance over the ground speed that airspeed makes good in the forecast wind toward home,
  times the energy model's level-flight current at that airspeed, times ``drain_ratio`` — the battery's draw over
  the energy model's along the flight as flown, never below 1 — plus ``home_margin_fraction`` (10 %) for the
  turn onto the course and the loiter down.
* **Bingo**: the last moment from which the aircraft still reaches home with its reserve: when the charge left
  less the cheaper of the charge home from here and the rest of the plan (the plan's remaining draw at the
  draw measured against the plan) falls to the reserve.  The time to bingo is that margin over the measured
  rate of draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavplan.arduplane.endurance import flight_endurance
from uavplan.arduplane.energy import current_a
from uavplan.arduplane.tecs import eas2tas
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["BatteryWatch", "BatteryReading", "watch_for_plan", "BatteryFollower"]


@dataclass(frozen=True)
class BatteryReading:
    """What :meth:`BatteryWatch.step` found at one report."""

    t_since_arm_s: float
    consumed_mah: float            # measured, since arming
    planned_mah: float             # the plan's at the same time after the launch
    home_mah: float                # the charge to fly home from here (scaled by the measured drain)
    margin_mah: float              # left - home - reserve: bingo when it reaches 0
    bingo_in_s: float | None       # at the measured rate (None: not drawing)
    drain_ratio: float             # measured rate / the plan's, over the last window

    def row(self) -> dict:
        """fly.csv's battery columns."""
        return {"consumed_mah": round(self.consumed_mah, 1), "consumed_planned_mah": round(self.planned_mah, 1),
                "bingo_in_s": None if self.bingo_in_s is None else round(self.bingo_in_s, 1)}

    def summary(self, capacity_mah: float) -> dict:
        """fly.json's ``battery`` (with the watch's capacity, reserve and flags added by the caller)."""
        return {"consumed_mah": round(self.consumed_mah, 1), "planned_mah": round(self.planned_mah, 1),
                "home_mah": round(self.home_mah, 1), "margin_mah": round(self.margin_mah, 1),
                "drain_ratio": round(self.drain_ratio, 3), "remaining_mah": round(capacity_mah - self.consumed_mah, 1)}


@dataclass
class BatteryWatch:
    """The battery of one flight against its plan (see the module docstring)."""

    params: AutopilotParams               # the vehicle's
    capacity_mah: float
    reserve_mah: float
    plan_t_s: np.ndarray                  # seconds after the launch
    plan_mah: np.ndarray                  # the plan's charge drawn by then
    home_m: np.ndarray                    # local east, north, up of home
    air: Air | None = None                # the forecast Air (its wind at RTL altitude); None: still air
    datum_amsl_m: float = 0.0
    ahead_fraction: float = 0.10
    ahead_min_fraction: float = 0.01
    home_margin_fraction: float = 0.10
    rate_window_s: float = 60.0
    warned_ahead: bool = False
    bingo: bool = False
    _history: list = field(default_factory=list)      # (t since arm, measured mAh, the model's along the flight)
    _model_mah: float = 0.0                            # the energy model's charge along the flight as flown
    _last: tuple | None = None                         # (t, model current) of the last report

    def planned_at(self, t_since_launch_s: float) -> float:
        return float(np.interp(t_since_launch_s, self.plan_t_s, self.plan_mah))

    def drain_ratio_at(self, t: float, *, against_plan: bool = False) -> float:
        """The draw over the model's in the last window (never below 1; 1 until a window is in): over the model
        along the flight as flown where the caller gives its current (a flight faster than planned draws more,
        and that is not the battery's), else — or ``against_plan`` — over the plan's."""
        past = [h for h in self._history if t - h[0] <= self.rate_window_s]
        if not past or t - past[0][0] < 0.5 * self.rate_window_s:
            return 1.0
        t0, m0, f0 = past[0]
        measured = self._history[-1][1] - m0
        flown = self._last is not None and not against_plan
        model = (self._history[-1][2] - f0) if flown else self.planned_at(t) - self.planned_at(t0)
        return max(1.0, measured / model) if model > 1e-6 else 1.0

    def rest_of_plan_mah(self, t: float) -> float:
        """What the rest of the plan draws from ``t`` (after arming) home, at the draw measured against the plan."""
        return (float(self.plan_mah[-1]) - self.planned_at(t)) * self.drain_ratio_at(t, against_plan=True)

    def home_mah(self, pos_m: np.ndarray, drain_ratio: float = 1.0) -> float:
        """The charge to fly home from ``pos_m`` (local frame) as RTL does, at the measured drain."""
        p = self.params
        eas = p.AIRSPEED_CRUISE
        alt_amsl = self.datum_amsl_m + float(self.home_m[2]) + p.RTL_ALTITUDE
        tas = eas * eas2tas(p, alt_amsl, self.air)
        to_home = np.asarray(self.home_m[:2], dtype=float) - np.asarray(pos_m[:2], dtype=float)
        dist = float(np.hypot(*to_home))
        if dist < 1.0:
            return 0.0
        course = to_home / dist
        wind = np.asarray(self.air.wind_en_m_s(alt_amsl), dtype=float) if self.air is not None else np.zeros(2)
        along, cross = float(wind @ course), float(wind[0] * course[1] - wind[1] * course[0])
        ground = along + math.sqrt(max(tas * tas - cross * cross, 0.0))
        if ground <= 0.5:
            return math.inf
        amps = float(current_a(p, eas, tas, 0.0, 0.0, 0.0))
        return amps * (dist / ground) / 3.6 * drain_ratio * (1.0 + self.home_margin_fraction)

    def step(self, t_since_arm_s: float, consumed_mah: float, pos_m: np.ndarray,
             model_current_a: float | None = None) -> tuple[BatteryReading, list[str]]:
        """One battery report: (the reading, lines to say — a warning when the consumption runs ahead of the
        plan, "BINGO" once when the margin to come home with the reserve is gone).  ``model_current_a`` is the
        energy model's current for the flight as it is flown now (its airspeed, climb, bank): with it, the drain
        that scales the charge home is the battery's against the model, not the flight's against the plan."""
        t = float(t_since_arm_s)
        if model_current_a is not None:
            if self._last is not None and t > self._last[0]:
                self._model_mah += 0.5 * (self._last[1] + model_current_a) * (t - self._last[0]) / 3.6
            self._last = (t, float(model_current_a))
        self._history.append((t, float(consumed_mah), self._model_mah))
        while len(self._history) > 2 and t - self._history[0][0] > 2 * self.rate_window_s:
            self._history.pop(0)
        ratio = self.drain_ratio_at(t)
        planned = self.planned_at(t)
        home = self.home_mah(pos_m, ratio)
        left = self.capacity_mah - consumed_mah
        # the mission flown on may bring it nearer home than a turn home now: the cheaper of the two is what it needs
        margin = left - min(home, self.rest_of_plan_mah(t)) - self.reserve_mah
        rate = self._rate_mah_s(t)
        bingo_in = margin / rate if rate > 1e-6 else None
        lines = []
        ahead = consumed_mah - planned
        threshold = max(self.ahead_fraction * planned, self.ahead_min_fraction * self.capacity_mah)
        if not self.warned_ahead and ahead > threshold:
            self.warned_ahead = True
            lines.append(f"battery: {consumed_mah:.0f} mAh used, {ahead:.0f} mAh "
                         f"({100 * ahead / max(planned, 1):.0f} %) "
                         f"ahead of the plan's {planned:.0f} mAh at {t:.0f} s after arming; bingo "
                         + (f"in {max(bingo_in, 0):.0f} s" if bingo_in is not None else "not in sight")
                         + " at this rate")
        if not self.bingo and margin <= 0.0:
            self.bingo = True
            lines.append(f"BINGO: {left:.0f} mAh left, {home:.0f} mAh to fly home in the forecast wind and "
                         f"{self.reserve_mah:.0f} mAh of reserve: turn home now")
        return BatteryReading(t_since_arm_s=t, consumed_mah=float(consumed_mah), planned_mah=planned,
                              home_mah=home, margin_mah=margin, bingo_in_s=bingo_in, drain_ratio=ratio), lines

    def _rate_mah_s(self, t: float) -> float:
        past = [h for h in self._history if t - h[0] <= self.rate_window_s]
        if len(past) < 2 or past[-1][0] - past[0][0] < 1.0:
            return 0.0
        return (past[-1][1] - past[0][1]) / (past[-1][0] - past[0][0])


def watch_for_plan(scenario, params, calm_track, items, *, lead_s: float, sched_t=None, sched_p=None,
                   air=None) -> BatteryWatch:
    """The watch of a mission's flight: the plan's consumption is the budget of ``calm_track`` (the mission flown
    in the forecast air from launch, :func:`uavplan.arduplane.endurance.flight_endurance`)."""
    budget = flight_endurance(calm_track, items, params, lead_s=lead_s,
                              service_s=scenario.time.slots * scenario.time.slot_s,
                              datum_amsl_m=scenario.origin.alt_amsl_m, radio_t_s=sched_t, radio_w=sched_p,
                              reserve_mah=scenario.battery.reserve_mah)
    return BatteryWatch(params=params, capacity_mah=budget.capacity_mah, reserve_mah=budget.reserve_mah,
                        plan_t_s=budget.t_s, plan_mah=budget.consumed_t_mah,
                        home_m=np.asarray(calm_track.home_local_m, dtype=float), air=air,
                        datum_amsl_m=scenario.origin.alt_amsl_m)


@dataclass
class BatteryFollower:
    """:class:`BatteryWatch` fed from the vehicle's telemetry state (``sim.monitor``'s: its consumed charge,
    position, EAS, climb, bank, the command in progress): the charge since arming, the energy model's current for
    the flight as flown (full throttle while a NAV_TAKEOFF climbs), fly.csv's columns and fly.json's summary."""

    watch: BatteryWatch
    takeoff_seqs: frozenset
    summary: dict = field(default_factory=dict)
    consumed_at_arm_mah: float | None = None

    def model_current_a(self, v) -> float | None:
        if v.eas_m_s is None or v.alt_amsl_m is None:
            return None
        p = self.watch.params
        tas = v.eas_m_s * eas2tas(p, v.alt_amsl_m, self.watch.air)
        bank = 0.0 if v.roll_rad is None else math.degrees(v.roll_rad)
        return float(current_a(p, v.eas_m_s, tas, v.climb_m_s, bank, 0.0, full_throttle=v.seq in self.takeoff_seqs))

    def step(self, v, t_arm_s: float | None) -> tuple[dict, list[str]] | None:
        """(fly.csv's battery columns, lines to say) at this position report; None before the vehicle reports a
        consumed charge armed."""
        if v.consumed_mah is None or not v.armed or t_arm_s is None:
            return None
        if self.consumed_at_arm_mah is None:
            self.consumed_at_arm_mah = v.consumed_mah
        reading, lines = self.watch.step(v.pos_t_s - t_arm_s, v.consumed_mah - self.consumed_at_arm_mah, v.pos_m,
                                         self.model_current_a(v))
        self.summary = {**self.summary, **reading.summary(self.watch.capacity_mah),
                        "t_since_arm_s": reading.t_since_arm_s}
        return reading.row(), lines

    def report(self) -> dict:
        return {**{k: v for k, v in self.summary.items() if k != "t_since_arm_s"},
                "capacity_mah": round(self.watch.capacity_mah, 1), "reserve_mah": round(self.watch.reserve_mah, 1),
                "warned_ahead": self.watch.warned_ahead, "bingo": self.watch.bingo}
