"""The rate against the vehicles: a campaign's service flown for the rate, or for the fleet — its legs slower,
then held nearer the launch site (a shorter flight there and back, longer sorties, at a cost in rate) — each level
a whole campaign planned by the caller; the choice (the best rate a fleet given holds, or the fewest vehicles that
hold a rate floor), the table of what was planned, and the lower bound of one level's fleet."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from uavplan.errors import InfeasibleError
from uavplan.fleet.schedule import SortieWindow, vehicles_lower_bound
from uavplan.fleet.sizing import SortieSizer
from uavplan.fleet.sortie import launch_distances_m, relay_fit
from uavplan.model.scenario import Scenario

__all__ = ["Level", "FOR_RATE", "Schedule", "level_text", "levels_for", "midpoint_of", "choose", "BISECTIONS",
           "trade_table", "row_text", "trade_text", "RateFloorUnmet", "campaign_lower_bound", "fewest_any_service",
           "length_s", "SPEED_LADDER", "REACH_LADDER"]

Level = tuple[float | None, float | None]
"""How a sortie's service is flown for the fleet: (its legs' speed cap [m/s], its reach from the launch site [m]);
(None, None): for the rate alone."""
FOR_RATE: Level = (None, None)



@dataclass
class Schedule:
    """One cut of the window into planned sorties, their service flown at ``level``."""

    level: Level
    windows: list[SortieWindow]
    records: list[dict]
    times: list
    assignment: Any
    per_group: dict
    sized: list
    limits: list
    bound: int

    @property
    def fewest(self) -> int:
        return sum(self.per_group.values())

    @property
    def min_rate_bps_hz(self) -> float:
        return min(float(r["min_rate_bps_hz"]) for r in self.records)

    @property
    def fits_fleet(self) -> bool:
        return self.assignment.gap_sortie is None

    def row(self) -> dict[str, Any]:
        margins = [(r.get("check_endurance") or r.get("endurance") or {}).get("margin_mah") for r in self.records]
        known = [m for m in margins if m is not None]
        return {"vehicles": self.fewest, "min_rate_bps_hz": round(self.min_rate_bps_hz, 4),
                "sorties": len(self.windows), "least_margin_mah": round(min(known), 1) if known else None,
                "service_speed_cap_m_s": self.level[0], "reach_m": self.level[1],
                "vehicles_lower_bound": self.bound}


def level_text(level: Level) -> str:
    parts = ([f"legs <= {level[0]:.1f} m/s"] if level[0] is not None else []) + (
        [f"within {level[1]:.0f} m of the launch site"] if level[1] is not None else [])
    return ", ".join(parts) if parts else "for the rate"


SPEED_LADDER = (2.0 / 3.0, 1.0 / 3.0, 0.0)
"""The service's speed caps tried for fewer vehicles, as fractions of the way from the most frugal cap (the battery
fit's: the envelope's floor plus a tenth of its band, at least 0.5 m/s) to the fastest leg the rate-optimal probe
flies (none when that probe already flies at its floor, as small UAVs do)."""
REACH_LADDER = (0.85, 0.7, 0.55, 0.4)
"""Then the service's reach from the launch site, as fractions of the farthest the rate-optimal sorties serve from:
a shorter flight there and back, more time on station, the ship served from farther (the legs kept slow too: held
in, the plan would otherwise fly faster legs to keep its geometry)."""


def _fastest_leg_m_s(probe_doc: dict) -> float | None:
    """The fastest leg (horizontal ground speed) of a plan's result.json."""
    return max((float(np.hypot(*sl["uav_velocity_m_s"][:2])) for sl in probe_doc["slots"]), default=None)


def _farthest_m(first: Schedule) -> float | None:
    """The farthest from its launch site any of ``first``'s sorties serves from (at its start or its end)."""
    return max((max(r["relay"]["out_m"], r["relay"]["back_m"]) for r in first.records if r.get("relay")),
               default=None)


