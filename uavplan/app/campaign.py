"""``uavplan campaign``: a fleet relieving each other so that the ship is served over the whole ``[time]`` window.

The window is cut into sorties (:mod:`uavplan.fleet.schedule`) as long as the battery allows — measured on a
probe plan of the window's start, then each sortie planned, exported, budgeted and checked by today's pipeline
(:func:`uavplan.app.pipeline.run_pipeline`) for its own slots, ship track, weather and energy share, side by side
in a process pool.  A sortie the battery cannot fly is shortened and the window cut again after it.  Vehicles are then
assigned (the fewest that fly the sorties, or the ``[fleet] vehicles`` given: too few is a gap, exit 3), and the
campaign is written: ``sortie_NN/`` (today's plan files, check.json included), ``campaign.json``,
``campaign.csv`` and ``campaign.png``.

The work is staged in a hidden directory beside ``--out`` (``.NAME.campaign-KEY``, the key a hash of the
scenario and vehicle): a run that stops — interrupted, or refused for a gap — is resumed by the same command,
each sortie already planned for the same window reused; ``--out`` appears only complete.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace
import hashlib
import json
import math
import os
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Callable

from uavplan.app.pipeline import BatteryRefusal, run_pipeline
from uavplan.app.sweep import dask_client
from uavplan.errors import InfeasibleError, InputError, ScenarioError
from uavplan.fleet.schedule import (FleetForecast, SortieTimes, SortieWindow, assign_by_group, handover_slots,
                                    next_window, relief_first, shrunk_window)
from uavplan.fleet.sizing import MIN_TRANSIT_M, SortieSizer
from uavplan.model.scenario import Scenario, scenario_from_dict, scenario_to_dict
from uavplan.model.scenario.io import with_grib2_weather
from uavplan.model.vehicle import params_for
from uavplan.output import check_output_dir, dump_json
from uavplan.voyage.tracks import datetime_text

__all__ = ["run_campaign", "sortie_scenario", "CampaignGap", "PROBE_SERVICE_S", "SIZING_SPARE"]

PROBE_SERVICE_S = 600.0
"""The probe plan's time on station [s] (capped by the window): long enough for the service's mean current."""
SIZING_SPARE = 0.95
"""The share of the charge left for the service (the usable less the flight there and back, from each sortie's
own distances) a sortie is planned for; a sortie that still does not fit is shortened."""
WAVE_PER_WORKER = 3
"""Sorties cut ahead per worker before the next refit of the sizer (a shortened sortie discards the rest of its
wave: they are cut again after it)."""
READY_MARGIN_S = 60.0
"""A vehicle type is chosen for a sortie only when one of its vehicles is predicted ready this long before the
predicted launch (the prediction is the probe's flight, longer or shorter by the distance)."""
MAX_SHRINKS = 6
"""At most this many shortenings of the sortie from one slot (each costs a wave planned again)."""
STATE = "campaign_state.json"


class CampaignGap(InfeasibleError):
    """Too few vehicles: the ship would go unserved (exit 3; the message says where the gap is)."""


def sortie_scenario(scenario: Scenario, window: SortieWindow) -> Scenario:
    """The scenario of one sortie: its slots of the window (the ship where it is then, the service start's UTC),
    its share of ``[uav] energy_budget_j``, its handover slots (``[fleet] relief_slots``: its radio silent in
    them)."""
    dt = scenario.time.slot_s
    changes: dict[str, Any] = {"time.slots": window.slots, "fleet.relief_slots": window.handover_slots,
                               "uav.energy_budget_j": scenario.uav.energy_budget_j * window.slots / scenario.time.slots}
    if scenario.time.start_utc:
        changes["time.start_utc"] = datetime_text(scenario.start_unix_s + window.first * dt, millis=True)
    if not scenario.ship.track:
        ship = scenario.ship_positions_m()
        changes["ship.start_m"] = [float(v) for v in ship[window.first]]
        changes["ship.end_m"] = [float(v) for v in ship[window.last]]
    if window.site:
        changes["launch.position_m"] = list(launch_sites_m(scenario)[window.site])
    if scenario.fleet.vehicle_types:            # the vehicle type that flies it: its parameters and battery
        kind = scenario.fleet.vehicle_types[window.kind]
        changes["flight.params"] = {**scenario.flight.params, **kind["params"]}
        changes["battery.capacity_mah"] = kind["capacity_mah"]     # "auto": the type's own BATT_CAPACITY
    return scenario.replace(**changes)


def vehicle_kinds(scenario: Scenario) -> list[dict[str, Any]]:
    """The campaign's vehicle types: ``[fleet] vehicle_types``, else one — the scenario's own vehicle, ``[fleet]
    vehicles`` of it."""
    if scenario.fleet.vehicle_types:
        return [dict(t) for t in scenario.fleet.vehicle_types]
    return [{"name": "", "params": {}, "capacity_mah": "auto", "count": scenario.fleet.vehicles}]


def launch_sites_m(scenario: Scenario) -> list[tuple[float, float, float]]:
    """The campaign's launch and recovery sites, local frame [m]: the scenario's [launch] site, then ``[fleet]
    sites_geo``."""
    more = [tuple(float(v) for v in scenario.frame.geodetic_to_local(lat, lon, alt))
            for lat, lon, alt in scenario.fleet.sites_geo]
    return [tuple(float(v) for v in scenario.launch_site_m), *more]


def _key(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def campaign_key(scenario: Scenario, file_params: dict | None, check: bool) -> str:
    """What a resumed campaign must share with the one that left its staging folder: the scenario (the fleet's size
    and first system id aside: they do not change a sortie's plan), the vehicle's parameters, the check, and the
    contents of a ``[weather] grib2`` forecast (a newer forecast under the same name plans every sortie again)."""
    neutral = scenario.replace(**{"fleet.vehicles": "auto", "fleet.system_id_first": 1,
                                  "fleet.vehicle_types": [{**t, "count": "auto"} for t in scenario.fleet.vehicle_types]})
    grib = Path(scenario.weather.grib2) if scenario.weather.grib2 else None
    digest = hashlib.sha256(grib.read_bytes()).hexdigest() if grib is not None and grib.is_file() else ""
    return _key({"scenario": scenario_to_dict(neutral, all_sections=True), "params": file_params or {},
                 "check": check, "grib2_sha256": digest})


def plan_sortie(base: dict, file_params: dict, window: tuple[int, int, int], out_dir: str, check: bool) -> dict:
    """Plan, export, budget and check one sortie into ``out_dir`` (a worker process); its record."""
    import warnings

    warnings.simplefilter("ignore")
    os.environ.setdefault("UAVPLAN_WORKERS", "1")
    t0 = time.perf_counter()
    w = SortieWindow(*window)
    scenario = sortie_scenario(scenario_from_dict(base), w)
    out = Path(out_dir)
    record: dict[str, Any] = {"window": list(window), "status": "ok", "message": ""}
    try:
        if scenario.weather.grib2:                 # the forecast where and when this sortie serves
            scenario = with_grib2_weather(scenario)
    except ScenarioError as exc:
        record.update(status="infeasible", message=str(exc), wall_s=round(time.perf_counter() - t0, 2))
        return record
    params = params_for(scenario, file_params=file_params or None)
    if out.exists():
        shutil.rmtree(out)
    stage = out.with_name(f".{out.name}.stage")
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        run = run_pipeline(scenario, params=params, export_options={"speed_policy": "clamp"}, check=check,
                           stage=stage, keep_going=True)
    except BatteryRefusal as exc:
        record.update(status="battery", message=str(exc), endurance=_budget_dict(exc.run),
                      relay=relay_geometry(scenario, exc.run.outcome.doc) if exc.run is not None else None)
    except (InfeasibleError, ScenarioError) as exc:
        record.update(status="infeasible", message=str(exc))
    else:
        record.update(_sortie_facts(run), relay=relay_geometry(scenario, run.outcome.doc))
        stage.rename(out)
    shutil.rmtree(stage, ignore_errors=True)
    record["wall_s"] = round(time.perf_counter() - t0, 2)
    return record


def plan_sortie_files(base: dict, file_params: dict, window: tuple[int, int, int], check: bool) -> tuple[dict, dict]:
    """:func:`plan_sortie` on a machine of a Dask cluster: planned in a scratch folder there, the record and the
    sortie's files (name -> bytes) sent back."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="uavplan-sortie-") as tmp:
        out = Path(tmp) / "sortie"
        record = plan_sortie(base, file_params, window, str(out), check)
        files = {p.name: p.read_bytes() for p in out.iterdir()} if out.is_dir() else {}
    return record, files


def _budget_dict(run) -> dict | None:
    return run.endurance.as_dict() if run is not None and run.endurance is not None else None


def _sortie_facts(run) -> dict[str, Any]:
    doc = run.outcome.doc
    facts: dict[str, Any] = {"min_rate_bps_hz": doc["min_rate_bps_hz"], "min_snr_db": doc["min_snr_db"],
                             "endurance": _budget_dict(run),
                             "launch_lead_s": run.export.launch_lead_s if run.export is not None else None}
    if run.failure is not None:
        facts.update(status="error", message=run.failure)
    if run.check is not None:
        chk = run.check.doc
        facts.update(verdict=chk["verdict"], min_rate_flown_bps_hz=chk["min_rate_flown_bps_hz"],
                     guarantee_min_rate_bps_hz=chk["guarantee"]["min_rate_bps_hz"],
                     max_interference_dbm=chk["guarantee"]["max_interference_dbm"],
                     reasons=chk.get("reasons", []), check_endurance=chk.get("endurance"))
    return facts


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


def probe_window(scenario: Scenario, kind: int = 0) -> SortieWindow:
    """The probe plan of vehicle type ``kind``: the window's first 10 minutes (or less), from the site nearest the
    ship."""
    n, dt = scenario.time.slots, scenario.time.slot_s
    d = launch_distances_m(scenario)
    site = min(range(len(d)), key=lambda k: d[k][0])
    return SortieWindow(0, min(n, max(2, math.ceil(PROBE_SERVICE_S / dt))) - 1, 0, site, kind)


def sortie_sizer(scenario: Scenario, probe: dict | None, cruise_m_s: float,
                 kind: int = 0) -> tuple[SortieSizer | int, str]:
    """How long each sortie is: ``[fleet] sortie_service_s`` (a slot count), or a :class:`SortieSizer` from the probe
    plan's battery budget (``probe``: its record) — the usable charge less the flight there and back (from the
    distance to the ship where each sortie starts and ends) over the service's current, x SIZING_SPARE."""
    dt, n = scenario.time.slot_s, scenario.time.slots
    fleet = scenario.fleet
    if fleet.sortie_service_s != "auto":
        return max(2, min(n, int(fleet.sortie_service_s // dt))), f"[fleet] sortie_service_s = {fleet.sortie_service_s:g} s"
    budget = (probe or {}).get("endurance")
    if not budget:
        raise InfeasibleError(f"infeasible: the first sortie cannot be planned: {(probe or {}).get('message', '')}")
    w = probe_window(scenario, kind)
    sizer = SortieSizer.from_budget(budget, launch_distances_m(scenario, relay_fit([probe]))[w.site], w.first,
                                    w.last, dt, spare=SIZING_SPARE, cruise_m_s=cruise_m_s, out_back_m=_out_back(probe))
    if sizer.slots(0) <= handover_slots(fleet.handover_s, dt):
        raise InfeasibleError(
            f"infeasible: battery: a sortie cannot stay on station past its handover "
            f"({handover_slots(fleet.handover_s, dt) * dt:g} s): the flight there and back takes "
            f"{sizer.there_and_back_mah(0, 0):.0f} mAh of {sizer.usable_mah:.0f} usable, and the service "
            f"{sizer.service_mah_s * 60:.0f} mAh a minute")
    return sizer, f"the battery (the probe plan): {sizer.describe()}"


# -- planning the sorties ------------------------------------------------------------------------------------------
def _window_name(w: SortieWindow) -> str:
    return (f"w{w.first:05d}-{w.last:05d}-{w.serve_from:05d}" + (f"-site{w.site + 1}" if w.site else "")
            + (f"-type{w.kind + 1}" if w.kind else ""))


class _Work:
    """The campaign's staging directory: each sortie's record (``campaign_state.json``) and folder, by window."""

    def __init__(self, stage: Path, base: dict, file_params: dict, check: bool, workers: int | None,
                 progress: Callable[[int], None] | None, client=None) -> None:
        self.stage, self.base, self.file_params, self.check = stage, base, file_params, check
        self.client = client            # a Dask client: the sorties planned on its cluster
        self._pool: ProcessPoolExecutor | None = None
        self.workers = (workers or os.cpu_count() or 1) if client is None else \
            max(1, sum(client.nthreads().values()))
        self.progress = progress
        path = stage / STATE
        self.records: dict[str, dict] = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}

    def record(self, w: SortieWindow) -> dict | None:
        rec = self.records.get(_window_name(w))
        if rec is not None and rec["status"] == "ok" and not (self.stage / _window_name(w)).is_dir():
            return None          # its folder is gone: plan it again
        return rec

    def _store(self, w: SortieWindow, rec: dict) -> None:
        self.records[_window_name(w)] = rec
        tmp = self.stage / (STATE + ".tmp")
        tmp.write_text(json.dumps(self.records, indent=1), encoding="utf-8")
        os.replace(tmp, self.stage / STATE)
        if self.progress is not None:
            self.progress(1)

    def plan(self, windows: list[SortieWindow], *, check: bool | None = None) -> None:
        """Plan every window not planned yet (in a process pool when there are several)."""
        check = self.check if check is None else check
        todo = [w for w in windows if self.record(w) is None
                or (check and self.record(w)["status"] == "ok" and "verdict" not in self.record(w))]  # the probe
        if self.client is not None and todo:
            self._plan_on_cluster(todo, check)
            return
        args = [(self.base, self.file_params, dataclasses.astuple(w), str(self.stage / _window_name(w)), check)
                for w in todo]
        if len(todo) <= 1 or self.workers <= 1:
            for w, a in zip(todo, args):
                self._store(w, plan_sortie(*a))
            return
        if self._pool is None:               # one pool for the whole campaign: its workers import once
            self._pool = ProcessPoolExecutor(max_workers=self.workers)
        futures = {self._pool.submit(plan_sortie, *a): w for w, a in zip(todo, args)}
        for fut in as_completed(futures):
            self._store(futures[fut], fut.result())

    def _remote_base(self, w: SortieWindow) -> dict:
        """The scenario a cluster's worker plans sortie ``w`` of: with a ``[weather] grib2`` forecast, the forecast
        sampled here for that sortie (the file is on this machine, not the worker's)."""
        if not (self.base.get("weather") or {}).get("grib2"):
            return self.base
        try:
            sampled = with_grib2_weather(sortie_scenario(scenario_from_dict(self.base), w))
        except ScenarioError:
            return self.base          # the worker meets the same error and records it
        return {**self.base, "weather": scenario_to_dict(sampled, all_sections=True)["weather"]}

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _plan_on_cluster(self, todo: list[SortieWindow], check: bool) -> None:
        from dask.distributed import as_completed as dask_completed

        futures = {self.client.submit(plan_sortie_files, self._remote_base(w), self.file_params,
                                      dataclasses.astuple(w), check, pure=False): w for w in todo}
        for fut in dask_completed(futures):
            w = futures[fut]
            record, files = fut.result()
            folder = self.stage / _window_name(w)
            shutil.rmtree(folder, ignore_errors=True)
            if files:
                tmp = folder.with_name(folder.name + ".part")
                shutil.rmtree(tmp, ignore_errors=True)
                tmp.mkdir()
                for name, data in files.items():
                    (tmp / name).write_bytes(data)
                tmp.rename(folder)
            self._store(w, record)


def battery_budget_failed(rec: dict) -> dict | None:
    """The budget of a sortie the battery cannot fly — refused by the plan, or home below its reserve in its check
    (the flight checked is the one judged) — else None."""
    if rec["status"] == "battery":
        return rec.get("endurance")
    checked = rec.get("check_endurance")
    if rec["status"] == "ok" and checked and checked["margin_mah"] < 0:
        return checked
    return None


class _Cutter:
    """Cuts the window into sorties wave by wave: for each, the vehicle type and launch site that stay longest on
    station (of the types with a vehicle predicted ready for it), sized by that type's :class:`SortieSizer`; refits
    the sizers and where the UAV relays from to the sorties planned; shortens a sortie the battery cannot fly."""

    def __init__(self, scenario: Scenario, sizers: list, cruise_m_s: list[float], probes: list[dict | None],
                 overlap: int, even: bool) -> None:
        self.scenario, self.sizers, self.cruise_m_s, self.probes = scenario, list(sizers), cruise_m_s, probes
        self.overlap, self.even = overlap, even
        self.n, self.dt = scenario.time.slots, scenario.time.slot_s
        self.limits = [None if k["count"] == "auto" else int(k["count"]) for k in vehicle_kinds(scenario)]
        self.distances = launch_distances_m(scenario, relay_fit([p for p in probes if p]))
        self.shrinks: dict[int, int] = {}              # shortenings of the sortie from each first slot
        self.banned: set[tuple[int, int]] = set()   # (first slot, type): predicted ready, found not when planned
        self.refused: list[tuple[SortieWindow, dict, dict]] = []   # sorties the battery could not fly, their budgets

    def wave(self, done: list[SortieWindow], records: list[dict], pending: SortieWindow | None,
             size: int) -> list[SortieWindow]:
        """Up to ``size`` sorties after ``done`` (``pending`` first: a shortened one planned again)."""
        forecast = self._flown(done, records)
        wave = [pending] if pending is not None else []
        if pending is not None:
            forecast.take(pending.kind, pending.site, *self._predicted(pending.kind, pending.site, pending.first,
                                                                        pending.last))
        prev = pending if pending is not None else (done[-1] if done else None)
        while len(wave) < size and (prev is None or prev.last < self.n - 1):
            first = 0 if prev is None else relief_first(prev, self.overlap, even_first=self.even)
            serve_from = 0 if prev is None else prev.last + 1
            options, longest = [], 0
            for kind, sizer in enumerate(self.sizers):
                slots, site = _longest_from(sizer, self.distances, first)
                longest = max(longest, slots)
                if first + slots - 1 < serve_from or slots < 2:
                    continue                          # cannot serve past its handover from there
                launch, home = self._predicted(kind, site, first, min(first + slots, self.n) - 1)
                ready = forecast.available(kind, site, launch - READY_MARGIN_S) and (first, kind) not in self.banned
                options.append((ready, slots, -kind, site, launch, home))
            if not options:
                raise InfeasibleError(self._no_relief(first, serve_from, longest))
            ready, slots, kind, site, launch, home = max(options)
            prev = replace(next_window(prev, slots, self.n, self.overlap, even_first=self.even), site=site, kind=-kind)
            forecast.take(-kind, site, launch, home)
            wave.append(prev)
        return wave

    def _flown(self, done: list[SortieWindow], records: list[dict]) -> FleetForecast:
        """The fleet after the sorties planned so far, on their planned launches and landings."""
        forecast = FleetForecast(self.limits, self.scenario.fleet.turnaround_s)
        for t, w in zip(_times(self.scenario, done, records), done):
            forecast.take(w.kind, w.site, t.launch_s, t.home_s)
        return forecast

    def _no_relief(self, first: int, serve_from: int, longest: int) -> str:
        if longest >= 2:                   # the handover eats the whole sortie
            return (f"infeasible: battery: a sortie of {longest} slots cannot serve past a handover of "
                    f"{serve_from - first} (a sortie from {first * self.dt:g} s of the window stays "
                    f"{longest * self.dt:g} s on station): no relief can take over; shorten [fleet] handover_s")
        return (f"infeasible: battery: from {first * self.dt:g} s of the window no vehicle can stay on station: the "
                "ship is beyond what the battery allows from every launch site; add a site nearer the ship ([fleet] "
                "sites_geo) or a bigger battery")

    def _predicted(self, kind: int, site: int, first: int, last: int) -> tuple[float, float]:
        """Launch and landing [s] of a sortie of ``kind`` from ``site``: the type's probe's launch lead and flight
        home, longer or shorter by the distance out and back at its cruise airspeed."""
        probe, v = self.probes[kind], max(self.cruise_m_s[kind], 1.0)
        out, back = self.distances[site][first], self.distances[site][last]
        lead, tail, out0, back0 = 60.0 + out / v, 120.0 + back / v, out, back
        if probe and probe.get("endurance") and probe.get("launch_lead_s") is not None and _out_back(probe):
            out0, back0 = _out_back(probe)
            span = probe["endurance"]["phases_s"]["service"]
            lead = float(probe["launch_lead_s"])
            tail = probe["endurance"]["duration_s"] - lead - (span[1] - span[0])
        return first * self.dt - (lead + (out - out0) / v), (last + 1) * self.dt + tail + (back - back0) / v

    def settle(self, wave: list[SortieWindow], work: _Work, done: list[SortieWindow],
               say: Callable[[str], None]) -> SortieWindow | None:
        """The wave's sorties into ``done`` up to the first the battery cannot fly: that one shortened (returned,
        to be planned first in the next wave; the rest of the wave is cut again after it).  A sortie whose vehicle
        type, as planned, has no vehicle ready for its launch stops the wave too: it is cut again for another."""
        forecast = self._flown(done, [work.record(w) for w in done])
        for w in wave:
            rec = work.record(w)
            budget = battery_budget_failed(rec)
            if budget is None and rec["status"] == "ok" and len(self.sizers) > 1:
                t = _times(self.scenario, [w], [rec])[0]
                if not forecast.available(w.kind, w.site, t.launch_s) and (w.first, w.kind) not in self.banned:
                    self.banned.add((w.first, w.kind))      # (chosen again when no type is ready: the gap is told)
                    return None
                forecast.take(w.kind, w.site, t.launch_s, t.home_s)
            if rec["status"] != "ok" and budget is None:
                raise InfeasibleError(f"infeasible: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}): "
                                      f"{rec['message'].removeprefix('infeasible: ')}")
            if budget is None:
                done.append(w)
                continue
            self.refused.append((w, rec, budget))      # what it cost is a point of the sizer's fit too
            fitted = _fitted_slots(w, budget, self.dt)
            shorter = shrunk_window(w, fitted)
            self.shrinks[w.first] = self.shrinks.get(w.first, 0) + 1
            why = (rec["message"] or "home below its reserve in its check").removeprefix("infeasible: ")
            if shorter is None:
                raise InfeasibleError(f"infeasible: battery: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}) "
                                      f"does not fit even shortened past its handover: {why}")
            if self.shrinks[w.first] > MAX_SHRINKS:
                raise InfeasibleError(f"infeasible: battery: sortie {len(done) + 1} (slots {w.first + 1}-{w.last + 1}) "
                                      f"still does not fit after {MAX_SHRINKS} shortenings: {why}")
            say(f"sortie {len(done) + 1} (from {w.first * self.dt:g} s) does not fit the battery for "
                f"{w.slots * self.dt:g} s on station: {fitted * self.dt:g} s")
            return shorter
        return None

    def refit(self, done: list[SortieWindow], records: list[dict]) -> None:
        """The sizers and the relay line fitted to what the sorties planned so far cost."""
        self.distances = launch_distances_m(self.scenario, relay_fit(records))
        flights = [(w, rec, _flown_budget(rec)) for w, rec in zip(done, records)] + self.refused
        for kind, sizer in enumerate(self.sizers):
            if isinstance(sizer, SortieSizer):
                self.sizers[kind] = sizer.refitted([(budget, sum(_out_back(rec) or (
                    self.distances[w.site][w.first], self.distances[w.site][w.last])))
                    for w, rec, budget in flights if w.kind == kind])


def _fitted_slots(w: SortieWindow, budget: dict, slot_s: float) -> int:
    """The slots a sortie the battery could not fly keeps: its charge over the usable (``-margin_mah``) and
    SIZING_SPARE of its service taken off at the service's own current, a slot at least."""
    span = budget["phases_s"]["service"]
    rate_mah_s = budget["phases_mah"]["service"] / max(span[1] - span[0], 1e-6)
    deficit_mah = max(0.0, -budget["margin_mah"]) + (1.0 - SIZING_SPARE) * budget["phases_mah"]["service"]
    return w.slots - max(1, math.ceil(deficit_mah / max(rate_mah_s * slot_s, 1e-9) - 1e-9))


def _plan_sorties(work: _Work, cutter: _Cutter, say: Callable[[str], None]) -> list[SortieWindow]:
    """Cut and plan the window in waves (WAVE_PER_WORKER sorties a worker, in order), refitting after each."""
    done: list[SortieWindow] = []
    pending: SortieWindow | None = None
    while not done or done[-1].last < cutter.n - 1:
        wave = cutter.wave(done, [work.record(w) for w in done], pending, WAVE_PER_WORKER * work.workers)
        work.plan(wave)
        pending = cutter.settle(wave, work, done, say)
        cutter.refit(done, [work.record(w) for w in done])
    return done


def _out_back(rec: dict) -> tuple[float, float] | None:
    relay = rec.get("relay") if rec else None
    return (relay["out_m"], relay["back_m"]) if relay else None


def _longest_from(sizer: SortieSizer | int, distances: list[list[float]], first: int) -> tuple[int, int]:
    """(slots, site) of the longest sortie from slot ``first``: the site whose distances to the ship allow most; of
    those (a fixed ``sortie_service_s``, or the window's end capping them) the nearest out and back."""
    n = len(distances[0])
    lengths = [sizer.at(d).slots(first) if isinstance(sizer, SortieSizer) else sizer for d in distances]

    def out_and_back(k: int) -> float:
        return distances[k][first] + distances[k][min(first + max(lengths[k], 1), n) - 1]

    site = max(range(len(distances)), key=lambda k: (min(lengths[k], n - first), -out_and_back(k), -k))
    return lengths[site], site


def _flown_budget(rec: dict) -> dict:
    """The budget of the flight judged: the check's, else the plan's."""
    return rec.get("check_endurance") or rec["endurance"]


def _times(scenario: Scenario, windows: list[SortieWindow], records: list[dict]) -> list[SortieTimes]:
    dt = scenario.time.slot_s
    out = []
    for w, rec in zip(windows, records):
        on = w.first * dt
        launch = on - float(rec["launch_lead_s"] or 0.0)
        out.append(SortieTimes(launch_s=launch, on_station_s=on, serve_from_s=w.serve_from * dt,
                               off_station_s=(w.last + 1) * dt,
                               home_s=launch + float(rec["endurance"]["duration_s"])))
    return out


def _refuse_unsplittable(scenario: Scenario) -> None:
    if scenario.satellite_users.pattern == "random":
        raise ScenarioError('[satellite_users] pattern = "random": a campaign plans each sortie for its own slots, and '
                            "the random scene is drawn for a whole window; use \"constant\", \"alternating\" or AIS "
                            "tracks (pattern \"ais\")")
    if scenario.flight.model != "autopilot":
        raise ScenarioError('[flight] model = "paper": a campaign flies its sorties; use model = "autopilot"')


# -- the campaign ------------------------------------------------------------------------------------------------
def run_campaign(scenario: Scenario, out: Path, *, file_params: dict | None = None, workers: int | None = None,
                 check: bool = True, force: bool = False, progress: Callable[[int], None] | None = None,
                 say: Callable[[str], None] = print, scheduler=None) -> dict[str, Any]:
    """Plan the campaign of ``scenario`` into ``out``; its campaign.json document.  ``scheduler``: a Dask
    distributed address (or client) to plan the sorties on, instead of ``workers`` local processes.  Raises
    :class:`CampaignGap` (too few vehicles) or :class:`InfeasibleError` (a sortie cannot be flown)."""
    t0 = time.perf_counter()
    _refuse_unsplittable(scenario)
    if scenario.fleet.vehicle_types and file_params:
        raise InputError("--params with [fleet] vehicle_types: each type's parameters are its own (vehicle_types "
                         "params_file / params); drop --params")
    out = Path(out)
    _check_out(out, force)
    stage = out.resolve().parent / f".{out.name}.campaign-{campaign_key(scenario, file_params, check)}"
    client = dask_client(scheduler) if scheduler is not None else None
    stage.mkdir(exist_ok=True)
    work = _Work(stage, scenario_to_dict(scenario, all_sections=True), file_params or {}, check, workers, progress,
                 client=client)
    try:
        doc = _campaign(scenario, out, work, file_params, say, force)
    finally:
        work.close()
        if client is not None and client is not scheduler:
            client.close()
        if stage.is_dir() and not (stage / STATE).is_file():      # nothing planned yet: nothing to resume
            shutil.rmtree(stage, ignore_errors=True)
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    (out / "campaign.json").write_text(dump_json(doc, indent=1) + "\n", encoding="utf-8")
    return doc


def length_s(sizer: SortieSizer | int, slot_s: float) -> float:
    """The first sortie's time on station [s]."""
    return (sizer.slots(0) if isinstance(sizer, SortieSizer) else sizer) * slot_s


def _campaign(scenario: Scenario, out: Path, work: _Work, file_params, say, force: bool) -> dict[str, Any]:
    stage = work.stage
    dt, n = scenario.time.slot_s, scenario.time.slots
    overlap = handover_slots(scenario.fleet.handover_s, dt)
    even = scenario.satellite_users.pattern == "alternating"
    kinds = vehicle_kinds(scenario)
    probes_w = [probe_window(scenario, k) for k in range(len(kinds))]
    if scenario.fleet.sortie_service_s == "auto":
        work.plan(probes_w, check=False)
    probes = [work.record(w) if scenario.fleet.sortie_service_s == "auto" else None for w in probes_w]
    cruise = [params_for(sortie_scenario(scenario, w), file_params=file_params or None).AIRSPEED_CRUISE
              for w in probes_w]
    sized = [sortie_sizer(scenario, probes[k], cruise[k], k) for k in range(len(kinds))]
    for k, (sizer, sizing) in enumerate(sized):
        say(f"campaign: {n} slots of {dt:g} s; {_kind_label(kinds[k])}sorties of up to {length_s(sizer, dt):g} s on "
            f"station ({sizing}); handover {overlap * dt:g} s")
    cutter = _Cutter(scenario, [z for z, _ in sized], cruise, probes, overlap, even)
    windows = _plan_sorties(work, cutter, say)
    records = [work.record(w) for w in windows]
    times = _times(scenario, windows, records)
    assignment, per_group = assign_by_group([(w.site, w.kind) for w in windows], times, scenario.fleet.turnaround_s,
                                            cutter.limits)
    fewest = sum(per_group.values())
    given = None if any(v is None for v in cutter.limits) else sum(cutter.limits)
    if assignment.gap_sortie is not None:
        raise CampaignGap(_gap_message(scenario, times, assignment, given, fewest, stage))
    doc = campaign_document(scenario, windows, records, times, assignment, fewest, overlap, sized[0][1])
    doc["fleet"]["sites"] = _sites_doc(scenario, [sum(v for (site, _), v in per_group.items() if site == k)
                                                  for k in range(len(launch_sites_m(scenario)))])
    if scenario.fleet.vehicle_types:
        doc["fleet"]["vehicle_types"] = [
            {"name": t["name"], "count": t["count"], "capacity_mah": t["capacity_mah"], "sizing": sized[k][1],
             "vehicles_used": sum(v for (_, kind), v in per_group.items() if kind == k),
             "sorties": sum(1 for w in windows if w.kind == k)} for k, t in enumerate(kinds)]
    _write(out, stage, scenario, windows, doc, force)
    return doc


def _kind_label(kind: dict) -> str:
    return f"{kind['name']}: " if kind["name"] else ""


def _sites_doc(scenario: Scenario, per_site: list[int]) -> list[dict[str, Any]]:
    """campaign.json's launch sites: where each is and how many vehicles are based there."""
    frame = scenario.frame
    out = []
    for k, (x, y, z) in enumerate(launch_sites_m(scenario)):
        lat, lon, alt = frame.local_to_geodetic(x, y, z)
        out.append({"site": k + 1, "position_m": [round(x, 3), round(y, 3), round(z, 3)],
                    "lat_deg": round(float(lat), 7), "lon_deg": round(float(lon), 7),
                    "alt_amsl_m": round(float(alt), 2), "vehicles": per_site[k] if k < len(per_site) else 0})
    return out


def _check_out(out: Path, force: bool) -> None:
    check_output_dir(out, force=force)
    if not out.resolve().parent.is_dir():
        raise InputError(f"--out {out}: parent directory {out.resolve().parent} does not exist")


def _utc(scenario: Scenario, t_s: float) -> str | None:
    return None if scenario.start_unix_s is None else datetime_text(scenario.start_unix_s + t_s, millis=True)


def _gap_message(scenario: Scenario, times: list[SortieTimes], a, given: int | None, fewest: int, stage: Path) -> str:
    k = a.gap_sortie
    where = (f"unserved from {a.gap_s[0]:.0f} s to {a.gap_s[1]:.0f} s of the window"
             + (f" ({_utc(scenario, a.gap_s[0])} for {a.gap_s[1] - a.gap_s[0]:.0f} s)" if scenario.start_unix_s else "")
             if a.gap_s else "its relief ready only after the handover")
    ready = ("none is left for its launch site" if math.isinf(a.gap_late_s)
             else f"the first is ready {a.gap_late_s:.0f} s later")
    fleet = "the fleet's vehicles" if given is None else f"{given} vehicle{'s' if given != 1 else ''}"
    if scenario.fleet.vehicle_types:
        need = "more vehicles of its type (a larger count in [fleet] vehicle_types, or count = \"auto\")"
    else:
        need = f"{fewest} vehicles ([fleet] vehicles = {fewest}, or \"auto\")"
    return (f"infeasible: a gap in the coverage: with {fleet} sortie {k + 1} has "
            f"no vehicle ready at its launch ({times[k].launch_s:.0f} s; {ready}): the ship is {where}; the window "
            f"needs {need}; the sorties' plans are kept in {stage} for the rerun")


def _sortie_row(scenario: Scenario, k: int, w: SortieWindow, rec: dict, t: SortieTimes, vehicle: int) -> dict:
    end = rec["endurance"] or {}
    row: dict[str, Any] = {"sortie": k + 1, "vehicle": vehicle + 1, "system_id": scenario.fleet.system_id_first + vehicle,
                           "dir": f"sortie_{k + 1:02d}", "first_slot": w.first, "last_slot": w.last,
                           "serve_from_slot": w.serve_from, "site": w.site + 1}
    if scenario.fleet.vehicle_types:
        row["vehicle_type"] = scenario.fleet.vehicle_types[w.kind]["name"]
    for name in ("launch", "on_station", "serve_from", "off_station", "home"):
        value = getattr(t, f"{name}_s")
        row[f"{name}_s"] = round(value, 2)
        row[f"{name}_utc"] = _utc(scenario, value)
    row.update(min_rate_bps_hz=rec.get("min_rate_bps_hz"), min_rate_flown_bps_hz=rec.get("min_rate_flown_bps_hz"),
               max_interference_dbm=rec.get("max_interference_dbm"), verdict=rec.get("verdict", "NOT CHECKED"),
               consumed_mah=end.get("consumed_mah"), margin_mah=end.get("margin_mah"),
               remaining_at_home_mah=end.get("remaining_at_home_mah"), reserve_mah=end.get("reserve_mah"),
               reasons=rec.get("reasons", []))
    return row


def campaign_document(scenario: Scenario, windows, records, times, assignment, fewest: int, overlap: int,
                      sizing: str) -> dict[str, Any]:
    """campaign.json: the schedule, each sortie's numbers, the handovers and the verdict."""
    dt = scenario.time.slot_s
    sorties = [_sortie_row(scenario, k, w, rec, t, v)
               for k, (w, rec, t, v) in enumerate(zip(windows, records, times, assignment.vehicles))]
    handovers = [{"at_s": s["serve_from_s"], "at_utc": s["serve_from_utc"], "from_sortie": s["sortie"] - 1,
                  "to_sortie": s["sortie"], "relief_on_station_s": round(s["serve_from_s"] - s["on_station_s"], 2)}
                 for s in sorties[1:]]
    reasons = [f"sortie {s['sortie']}: {s['verdict']}" + (f" ({'; '.join(s['reasons'])})" if s["reasons"] else "")
               for s in sorties if s["verdict"] not in ("PASS", "NOT CHECKED")]
    reasons += [f"sortie {s['sortie']}: home {-s['margin_mah']:.0f} mAh into its reserve" for s in sorties
                if s["margin_mah"] is not None and s["margin_mah"] < 0]
    flown = [s["min_rate_flown_bps_hz"] for s in sorties if s["min_rate_flown_bps_hz"] is not None]
    used = assignment.vehicles_used
    return {
        "schema": "uavplan.campaign/1",
        "window": {"slots": scenario.time.slots, "slot_s": dt, "duration_s": scenario.duration_s,
                   "start_utc": scenario.time.start_utc or None, "end_utc": _utc(scenario, scenario.duration_s)},
        "fleet": {"vehicles": scenario.fleet.vehicles, "turnaround_s": scenario.fleet.turnaround_s,
                  "handover_s": overlap * dt, "sortie_service_s": max(w.slots for w in windows) * dt,
                  "sizing": sizing, "system_id_first": scenario.fleet.system_id_first},
        "vehicles_used": used, "vehicles_min": fewest,
        "one_more_vehicle": (f"nothing: the {len(sorties)} sorties are as long as "
                             f"{'the battery allows' if scenario.fleet.sortie_service_s == 'auto' else 'sortie_service_s'} and "
                             f"{fewest} vehicle{'s' if fewest != 1 else ''} fly them; another would stand by"),
        "sorties": sorties, "handovers": handovers,
        "min_rate_bps_hz": min(s["min_rate_bps_hz"] for s in sorties),
        "min_rate_flown_bps_hz": min(flown) if len(flown) == len(sorties) else None,
        "max_interference_dbm": max((s["max_interference_dbm"] for s in sorties
                                     if s["max_interference_dbm"] is not None), default=None),
        "coverage_gaps_s": [], "transmitting_at_once_max": 1,
        "verdict": "PASS" if not reasons and flown and len(flown) == len(sorties) else
        ("FAIL" if reasons else "NOT CHECKED"),
        "reasons": reasons,
    }


def _write(out: Path, stage: Path, scenario: Scenario, windows: list[SortieWindow], doc: dict, force: bool) -> None:
    """The sorties' folders, campaign.json/.csv/.png into ``out`` (earlier campaign files replaced with ``force``)."""
    from uavplan.app.campaign_outputs import campaign_csv, plot_campaign

    out.mkdir(exist_ok=True)
    if force:
        for old in [*out.glob("sortie_*"), *[out / f for f in ("campaign.json", "campaign.csv", "campaign.png")]]:
            shutil.rmtree(old) if old.is_dir() else old.unlink(missing_ok=True)
    for k, w in enumerate(windows):
        shutil.copytree(stage / _window_name(w), out / f"sortie_{k + 1:02d}")
    (out / "campaign.csv").write_text(campaign_csv(doc), encoding="utf-8")
    plot_campaign(doc, [json.loads((out / f"sortie_{k + 1:02d}" / "result.json").read_text(encoding="utf-8"))
                        for k in range(len(windows))], out / "campaign.png")
    shutil.rmtree(stage, ignore_errors=True)
