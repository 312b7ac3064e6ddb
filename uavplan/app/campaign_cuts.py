"""A campaign planned again on the cuts of an earlier one (``uavplan campaign --cuts-from OLD/campaign.json``): the
rest of a campaign re-planned before a launch, from what is known then.

The cutter is not run: the sorties are the earlier campaign's — the same slots of the same clock, from the same
sites, by the same vehicle types, their service flown as it was (its speed cap and reach) — each planned anew for
the new inputs (a newer ship track or route, a newer forecast), so a sortie whose own inputs did not change is found
in the sortie cache (:mod:`uavplan.app.sortie_cache`) and copied, and only the changed ones are planned.  The
handovers, and so the relief-on-station rule, are the earlier campaign's.  The new window may start later — the
rest of the campaign: the sorties already serving then (in the air) are dropped; start it where the next one comes on
station (its first slot, its relief slots then silent as planned: the outgoing vehicle serves them), or at its
takeover — but not earlier, and must end where a sortie of the earlier one ends.  A sortie the new inputs no longer
let fly (the battery, an infeasible
plan) is refused, naming it: plan the campaign afresh then.
"""

from __future__ import annotations

from datetime import datetime

from uavplan.app.campaign_sortie import sortie_sizing
from uavplan.errors import InfeasibleError, InputError
from uavplan.fleet.schedule import SortieWindow, assign_by_group, handover_slots
from uavplan.fleet.sortie import sortie_times, vehicle_types_of
from uavplan.fleet.trade import Schedule, campaign_lower_bound

__all__ = ["kept_windows", "kept_schedule"]


def _utc(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def kept_windows(scenario, old: dict) -> list[SortieWindow]:
    """The earlier campaign's sorties on the new scenario's slots (see the module's text)."""
    dt, n = scenario.time.slot_s, scenario.time.slots
    window = old["window"]
    if abs(float(window["slot_s"]) - dt) > 1e-9:
        raise InputError(f"--cuts-from: its slots are {window['slot_s']:g} s, the scenario's {dt:g} s; plan with the "
                         "same [time] slot_s, or without --cuts-from")
    shift = 0
    if window.get("start_utc") and scenario.start_unix_s is not None:
        offset = (_utc(window["start_utc"]) - scenario.start_unix_s) / dt
        if abs(offset - round(offset)) > 1e-6 or offset > 1e-6:
            raise InputError(f"--cuts-from: the scenario's window starts at {scenario.time.start_utc}, not on a slot "
                             f"of the earlier campaign's at or after its start {window['start_utc']}; start it there")
        shift = round(offset)
    types = {t["name"]: k for k, t in enumerate(scenario.fleet.vehicle_types)}
    out = []
    for s in old["sorties"]:
        first, last, serve = s["first_slot"] + shift, s["last_slot"] + shift, s["serve_from_slot"] + shift
        if serve < 0:
            continue                                      # serving (or flown) before the new window starts
        out.append(SortieWindow(max(first, 0), last, serve, int(s.get("site", 1)) - 1,
                                types.get(s.get("vehicle_type"), 0)))
    if not out or out[-1].last != n - 1:
        ends = ", ".join(str(w.last + 1) for w in out) or "none"
        raise InputError(f"--cuts-from: the scenario's window ({n} slots) must end where a sortie of the earlier "
                         f"campaign ends (after slot {ends} of it); set [time] slots to one of those")
    return out


def kept_schedule(scenario, work, file_params, say, old: dict) -> Schedule:
    """The earlier campaign's cuts planned for the new inputs, the vehicles assigned as a campaign's are."""
    trade = old.get("trade") or {}
    level = (trade.get("service_speed_cap_m_s"), trade.get("reach_m"))
    work.level = level
    windows = kept_windows(scenario, old)
    dt = scenario.time.slot_s
    say(f"campaign: {len(windows)} sorties on the cuts of the earlier campaign ({scenario.time.slots} slots of "
        f"{dt:g} s); each planned for the new inputs, the unchanged ones reused")
    work.plan(windows)
    records = [work.planned(w) for w in windows]
    for k, (w, rec) in enumerate(zip(windows, records)):
        if rec["status"] != "ok":
            raise InfeasibleError(f"--cuts-from: sortie {k + 1} (slots {w.first}-{w.last}) no longer flies with the "
                                  f"new inputs ({rec['message']}); plan the campaign without --cuts-from")
    types = vehicle_types_of(scenario)
    _, _, sized = sortie_sizing(scenario, work, file_params)
    times = sortie_times(scenario, windows, records)
    limits = [None if t["count"] == "auto" else int(t["count"]) for t in types]
    assignment, per_group = assign_by_group([(w.site, w.vehicle_type) for w in windows], times,
                                            scenario.fleet.turnaround_s, limits)
    bound = campaign_lower_bound(scenario, [z for z, _ in sized], times, handover_slots(scenario.fleet.handover_s, dt),
                                 records, level[1])
    return Schedule(level, windows, records, times, assignment, per_group, sized, limits, bound)