def levels_for(probe_doc: dict | None, first: Schedule, *, user_length: bool = False) -> list[Level]:
    """The ways to fly the service for fewer vehicles, most rate first: its legs slower (SPEED_LADDER, from the
    rate-optimal probe's plan ``probe_doc``), then also nearer the launch site (REACH_LADDER, from where ``first``'s
    sorties served); none when the sorties' length is the user's (``user_length``: [fleet] sortie_service_s)."""
    if user_length:
        return []
    caps: list[float] = []
    slow = None                                   # the legs at the floor (with room for the speed loop)
    if probe_doc is not None:
        env = probe_doc["flight"]["envelope"]
        floor, hi = float(env["speed_min_m_s"]), float(env["speed_max_m_s"])
        fastest = _fastest_leg_m_s(probe_doc) or hi
        top, lo = min(hi, fastest), floor + max(0.5, 0.1 * (hi - floor))
        slow = round(min(lo, max(top, floor + 0.5)), 2) if hi > floor + 1.0 else None
        if top - lo >= 0.5:
            caps = [round(lo + f * (top - lo), 2) for f in SPEED_LADDER]
    levels: list[Level] = [(c, None) for c in caps]
    far = _farthest_m(first) or 0.0
    if far > 1000.0:
        levels += [(caps[-1] if caps else slow, round(f * far, -1)) for f in REACH_LADDER]
    return levels


class RateFloorUnmet(InfeasibleError):
    """[fleet] min_rate_bps_hz above what the campaign can guarantee (exit 3)."""


BISECTIONS = 2
"""Levels planned between two rungs of the ladder where the fleet changes (each a whole campaign): the rung with
fewer vehicles below the floor, or the first the fleet given flies — a level between may hold more rate."""


def midpoint_of(probe_doc: dict | None, first: Schedule) -> Callable[[Level, Level], Level | None]:
    """``between(a, b)``: the level halfway between two levels — the caps' mean (no cap: the fastest leg of the
    rate-optimal probe), the reaches' mean (no reach: the farthest the rate-optimal sorties serve from) — or None
    when it is one of them (the rungs are as close as they go)."""
    fastest = _fastest_leg_m_s(probe_doc) if probe_doc is not None else None
    far = _farthest_m(first)

    def mean(x: float | None, y: float | None, free: float | None, digits: int) -> float | None:
        if x is None and y is None:
            return None
        x = free if x is None else x
        y = free if y is None else y
        if x is None or y is None:
            return y if x is None else x
        return round(0.5 * (x + y), digits)

    def between(a: Level, b: Level) -> Level | None:
        mid = (mean(a[0], b[0], fastest, 2), mean(a[1], b[1], far, -1))
        return None if mid in (a, b) else mid

    return between


