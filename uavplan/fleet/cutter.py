"""The campaign's window cut into sorties wave by wave (:class:`WaveCutter`): for each sortie the vehicle type and
launch site that stay longest on station, of the types with a vehicle predicted ready for it; the sizers refitted to
what the sorties planned so far cost; a sortie the battery cannot fly shortened and planned again.  The planning
itself is the caller's (:func:`plan_in_waves` takes it as a function)."""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

from uavplan.errors import InfeasibleError
from uavplan.fleet.schedule import FleetForecast, SortieWindow, next_window, relief_first, shrunk_window
from uavplan.fleet.sizing import SortieSizer
from uavplan.fleet.sortie import (
    LENGTHEN_FRACTION,
    battery_budget_failed,
    fitted_slots,
    flown_budget,
    grown_slots,
    launch_distances_m,
    longest_from,
    out_back_m,
    relay_fit,
    sortie_times,
    unused_fraction,
    vehicle_types_of,
)
from uavplan.model.scenario import Scenario

__all__ = ["WaveCutter", "plan_in_waves", "WAVE_PER_WORKER", "READY_MARGIN_S", "MAX_SHRINKS", "MAX_GROWS"]


WAVE_PER_WORKER = 3
"""Sorties cut ahead per worker before the next refit of the sizer (a shortened sortie discards the rest of its
wave: they are cut again after it)."""


READY_MARGIN_S = 60.0
"""A vehicle type is chosen for a sortie only when one of its vehicles is predicted ready this long before the
predicted launch (the prediction is the probe's flight, longer or shorter by the distance)."""


MAX_SHRINKS = 6
"""At most this many shortenings of the sortie from one slot (each costs a wave planned again)."""
MAX_GROWS = 3
"""At most this many lengthenings of the sortie from one slot (a sortie home with charge to spare)."""


