"""A campaign's sorties: each one's scenario, where its vehicle flies from and serves from, how long its battery
keeps it on station, and when it launches and lands — arithmetic on the scenario and on the records of the sorties
planned so far (a record: what :func:`uavplan.app.campaign.plan_sortie` measured of a sortie's plan, check and
battery budget).  Nothing here plans or writes a file."""

from __future__ import annotations

import math
from typing import Any

from uavplan.errors import InfeasibleError
from uavplan.fleet.schedule import SortieTimes, SortieWindow, handover_slots
from uavplan.fleet.sizing import MIN_TRANSIT_M, SortieSizer
from uavplan.model.scenario import Scenario
from uavplan.voyage.tracks import datetime_text

__all__ = ["PROBE_SERVICE_S", "SIZING_SPARE", "sortie_scenario", "vehicle_types_of", "launch_sites_m",
           "launch_distances_m", "relay_geometry", "relay_fit", "probe_window", "sortie_sizer",
           "battery_budget_failed", "fitted_slots", "out_back_m", "longest_from", "flown_budget", "sortie_times",
           "LENGTHEN_FRACTION", "unused_fraction", "grown_slots"]


PROBE_SERVICE_S = 600.0
"""The probe plan's time on station [s] (capped by the window): long enough for the service's mean current."""


SIZING_SPARE = 0.95
"""The share of the charge left for the service (the usable less the flight there and back, from each sortie's
own distances) a sortie is planned for; a sortie that still does not fit is shortened."""


def sortie_scenario(scenario: Scenario, window: SortieWindow) -> Scenario:
    """The scenario of one sortie: its slots of the window (the ship where it is then, the service start's UTC),
    its share of ``[uav] energy_budget_j``, its handover slots (``[fleet] relief_slots``: its radio silent in
    them)."""
    dt = scenario.time.slot_s
    changes: dict[str, Any] = {"time.slots": window.slots, "fleet.relief_slots": window.handover_slots,
                               "uav.energy_budget_j": scenario.uav.energy_budget_j * window.slots / scenario.time.slots}
    start = scenario.start_unix_s           # (None without [time] start_utc)
    if start is not None:
        changes["time.start_utc"] = datetime_text(start + window.first * dt, millis=True)
    if not scenario.ship.track:
        ship = scenario.ship_positions_m()
        changes["ship.start_m"] = [float(v) for v in ship[window.first]]
        changes["ship.end_m"] = [float(v) for v in ship[window.last]]
    if window.site:
        changes["launch.position_m"] = list(launch_sites_m(scenario)[window.site])
    if scenario.fleet.vehicle_types:            # the vehicle type that flies it: its parameters and battery
        vehicle_type = scenario.fleet.vehicle_types[window.vehicle_type]
        changes["flight.params"] = {**scenario.flight.params, **vehicle_type["params"]}
        changes["battery.capacity_mah"] = vehicle_type["capacity_mah"]     # "auto": the type's own BATT_CAPACITY
    return scenario.replace(**changes)


def vehicle_types_of(scenario: Scenario) -> list[dict[str, Any]]:
    """The campaign's vehicle types: ``[fleet] vehicle_types``, else one — the scenario's own vehicle, ``[fleet]
    vehicles`` of it."""
    if scenario.fleet.vehicle_types:
        return [dict(t) for t in scenario.fleet.vehicle_types]
    return [{"name": "", "params": {}, "capacity_mah": "auto", "count": scenario.fleet.vehicles}]


def launch_sites_m(scenario: Scenario) -> list[tuple[float, float, float]]:
    """The campaign's launch and recovery sites, local frame [m]: the scenario's [launch] site, then ``[fleet]
    sites_geo``."""
    local = (scenario.frame.geodetic_to_local(lat, lon, alt) for lat, lon, alt in scenario.fleet.sites_geo)
    return [scenario.launch_site_m, *((float(x), float(y), float(z)) for x, y, z in local)]


# -- sizing -------------------------------------------------------------------------------------------------------
def launch_distances_m(scenario: Scenario, relay: tuple[float, float] = (1.0, 0.0)) -> list[list[float]]:
    """Each launch site's horizontal distance [m], per slot of the window, to where the UAV serves from: on the line
    from the TBS to the ship, the fraction ``a + b r`` of the way when the ship is ``r`` metres from the TBS
    (``relay`` = (a, b); (1, 0): the ship itself)."""
    ship = scenario.ship_positions_m()
    tx, ty = (float(v) for v in scenario.tbs.position_m[:2])
    a, b = relay
    points = []
    for p in ship:
        dx, dy = float(p[0]) - tx, float(p[1]) - ty
        f = min(max(a + b * math.hypot(dx, dy), 0.0), 1.5)
        points.append((tx + f * dx, ty + f * dy))
    return [[math.hypot(px - x, py - y) for px, py in points] for x, y, _ in launch_sites_m(scenario)]