def choose(plan: Callable[[Level], Schedule], levels: Callable[[Schedule], list[Level]], floor: float,
           say: Callable[[str], None], fewest_possible: Callable[[Schedule], int] | None = None,
           between: Callable[[Schedule], Callable[[Level, Level], Level | None]] | None = None
           ) -> tuple[Schedule, list[Schedule]]:
    """The schedule to fly, and every schedule planned for the choice (the rate against the vehicles).

    The campaign flown for the rate first (``plan(level)`` plans the campaign at a level).  Where the fleet given
    cannot fly it (``[fleet] vehicles = N``: the best rate N vehicles hold) or a rate floor is given
    (``min_rate_bps_hz``: the fewest vehicles that hold it), the service is flown for the fleet down ``levels(first)``
    (:func:`levels_for`) — slower, then nearer the launch site: each step a lower
    rate, longer sorties — until the fleet flies it (N), or while the floor holds (the floor: the fewest vehicles
    of the levels that hold it).  ``fewest_possible(first)``: the fewest vehicles any level could use (a fleet given
    below it is refused without planning the levels).  ``between(first)`` (:func:`midpoint_of`): the level halfway
    between two — where the fleet changes between two rungs, BISECTIONS levels between them are planned for more
    rate."""
    first = plan(FOR_RATE)
    if floor > 0 and first.min_rate_bps_hz < floor:
        raise RateFloorUnmet(
            f"infeasible: [fleet] min_rate_bps_hz = {floor:g}: the campaign flown for the rate alone guarantees "
            f"{first.min_rate_bps_hz:.3f} bit/s/Hz (its weakest sortie): no fleet holds the floor; lower "
            "min_rate_bps_hz or serve from nearer the ship")
    tried, chosen = [first], first
    if first.fits_fleet and (floor <= 0 or first.fewest <= 1):
        return chosen, tried
    given = sum(v for v in first.limits if v is not None) if all(v is not None for v in first.limits) else None
    if not first.fits_fleet and given is not None and fewest_possible is not None and given < fewest_possible(first):
        say(f"campaign: {given} vehicle{'s' if given != 1 else ''} cannot cover the window however the service "
            f"flies (at least "
            f"{fewest_possible(first)})")
        return chosen, tried
    mid = between(first) if between is not None else None
    prev = first                                    # the level planned before
    for level in levels(first):
        say(f"campaign: {chosen.fewest} vehicles as flown ({level_text(chosen.level)}); for fewer, the service "
            f"{level_text(level)}")
        try:
            s = plan(level)
        except InfeasibleError as exc:
            say(f"campaign: the service {level_text(level)}: {exc}")
            continue
        tried.append(s)
        if floor > 0 and s.min_rate_bps_hz < floor:
            if mid is not None and s.fewest < chosen.fewest and prev.min_rate_bps_hz >= floor:
                chosen = _between_for_floor(plan, mid, prev, s, chosen, floor, tried, say)
            break                                   # the floor is lost from here on
        if not chosen.fits_fleet:
            if s.fits_fleet or s.fewest < chosen.fewest:
                chosen = s
            if chosen.fits_fleet and floor <= 0:
                if mid is not None:
                    chosen = _between_for_fleet(plan, mid, prev, s, tried, say)
                break                               # the best rate the fleet given holds
            prev = s
            continue
        if s.fits_fleet and s.fewest < chosen.fewest:
            chosen = s
        if chosen.fewest <= 1:                      # (each level's lower bound is its own: the next may go lower)
            break
        prev = s
    if floor > 0 and not chosen.fits_fleet:
        fleet = [s for s in tried if s.fits_fleet]
        held = (f"they hold at best {max(s.min_rate_bps_hz for s in fleet):.3f} bit/s/Hz" if fleet
                else "none of the services planned fits them")
        raise RateFloorUnmet(
            f"infeasible: [fleet] min_rate_bps_hz = {floor:g} with [fleet] vehicles = "
            f"{sum(v for v in chosen.limits if v is not None)}: {held} "
            f"({', '.join(row_text(r) for r in trade_table(chosen, tried))}); more vehicles, or a lower floor")
    if floor > 0 and chosen.min_rate_bps_hz < floor:
        raise RateFloorUnmet(
            f"infeasible: [fleet] min_rate_bps_hz = {floor:g}: {chosen.fewest} vehicles guarantee at best "
            f"{chosen.min_rate_bps_hz:.3f} bit/s/Hz ({', '.join(row_text(r) for r in trade_table(chosen, tried))}); "
            "more vehicles ([fleet] vehicles), or a lower floor")
    return chosen, tried


def _planned(plan, level: Level, tried: list[Schedule], say) -> Schedule | None:
    say(f"campaign: between two levels, the service {level_text(level)}")
    try:
        s = plan(level)
    except InfeasibleError as exc:
        say(f"campaign: the service {level_text(level)}: {exc}")
        return None
    tried.append(s)
    return s


def _bisect(plan, between, lo: Schedule, hi: Schedule, best: Schedule, tried: list[Schedule], say,
            towards_hi: Callable[[Schedule], bool], better: Callable[[Schedule, Schedule], bool]) -> Schedule:
    """BISECTIONS levels between ``lo`` and ``hi``: each planned one that ``towards_hi`` replaces ``hi``, else
    ``lo``; the best of ``best`` and those ``better`` than it."""
    for _ in range(BISECTIONS):
        level = between(lo.level, hi.level)
        m = _planned(plan, level, tried, say) if level is not None else None
        if m is None:
            break
        if towards_hi(m):
            hi = m
            if better(m, best):
                best = m
        else:
            lo = m
    return best


def _between_for_floor(plan, between, lo: Schedule, hi: Schedule, chosen: Schedule, floor: float,
                       tried: list[Schedule], say) -> Schedule:
    """``hi`` flies fewer vehicles than ``lo`` but below the floor: a level between that holds the floor with fewer
    vehicles (the one with most rate of those planned), else ``chosen``."""
    def qualifies(m: Schedule, best: Schedule) -> bool:
        return m.min_rate_bps_hz >= floor and m.fits_fleet and (
            m.fewest < best.fewest or (m.fewest == best.fewest and m.min_rate_bps_hz > best.min_rate_bps_hz))

    # below the floor, or fewer vehicles holding it (then more rate towards ``lo``?): towards ``hi``
    return _bisect(plan, between, lo, hi, chosen, tried, say,
                   lambda m: m.min_rate_bps_hz < floor or qualifies(m, chosen), qualifies)