class WaveCutter:
    """Cuts the window into sorties wave by wave: for each, the vehicle type and launch site that stay longest on
    station (of the types with a vehicle predicted ready for it), sized by that type's :class:`SortieSizer`; refits
    the sizers and where the UAV relays from to the sorties planned; shortens a sortie the battery cannot fly."""

    def __init__(self, scenario: Scenario, sizers: list, cruise_m_s: list[float], probes: list[dict | None],
                 overlap: int, even: bool) -> None:
        self.scenario, self.sizers, self.cruise_m_s, self.probes = scenario, list(sizers), cruise_m_s, probes
        self.overlap, self.even = overlap, even
        self.n, self.dt = scenario.time.slots, scenario.time.slot_s
        self.limits = [None if k["count"] == "auto" else int(k["count"]) for k in vehicle_types_of(scenario)]
        self.distances = launch_distances_m(scenario, relay_fit([p for p in probes if p]))
        self.shrinks: dict[int, int] = {}              # shortenings of the sortie from each first slot
        self.grows: dict[int, int] = {}                # lengthenings of it
        self.fits_at: dict[int, int] = {}              # the longest sortie from each first slot that fitted (slots)
        self.refused_at: dict[int, int] = {}           # the shortest the battery refused
        self.banned: set[tuple[int, int]] = set()   # (first slot, type): predicted ready, found not when planned
        self.refused: list[tuple[SortieWindow, dict, dict]] = []   # sorties the battery could not fly, their budgets

    def wave(self, done: list[SortieWindow], records: list[dict], pending: SortieWindow | None,
             size: int) -> list[SortieWindow]:
        """Up to ``size`` sorties after ``done`` (``pending`` first: a shortened one planned again)."""
        forecast = self._flown(done, records)
        wave = [pending] if pending is not None else []
        if pending is not None:
            forecast.take(pending.vehicle_type, pending.site,
                          *self._predicted(pending.vehicle_type, pending.site, pending.first, pending.last))
        prev = pending if pending is not None else (done[-1] if done else None)
        while len(wave) < size and (prev is None or prev.last < self.n - 1):
            first = 0 if prev is None else relief_first(prev, self.overlap, even_first=self.even)
            serve_from = 0 if prev is None else prev.last + 1
            options, longest = [], 0
            for vehicle_type, sizer in enumerate(self.sizers):
                slots, site = longest_from(sizer, self.distances, first)
                longest = max(longest, slots)
                if first + slots - 1 < serve_from or slots < 2:
                    continue                          # cannot serve past its handover from there
                launch, home = self._predicted(vehicle_type, site, first, min(first + slots, self.n) - 1)
                ready = (forecast.available(vehicle_type, site, launch - READY_MARGIN_S)
                         and (first, vehicle_type) not in self.banned)
                options.append((ready, slots, -vehicle_type, site, launch, home))
            if not options:
                raise InfeasibleError(self._no_relief(first, serve_from, longest))
            ready, slots, vehicle_type, site, launch, home = max(options)
            prev = replace(next_window(prev, slots, self.n, self.overlap, even_first=self.even), site=site,
                           vehicle_type=-vehicle_type)
            forecast.take(-vehicle_type, site, launch, home)
            wave.append(prev)
        return wave

    def _flown(self, done: list[SortieWindow], records: list[dict]) -> FleetForecast:
        """The fleet after the sorties planned so far, on their planned launches and landings."""
        forecast = FleetForecast(self.limits, self.scenario.fleet.turnaround_s)
        for t, w in zip(sortie_times(self.scenario, done, records), done):
            forecast.take(w.vehicle_type, w.site, t.launch_s, t.home_s)
        return forecast

    def _no_relief(self, first: int, serve_from: int, longest: int) -> str:
        if longest >= 2:                   # the handover eats the whole sortie
            return (f"infeasible: battery: a sortie of {longest} slots cannot serve past a handover of "
                    f"{serve_from - first} (a sortie from {first * self.dt:g} s of the window stays "
                    f"{longest * self.dt:g} s on station): no relief can take over; shorten [fleet] handover_s")
        return (f"infeasible: battery: from {first * self.dt:g} s of the window no vehicle can stay on station: the "
                "ship is beyond what the battery allows from every launch site; add a site nearer the ship ([fleet] "
                "sites_geo) or a bigger battery")

    def _predicted(self, vehicle_type: int, site: int, first: int, last: int) -> tuple[float, float]:
        """Launch and landing [s] of a sortie of ``vehicle_type`` from ``site``: the type's probe's launch lead and
        flight home, longer or shorter by the distance out and back at its cruise airspeed."""
        probe, v = self.probes[vehicle_type], max(self.cruise_m_s[vehicle_type], 1.0)
        out, back = self.distances[site][first], self.distances[site][last]
        lead, tail, out0, back0 = 60.0 + out / v, 120.0 + back / v, out, back
        if probe and probe.get("endurance") and probe.get("launch_lead_s") is not None \
                and (measured := out_back_m(probe)):
            out0, back0 = measured
            span = probe["endurance"]["phases_s"]["service"]
            lead = float(probe["launch_lead_s"])
            tail = probe["endurance"]["duration_s"] - lead - (span[1] - span[0])
        return first * self.dt - (lead + (out - out0) / v), (last + 1) * self.dt + tail + (back - back0) / v

    def settle(self, wave: list[SortieWindow], record: Callable[[SortieWindow], dict], done: list[SortieWindow],
               say: Callable[[str], None]) -> SortieWindow | None:
        """The wave's sorties into ``done`` up to the first the battery cannot fly: that one shortened (returned,
        to be planned first in the next wave; the rest of the wave is cut again after it).  A sortie whose vehicle
        type, as planned, has no vehicle ready for its launch stops the wave too: it is cut again for another."""
        forecast = self._flown(done, [record(w) for w in done])
        for w in wave:
            rec = record(w)
            budget = battery_budget_failed(rec)
            if budget is None and rec["status"] == "ok" and len(self.sizers) > 1:
                t = sortie_times(self.scenario, [w], [rec])[0]
                if not forecast.available(w.vehicle_type, w.site, t.launch_s) \
                        and (w.first, w.vehicle_type) not in self.banned:
                    self.banned.add((w.first, w.vehicle_type))   # (chosen again when no type is ready: the gap is told)
                    return None
                forecast.take(w.vehicle_type, w.site, t.launch_s, t.home_s)
            if rec["status"] != "ok" and budget is None:
                raise InfeasibleError(f"infeasible: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}): "
                                      f"{rec['message'].removeprefix('infeasible: ')}")
            if budget is None:
                longer = self._longer(w, rec)
                if longer is not None:
                    say(f"sortie {len(done) + 1} (from {w.first * self.dt:g} s) came home with "
                        f"{unused_fraction(flown_budget(rec)):.0%} of its usable charge beyond the reserve: "
                        f"{longer.slots * self.dt:g} s on station instead of {w.slots * self.dt:g} s")
                    return longer
                done.append(w)
                continue
            self.refused.append((w, rec, budget))      # what it cost is a point of the sizer's fit too
            self.refused_at[w.first] = min(self.refused_at.get(w.first, w.slots), w.slots)
            fitted = fitted_slots(w, budget, self.dt)
            ok = self.fits_at.get(w.first)
            if ok is not None and fitted <= ok:        # between the longest that fitted and this one (bisection)
                fitted = max(ok, (ok + w.slots) // 2)
            shorter = shrunk_window(w, fitted)
            self.shrinks[w.first] = self.shrinks.get(w.first, 0) + 1
            why = (rec["message"] or "home below its reserve in its check").removeprefix("infeasible: ")
            if shorter is None:
                raise InfeasibleError(f"infeasible: battery: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}) "
                                      f"does not fit even shortened past its handover: {why}")
            if self.shrinks[w.first] > MAX_SHRINKS and ok is not None:
                self.grows[w.first] = MAX_GROWS        # the longest that fitted, as it is
                return shrunk_window(w, ok)
            if self.shrinks[w.first] > MAX_SHRINKS:
                raise InfeasibleError(f"infeasible: battery: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}) "
                                      f"still does not fit after {MAX_SHRINKS} shortenings: {why}")
            say(f"sortie {len(done) + 1} (from {w.first * self.dt:g} s) does not fit the battery for "
                f"{w.slots * self.dt:g} s on station: {fitted * self.dt:g} s")
            return shorter
        return None

    def _longer(self, w: SortieWindow, rec: dict) -> SortieWindow | None:
        """``w`` planned again longer when its flight came home with more than LENGTHEN_FRACTION of its usable charge
        beyond the reserve (sized by the battery, not the window's last sortie, at most MAX_GROWS times from one
        slot); else None."""
        budget = flown_budget(rec)
        if not isinstance(self.sizers[w.vehicle_type], SortieSizer):
            return None                       # [fleet] sortie_service_s: the length is the user's
        self.fits_at[w.first] = max(self.fits_at.get(w.first, 0), w.slots)
        if w.last >= self.n - 1 or self.grows.get(w.first, 0) >= MAX_GROWS \
                or unused_fraction(budget) <= LENGTHEN_FRACTION:
            return None
        slots = grown_slots(w, budget, self.dt, self.n)
        if w.first in self.refused_at:         # never as long as one the battery refused: between the two
            slots = min(slots, max(w.slots, (w.slots + self.refused_at[w.first]) // 2))
        if slots <= w.slots:
            return None
        self.grows[w.first] = self.grows.get(w.first, 0) + 1
        self.refused.append((w, rec, budget))          # what it cost is a point of the sizer's fit
        return replace(w, last=w.first + slots - 1)

    def refit(self, done: list[SortieWindow], records: list[dict]) -> None:
        """The sizers and the relay line fitted to what the sorties planned so far cost."""
        self.distances = launch_distances_m(self.scenario, relay_fit(records))
        flights = [(w, rec, flown_budget(rec)) for w, rec in zip(done, records)] + self.refused
        for vehicle_type, sizer in enumerate(self.sizers):
            if isinstance(sizer, SortieSizer):
                self.sizers[vehicle_type] = sizer.refitted([(budget, sum(out_back_m(rec) or (
                    self.distances[w.site][w.first], self.distances[w.site][w.last])))
                    for w, rec, budget in flights if w.vehicle_type == vehicle_type])


def plan_in_waves(cutter: WaveCutter, plan: Callable[[list[SortieWindow]], None],
                  record: Callable[[SortieWindow], dict], workers: int,
                  say: Callable[[str], None]) -> list[SortieWindow]:
    """Cut and plan the window in waves (WAVE_PER_WORKER sorties a worker, in order), refitting after each:
    ``plan(windows)`` plans those not planned yet, ``record(w)`` is a planned sortie's record."""
    done: list[SortieWindow] = []
    pending: SortieWindow | None = None
    while not done or done[-1].last < cutter.n - 1:
        wave = cutter.wave(done, [record(w) for w in done], pending, WAVE_PER_WORKER * workers)
        plan(wave)
        pending = cutter.settle(wave, record, done, say)
        cutter.refit(done, [record(w) for w in done])
    return done
