"""A campaign's schedule, pure arithmetic: the service window cut into sorties, and vehicles assigned to them.

The window is the scenario's ``[time]`` grid: slots 0 .. T-1, slot k from ``k*dt`` to ``(k+1)*dt`` on the campaign
clock (0 = the window's start).  A sortie plans a contiguous run of slots ``first .. last``; it *serves* (its radio
transmits) from ``serve_from`` on: the slots before that are its handover — the relief on station while the
vehicle it relieves still serves, so that at every instant exactly one vehicle transmits (the interference limit
then holds for what transmits, and the ship's rate is the serving sortie's).

Vehicles are identical (the scenario's parameters and battery), so the fewest that fly a set of sorties is the
largest number of sorties *busy* at one instant — from launch to landing plus the turnaround — (interval
partitioning: the greedy assignment by launch time to the vehicle free longest meets it), and with fewer vehicles
the first sortie no vehicle is ready for is the gap.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field, replace
from typing import Callable

__all__ = ["SortieWindow", "SortieTimes", "Assignment", "cut_windows", "next_window", "relief_first",
           "shrunk_window", "handover_slots",
           "assign_vehicles", "assign_by_site", "assign_by_group", "fewest_vehicles", "FleetForecast",
           "vehicles_lower_bound"]


@dataclass(frozen=True)
class SortieWindow:
    """Slots ``first .. last`` (inclusive) planned, ``serve_from .. last`` served, from launch site ``site``."""

    first: int
    last: int
    serve_from: int
    site: int = 0          # the launch and recovery site it flies from (0: the scenario's [launch])
    vehicle_type: int = 0  # the vehicle type that flies it ([fleet] vehicle_types; 0: the scenario's own)

    @property
    def slots(self) -> int:
        return self.last - self.first + 1

    @property
    def handover_slots(self) -> int:
        return self.serve_from - self.first


def handover_slots(handover_s: float, slot_s: float) -> int:
    """``[fleet] handover_s`` in whole slots, at least one."""
    return max(1, math.ceil(handover_s / slot_s - 1e-9))


def relief_first(prev: SortieWindow, overlap: int, *, even_first: bool = False) -> int:
    """The first slot of ``prev``'s relief: ``overlap`` slots before it takes over, on an even slot with
    ``even_first``."""
    first = prev.last + 1 - overlap
    return first - 1 if even_first and first % 2 else first


def next_window(prev: SortieWindow | None, sortie_slots: int, n_slots: int, overlap: int, *,
                even_first: bool = False) -> SortieWindow:
    """The sortie after ``prev`` (None: the first, from slot 0): it serves from the slot after ``prev``'s last, is on
    station ``overlap`` slots before that (one more where ``even_first`` moves an odd start back: the "alternating"
    protected user keeps its side) and plans ``sortie_slots`` slots in all, the window's end permitting.  Raises
    ValueError when it cannot serve one slot of its own."""
    if prev is None:
        return SortieWindow(0, max(0, min(sortie_slots, n_slots) - 1), 0)
    serve_from, first = prev.last + 1, relief_first(prev, overlap, even_first=even_first)
    last = min(first + sortie_slots - 1, n_slots - 1)
    if sortie_slots < 2 or last < serve_from:
        raise ValueError(f"a sortie of {sortie_slots} slots cannot serve past a handover of {serve_from - first}")
    return SortieWindow(first, last, serve_from)


def cut_windows(n_slots: int, sortie_slots: int | Callable[[int], int], overlap: int, *,
                even_first: bool = False) -> list[SortieWindow]:
    """The window 0 .. n_slots-1 cut into sorties (:func:`next_window`) of ``sortie_slots`` slots — a count, or a
    function of the slot a sortie is on station from (what the battery allows there) — the last possibly shorter.
    Raises ValueError when a sortie cannot serve one new slot."""
    length = sortie_slots if callable(sortie_slots) else (lambda first: sortie_slots)
    if length(0) < 2 or length(0) <= overlap:
        raise ValueError(f"a sortie of {length(0)} slots cannot serve past a handover of {overlap}")
    windows = [next_window(None, length(0), n_slots, overlap, even_first=even_first)]
    while windows[-1].last < n_slots - 1:
        first = relief_first(windows[-1], overlap, even_first=even_first)
        windows.append(next_window(windows[-1], length(first), n_slots, overlap, even_first=even_first))
    return windows


def shrunk_window(window: SortieWindow, slots: int) -> SortieWindow | None:
    """``window`` planned for ``slots`` slots from its first (it ends earlier; its relief takes over sooner), or None
    when that leaves it no slot of its own to serve."""
    last = window.first + slots - 1
    if slots < 2 or last < window.serve_from or last >= window.last:
        return None
    return replace(window, last=last)


@dataclass(frozen=True)
class SortieTimes:
    """One sortie on the campaign clock [s]: launch, on station (its first planned slot), serving from (the
    handover), off station (its last slot's end), home (landed)."""

    launch_s: float
    on_station_s: float
    serve_from_s: float
    off_station_s: float
    home_s: float


@dataclass(frozen=True)
class Assignment:
    """The vehicle (0-based) of each sortie, in the sorties' order; or the first gap: the sortie no vehicle is ready
    for (``gap_sortie``), how late its vehicle would be ready (``gap_late_s``) and the unserved time it leaves."""

    vehicles: tuple[int, ...]
    vehicles_used: int
    gap_sortie: int | None = None
    gap_late_s: float = 0.0
    gap_s: tuple[float, float] | None = None     # unserved (from, to) on the campaign clock


def assign_vehicles(times: list[SortieTimes], turnaround_s: float, vehicles: int | None = None) -> Assignment:
    """Vehicles to sorties, by launch time, each to the vehicle free longest; ``vehicles`` None: as many as needed
    (the fewest). With ``vehicles`` given, the first sortie no vehicle is ready for is a gap: a late relief leaves
    the ship unserved from the outgoing vehicle's leaving to the relief's arrival, less the handover."""
    order = sorted(range(len(times)), key=lambda k: times[k].launch_s)
    free: list[tuple[float, int]] = []          # (ready at, vehicle)
    given = [0] * len(times)
    used = 0
    for k in order:
        t = times[k]
        if free and free[0][0] <= t.launch_s + 1e-9:
            _, v = heapq.heappop(free)
        elif vehicles is None or used < vehicles:
            v = used
            used += 1
        elif not free:                       # no vehicle at all (a site the fleet has none left for)
            return Assignment(tuple(given), used, gap_sortie=k, gap_late_s=math.inf,
                              gap_s=(t.serve_from_s, t.off_station_s))
        else:
            late = free[0][0] - t.launch_s
            unserved = (t.serve_from_s, t.on_station_s + late) if t.on_station_s + late > t.serve_from_s else None
            return Assignment(tuple(given), used, gap_sortie=k, gap_late_s=late, gap_s=unserved)
        given[k] = v
        heapq.heappush(free, (t.home_s + turnaround_s, v))
    return Assignment(tuple(given), used)


def fewest_vehicles(times: list[SortieTimes], turnaround_s: float) -> int:
    """The largest number of sorties busy (launch to landing + turnaround) at one instant: no fewer vehicles can fly
    them, and :func:`assign_vehicles` uses exactly this many."""
    events = sorted([(t.launch_s, 1) for t in times] + [(t.home_s + turnaround_s, -1) for t in times],
                    key=lambda e: (e[0], e[1]))        # a vehicle back at an instant is ready for a launch then
    busy = most = 0
    for _, step in events:
        busy += step
        most = max(most, busy)
    return most


def assign_by_site(sites: list[int], times: list[SortieTimes], turnaround_s: float,
                   vehicles: int | None = None) -> tuple[Assignment, list[int]]:
    """:func:`assign_vehicles` at each launch site on its own (a vehicle lands where it took off, and flies its next
    sortie from there): (the assignment — vehicles numbered site by site —, the fewest vehicles of each site).  With
    ``vehicles`` given, each site in turn gets the fewest it needs; the first that cannot is the gap."""
    a, fewest = assign_by_group([(s, 0) for s in sites], times, turnaround_s, [vehicles])
    return a, [fewest.get((site, 0), 0) for site in range(max(sites, default=-1) + 1)]


def assign_by_group(groups: list[tuple[int, int]], times: list[SortieTimes], turnaround_s: float,
                    limits: list[int | None]) -> tuple[Assignment, dict[tuple[int, int], int]]:
    """:func:`assign_vehicles` for each (site, vehicle type) on its own — a vehicle lands where it took off, and a
    sortie planned for a type is flown by one — with at most ``limits[type]`` vehicles of each type (None: as many
    as needed): (the assignment, vehicles numbered group by group; the fewest vehicles of each group).  Each group in
    turn gets the fewest it needs of its type's vehicles left; the first that cannot is the gap."""
    keys = sorted(set(groups))
    fewest = {g: fewest_vehicles([t for h, t in zip(groups, times) if h == g], turnaround_s) for g in keys}
    given = [0] * len(times)
    offset = 0
    left = list(limits)
    for g in keys:
        mine = [k for k, h in enumerate(groups) if h == g]
        vehicle_type = g[1]
        room = left[vehicle_type]
        a = assign_vehicles([times[k] for k in mine], turnaround_s, None if room is None else min(fewest[g], room))
        if a.gap_sortie is not None:
            return Assignment(tuple(given), offset, gap_sortie=mine[a.gap_sortie], gap_late_s=a.gap_late_s,
                              gap_s=a.gap_s), fewest
        for k, v in zip(mine, a.vehicles):
            given[k] = offset + v
        offset += a.vehicles_used
        if room is not None:
            left[vehicle_type] = room - a.vehicles_used
    return Assignment(tuple(given), offset), fewest


@dataclass
class FleetForecast:
    """The fleet while the window is cut: when each vehicle in use is ready again (landed + turnaround), by launch
    site and vehicle type, and how many of each type are in use (``limits``: how many there are; None: no limit)."""

    limits: list[int | None]
    turnaround_s: float
    ready: dict[tuple[int, int], list[float]] = field(default_factory=dict)
    used: dict[int, int] = field(default_factory=dict)

    def available(self, vehicle_type: int, site: int, launch_s: float) -> bool:
        """A vehicle of ``vehicle_type`` can launch from ``site`` at ``launch_s``: one there is ready, or one more
        exists."""
        if any(r <= launch_s + 1e-9 for r in self.ready.get((site, vehicle_type), [])):
            return True
        limit = self.limits[vehicle_type]
        return limit is None or self.used.get(vehicle_type, 0) < limit

    def take(self, vehicle_type: int, site: int, launch_s: float, home_s: float) -> None:
        """A sortie of ``vehicle_type`` from ``site``: the vehicle there ready longest flies it (or a new one)."""
        pool = self.ready.setdefault((site, vehicle_type), [])
        ready = [r for r in pool if r <= launch_s + 1e-9]
        if ready:
            pool.remove(min(ready))
        else:
            self.used[vehicle_type] = self.used.get(vehicle_type, 0) + 1
        pool.append(home_s + self.turnaround_s)


def vehicles_lower_bound(window_s: float, station_max_s: float, ground_min_s: float, handover_s: float) -> int:
    """The fewest vehicles any schedule could cover ``window_s`` with, a relaxation: no sortie stays on station longer
    than ``station_max_s`` (the longest the battery allows anywhere in the window, its handover included), none
    spends less than ``ground_min_s`` away from it between two of its vehicle's sorties (flying home, the
    turnaround, the launch and the flight out, at the nearest the ship comes), and consecutive sorties overlap by
    ``handover_s``.  The window takes at least ``ceil((W - h) / (S - h))`` sorties; one vehicle serves again at
    the earliest ``S + G`` after it started serving, so it flies at most ``ceil(W / (S + G))`` of them."""
    if window_s <= 0.0:
        return 0
    if station_max_s <= handover_s:
        raise ValueError("a sortie must stay on station longer than its handover")
    if window_s <= station_max_s:
        return 1
    sorties = math.ceil((window_s - handover_s) / (station_max_s - handover_s) - 1e-9)
    per_vehicle = math.ceil(window_s / (station_max_s + max(ground_min_s, 0.0)) - 1e-9)
    return max(1, math.ceil(sorties / per_vehicle - 1e-9))