def _between_for_fleet(plan, between, lo: Schedule, hi: Schedule, tried: list[Schedule], say) -> Schedule:
    """The fleet given flies ``hi`` but not ``lo``: a level between that it flies with more rate, else ``hi``."""
    return _bisect(plan, between, lo, hi, hi, tried, say, lambda m: m.fits_fleet,
                   lambda m, best: m.min_rate_bps_hz > best.min_rate_bps_hz)


def trade_table(chosen: Schedule, tried: list[Schedule]) -> list[dict[str, Any]]:
    """The best guaranteed minimum rate planned for each number of vehicles (the chosen schedule marked)."""
    best: dict[int, Schedule] = {}
    for s in tried:
        if s.fewest not in best or s.min_rate_bps_hz > best[s.fewest].min_rate_bps_hz:
            best[s.fewest] = s
    best[chosen.fewest] = chosen
    return [{**best[v].row(), "chosen": best[v] is chosen} for v in sorted(best)]


def row_text(r: dict) -> str:
    return (f"{r['vehicles']} vehicles {r['min_rate_bps_hz']:.3f} bit/s/Hz "
            f"({level_text((r['service_speed_cap_m_s'], r['reach_m']))})")


def trade_text(table: list[dict], bound: int) -> str:
    if len(table) < 2 and all(r["service_speed_cap_m_s"] is None and r["reach_m"] is None for r in table):
        return ""
    return (f"; with the service flown for the fleet: {', '.join(row_text(r) for r in table)}; no schedule of "
            f"that service can use fewer than {bound}")


def campaign_lower_bound(scenario: Scenario, sizers: list, times: list, overlap: int, records: list[dict],
                 reach_m: float | None = None) -> int:
    """:func:`uavplan.fleet.schedule.vehicles_lower_bound` of the campaign: the longest time on station any sortie
    could have (each type's battery from the site nearest the ship at its nearest, no spare; or [fleet]
    sortie_service_s), the shortest time away from it between two sorties of a vehicle (the planned sorties'
    shortest flights there and back, flown economically, plus the turnaround)."""
    dt = scenario.time.slot_s
    distances = launch_distances_m(scenario, relay_fit(records))    # where the sorties relayed from
    station = []
    for sizer in sizers:
        if isinstance(sizer, SortieSizer):
            d_min = min(min(d) for d in distances)
            if reach_m is not None:                 # the service kept within reach of the launch site
                d_min = min(d_min, reach_m)
            room = sizer.usable_mah - sizer.base_mah - sizer.per_m_mah * 2.0 * d_min
            station.append(room / max(sizer.service_mah_s, 1e-9))
        else:
            station.append(sizer * dt)
    ground = min(t.on_station_s - t.launch_s for t in times) + min(t.home_s - t.off_station_s for t in times)
    return vehicles_lower_bound(scenario.duration_s, min(max(station), scenario.duration_s),
                                ground + scenario.fleet.turnaround_s, overlap * dt)


def length_s(sizer: SortieSizer | int, slot_s: float) -> float:
    """The first sortie's time on station [s]."""
    return (sizer.slots(0) if isinstance(sizer, SortieSizer) else sizer) * slot_s


def fewest_any_service(scenario: Scenario, sizers: list, overlap: int) -> int:
    """The fewest vehicles any level of the service could cover the window with: the relaxation of
    :func:`campaign_lower_bound` with the service relayed from the launch site itself (no flight there and back)
    and nothing but the turnaround between two sorties of a vehicle — at the service current the sizers measured
    (a level that flies slower draws less: then no bound, 1)."""
    dt = scenario.time.slot_s
    station = []
    for sizer in sizers:
        if not isinstance(sizer, SortieSizer):
            station.append(sizer * dt)
            continue
        station.append((sizer.usable_mah - sizer.base_mah) / max(sizer.service_mah_s, 1e-9))
    return vehicles_lower_bound(scenario.duration_s, min(max(station), scenario.duration_s),
                                scenario.fleet.turnaround_s, overlap * dt)