def relay_geometry(scenario: Scenario, doc: dict) -> dict[str, Any] | None:
    """Where a sortie's plan (its result.json ``doc``) served from at its first and last slots: the ship's distance
    from the TBS and the UAV's fraction of the way there (``ends``: [[r_m, fraction], ...]), and its launch site's
    horizontal distance to those two positions (``out_m``, ``back_m``)."""
    slots = doc.get("slots") or []
    if not slots:
        return None
    tx, ty = (float(v) for v in scenario.tbs.position_m[:2])
    x, y, _ = scenario.launch_site_m
    ends = []
    for sl in (slots[0], slots[-1]):
        r = math.hypot(sl["ship_m"][0] - tx, sl["ship_m"][1] - ty)
        if r > 1.0:
            ends.append([r, math.hypot(sl["uav_m"][0] - tx, sl["uav_m"][1] - ty) / r])
    first, last = slots[0]["uav_m"], slots[-1]["uav_m"]
    return {"ends": ends, "out_m": math.hypot(first[0] - x, first[1] - y),
            "back_m": math.hypot(last[0] - x, last[1] - y)}


def relay_fit(records: list[dict]) -> tuple[float, float]:
    """(a, b): the UAV's fraction of the way from the TBS to the ship, a + b r, fitted (least squares) to the
    planned sorties' first and last slots — a UAV serves nearer the TBS, in proportion, the farther out the ship;
    one distance (or none) fits the mean fraction (1: the ship, before any is planned)."""
    pts = [tuple(e) for rec in records if rec and rec.get("relay") for e in rec["relay"].get("ends", [])]
    if not pts:
        return 1.0, 0.0
    mean_r = sum(r for r, _ in pts) / len(pts)
    mean_f = sum(f for _, f in pts) / len(pts)
    spread = sum((r - mean_r) ** 2 for r, _ in pts)
    if max(r for r, _ in pts) - min(r for r, _ in pts) < MIN_TRANSIT_M or spread <= 0:
        return mean_f, 0.0
    b = sum((r - mean_r) * (f - mean_f) for r, f in pts) / spread
    return mean_f - b * mean_r, b


def probe_window(scenario: Scenario, vehicle_type: int = 0) -> SortieWindow:
    """The probe plan of vehicle type ``vehicle_type``: the window's first 10 minutes (or less), from the site nearest
    the ship."""
    n, dt = scenario.time.slots, scenario.time.slot_s
    d = launch_distances_m(scenario)
    site = min(range(len(d)), key=lambda k: d[k][0])
    return SortieWindow(0, min(n, max(2, math.ceil(PROBE_SERVICE_S / dt))) - 1, 0, site, vehicle_type)


def sortie_sizer(scenario: Scenario, probe: dict | None, cruise_m_s: float,
                 vehicle_type: int = 0) -> tuple[SortieSizer | int, str]:
    """How long each sortie is: ``[fleet] sortie_service_s`` (a slot count), or a :class:`SortieSizer` from the probe
    plan's battery budget (``probe``: its record) — the usable charge less the flight there and back (from the
    distance to the ship where each sortie starts and ends) over the service's current, x SIZING_SPARE."""
    dt, n = scenario.time.slot_s, scenario.time.slots
    fleet = scenario.fleet
    if fleet.sortie_service_s != "auto":
        return (max(2, min(n, int(fleet.sortie_service_s // dt))),
                f"[fleet] sortie_service_s = {fleet.sortie_service_s:g} s")
    budget = (probe or {}).get("endurance")
    if not budget:
        raise InfeasibleError(f"infeasible: the first sortie cannot be planned: {(probe or {}).get('message', '')}")
    assert probe is not None                # (it has a budget)
    w = probe_window(scenario, vehicle_type)
    sizer = SortieSizer.from_budget(budget, launch_distances_m(scenario, relay_fit([probe]))[w.site], w.first,
                                    w.last, dt, spare=SIZING_SPARE, cruise_m_s=cruise_m_s, out_back_m=out_back_m(probe))
    if sizer.slots(0) <= handover_slots(fleet.handover_s, dt):
        raise InfeasibleError(
            f"infeasible: battery: a sortie cannot stay on station past its handover "
            f"({handover_slots(fleet.handover_s, dt) * dt:g} s): the flight there and back takes "
            f"{sizer.there_and_back_mah(0, 0):.0f} mAh of {sizer.usable_mah:.0f} usable, and the service "
            f"{sizer.service_mah_s * 60:.0f} mAh a minute")
    return sizer, f"the battery (the probe plan): {sizer.describe()}"


def battery_budget_failed(rec: dict) -> dict | None:
    """The budget of a sortie the battery cannot fly — refused by the plan, or home below its reserve in its check
    (the flight checked is the one judged) — else None."""
    if rec["status"] == "battery":
        return rec.get("endurance")
    checked = rec.get("check_endurance")
    if rec["status"] == "ok" and checked and checked["margin_mah"] < 0:
        return checked
    return None


def fitted_slots(w: SortieWindow, budget: dict, slot_s: float) -> int:
    """The slots a sortie the battery could not fly keeps: its charge over the usable (``-margin_mah``) and
    SIZING_SPARE of its service taken off at the service's own current, a slot at least."""
    span = budget["phases_s"]["service"]
    rate_mah_s = budget["phases_mah"]["service"] / max(span[1] - span[0], 1e-6)
    deficit_mah = max(0.0, -budget["margin_mah"]) + (1.0 - SIZING_SPARE) * budget["phases_mah"]["service"]
    return w.slots - max(1, math.ceil(deficit_mah / max(rate_mah_s * slot_s, 1e-9) - 1e-9))


LENGTHEN_FRACTION = 0.08
"""A sortie (but the window's last) that comes home with more than this share of its usable charge beyond the
reserve is planned again longer: its own flight says it could have stayed."""


def unused_fraction(budget: dict) -> float:
    """The share of the usable charge (capacity less the reserve) a flight brings home beyond the reserve."""
    usable = budget["capacity_mah"] - budget["reserve_mah"]
    return max(0.0, budget["margin_mah"]) / max(usable, 1e-9)


def grown_slots(w: SortieWindow, budget: dict, slot_s: float, n_slots: int) -> int:
    """The slots a sortie that came home with charge to spare could fly: its margin beyond SIZING_SPARE of its
    service, at the service's own current, added (the window's end caps it)."""
    span = budget["phases_s"]["service"]
    rate_mah_s = budget["phases_mah"]["service"] / max(span[1] - span[0], 1e-6)
    spare_mah = budget["margin_mah"] - (1.0 - SIZING_SPARE) * budget["phases_mah"]["service"]
    extra = max(0, math.floor(SIZING_SPARE * spare_mah / max(rate_mah_s * slot_s, 1e-9)))
    return min(w.slots + extra, n_slots - w.first)


def out_back_m(rec: dict) -> tuple[float, float] | None:
    relay = rec.get("relay") if rec else None
    return (relay["out_m"], relay["back_m"]) if relay else None


def longest_from(sizer: SortieSizer | int, distances: list[list[float]], first: int) -> tuple[int, int]:
    """(slots, site) of the longest sortie from slot ``first``: the site whose distances to the ship allow most; of
    those (a fixed ``sortie_service_s``, or the window's end capping them) the nearest out and back."""
    n = len(distances[0])
    lengths = [sizer.at(d).slots(first) if isinstance(sizer, SortieSizer) else sizer for d in distances]

    def out_and_back(k: int) -> float:
        return distances[k][first] + distances[k][min(first + max(lengths[k], 1), n) - 1]

    site = max(range(len(distances)), key=lambda k: (min(lengths[k], n - first), -out_and_back(k), -k))
    return lengths[site], site


def flown_budget(rec: dict) -> dict:
    """The budget of the flight judged: the check's, else the plan's."""
    return rec.get("check_endurance") or rec["endurance"]


def sortie_times(scenario: Scenario, windows: list[SortieWindow], records: list[dict]) -> list[SortieTimes]:
    dt = scenario.time.slot_s
    out = []
    for w, rec in zip(windows, records):
        on = w.first * dt
        launch = on - float(rec["launch_lead_s"] or 0.0)
        out.append(SortieTimes(launch_s=launch, on_station_s=on, serve_from_s=w.serve_from * dt,
                               off_station_s=(w.last + 1) * dt,
                               home_s=launch + float(rec["endurance"]["duration_s"])))
    return out
