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
import glob
import hashlib
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

from uavplan.app.campaign_cuts import kept_schedule
from uavplan.app.campaign_outputs import campaign_document, gap_message, sites_doc, write_campaign
from uavplan.app.campaign_sortie import plan_sortie, plan_sortie_files, sortie_sizing
from uavplan.app.drawing import draw_put_off
from uavplan.errors import InfeasibleError, InputError, ScenarioError
from uavplan.fleet.cutter import WaveCutter, plan_in_waves
from uavplan.fleet.schedule import SortieWindow, assign_by_group, handover_slots
from uavplan.fleet.sortie import launch_sites_m, probe_window, sortie_scenario, sortie_times, vehicle_types_of
from uavplan.fleet.trade import (
    FOR_RATE,
    Level,
    Schedule,
    campaign_lower_bound,
    choose,
    fewest_any_service,
    length_s,
    level_text,
    levels_for,
    midpoint_of,
    trade_table,
    trade_text,
)
from uavplan.model.scenario import Scenario, scenario_from_dict, scenario_to_dict
from uavplan.model.scenario.io import with_grib2_weather
from uavplan.output import check_output_dir, dump_json
from uavplan.parallel import TaskPool, dask_client

__all__ = ["run_campaign", "plan_sortie", "campaign_key", "CampaignGap"]

STATE = "campaign_state.json"


class CampaignGap(InfeasibleError):
    """Too few vehicles: the ship would go unserved (exit 3; the message says where the gap is)."""


def _key(data: Any) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]


def campaign_key(scenario: Scenario, file_params: dict | None, check: bool) -> str:
    """What a resumed campaign must share with the one that left its staging folder: the scenario (the fleet's size
    and first system id aside: they do not change a sortie's plan), the vehicle's parameters, the check, and the
    contents of a ``[weather] grib2`` forecast (a newer forecast under the same name plans every sortie again)."""
    neutral = scenario.replace(**{"fleet.vehicles": "auto", "fleet.system_id_first": 1, "fleet.min_rate_bps_hz": 0.0,
                                  "fleet.vehicle_types": [{**t, "count": "auto"}
                                                          for t in scenario.fleet.vehicle_types]})
    grib = Path(scenario.weather.grib2) if scenario.weather.grib2 else None
    digest = hashlib.sha256(grib.read_bytes()).hexdigest() if grib is not None and grib.is_file() else ""
    return _key({"scenario": scenario_to_dict(neutral, all_sections=True), "params": file_params or {},
                 "check": check, "grib2_sha256": digest})


# -- planning the sorties ------------------------------------------------------------------------------------------
def _window_name(w: SortieWindow, level: Level = FOR_RATE) -> str:
    return (f"w{w.first:05d}-{w.last:05d}-{w.serve_from:05d}" + (f"-site{w.site + 1}" if w.site else "")
            + (f"-type{w.vehicle_type + 1}" if w.vehicle_type else "")
            + (f"-cap{level[0]:.2f}" if level[0] is not None else "")
            + (f"-reach{level[1]:.0f}" if level[1] is not None else ""))


class _Work:
    """The campaign's staging directory: each sortie's record (``campaign_state.json``) and folder, by window."""

    def __init__(self, stage: Path, base: dict, file_params: dict, check: bool, workers: int | None,
                 progress: Callable[[int], None] | None, client=None) -> None:
        self.stage, self.base, self.file_params, self.check = stage, base, file_params, check
        self.client = client            # a Dask client: the sorties planned on its cluster
        self.pool = TaskPool(workers, client)     # one pool for the whole campaign: its workers import once
        self.workers = self.pool.capacity
        self.progress = progress
        self.level: Level = FOR_RATE          # how the service is flown (for the rate, or for the fleet)
        path = stage / STATE
        self.records: dict[str, dict] = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}

    def name(self, w: SortieWindow) -> str:
        return _window_name(w, self.level)

    def record(self, w: SortieWindow) -> dict | None:
        rec = self.records.get(self.name(w))
        if rec is not None and rec["status"] == "ok" and not (self.stage / self.name(w)).is_dir():
            return None          # its folder is gone: plan it again
        return rec

    def planned(self, w: SortieWindow) -> dict:
        """The record of a window :meth:`plan` has planned."""
        rec = self.record(w)
        assert rec is not None
        return rec

    def _store(self, w: SortieWindow, rec: dict) -> None:
        self.records[self.name(w)] = rec
        tmp = self.stage / (STATE + ".tmp")
        tmp.write_text(json.dumps(self.records, indent=1), encoding="utf-8")
        os.replace(tmp, self.stage / STATE)
        if self.progress is not None:
            self.progress(1)

    def plan(self, windows: list[SortieWindow], *, check: bool | None = None) -> None:
        """Plan every window not planned yet (in a process pool when there are several)."""
        check = self.check if check is None else check
        todo = [w for w in windows if (rec := self.record(w)) is None
                or (check and rec["status"] == "ok" and "verdict" not in rec)]  # the probe
        if self.client is not None:       # planned on a cluster's machine: the record and the files come back
            remote = [(self._remote_base(w), self.file_params, dataclasses.astuple(w), check, self.level)
                      for w in todo]
            for k, (record, files) in self.pool.run(plan_sortie_files, remote):
                self._unpack(todo[k], files)
                self._store(todo[k], record)
            return
        calls = [(self.base, self.file_params, dataclasses.astuple(w), str(self.stage / self.name(w)), check,
                  self.level) for w in todo]
        for k, record in self.pool.run(plan_sortie, calls):
            self._store(todo[k], record)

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
        self.pool.close()

    def _unpack(self, w: SortieWindow, files: dict[str, bytes]) -> None:
        """A sortie's files from a cluster's machine into its staged folder (whole, or not at all)."""
        folder = self.stage / self.name(w)
        shutil.rmtree(folder, ignore_errors=True)
        if files:
            tmp = folder.with_name(folder.name + ".part")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            for name, data in files.items():
                (tmp / name).write_bytes(data)
            tmp.rename(folder)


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
                 say: Callable[[str], None] = print, scheduler=None,
                 cuts_from: dict | None = None, plots: str = "background") -> dict[str, Any]:
    """Plan the campaign of ``scenario`` into ``out``; its campaign.json document.  ``scheduler``: a Dask
    distributed address (or client) to plan the sorties on, instead of ``workers`` local processes.  ``cuts_from``:
    an earlier campaign.json whose cuts are kept (:mod:`uavplan.app.campaign_cuts`).  ``plots``: the sorties'
    figures drawn in the background after the campaign is written ("background"), before it returns ("wait") or
    not at all ("none").  Raises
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
        doc = _campaign(scenario, out, work, file_params, say, force, cuts_from)
    except KeyboardInterrupt:
        if (stage / STATE).is_file():
            print(f"uavplan campaign: the sorties planned so far are kept in {stage}; the same command resumes "
                  "them (and removes the folder once the campaign is written)", file=sys.stderr)
        raise
    finally:
        work.close()
        if client is not None and client is not scheduler:
            client.close()
        if stage.is_dir() and not (stage / STATE).is_file():      # nothing planned yet: nothing to resume
            shutil.rmtree(stage, ignore_errors=True)
    doc["wall_s"] = round(time.perf_counter() - t0, 1)
    (out / "campaign.json").write_text(dump_json(doc, indent=1) + "\n", encoding="utf-8")
    for stale in out.resolve().parent.glob(f".{glob.escape(out.name)}.campaign-*"):
        shutil.rmtree(stale, ignore_errors=True)    # earlier runs for this --out, with other inputs: superseded
    # the sorties' plan.png and check.png, put off while they were planned: only the sorties kept are drawn, after
    # everything else is written (the pool closed: the drawing's fork holds none of its workers)
    draw_put_off([out / s["dir"] for s in doc["sorties"]], plots)
    return doc


def _schedule(scenario: Scenario, work: _Work, file_params, say, level: Level) -> Schedule:
    """The window cut into sorties and planned (each sortie's service flown at ``level``), the vehicles assigned."""
    work.level = level
    dt, n = scenario.time.slot_s, scenario.time.slots
    overlap = handover_slots(scenario.fleet.handover_s, dt)
    even = scenario.satellite_users.pattern == "alternating"
    types = vehicle_types_of(scenario)
    probes, cruise, sized = sortie_sizing(scenario, work, file_params)
    served = "" if level == FOR_RATE else f"; the service {level_text(level)}"
    for k, (sizer, sizing) in enumerate(sized):
        say(f"campaign: {n} slots of {dt:g} s; {_type_label(types[k])}sorties of up to {length_s(sizer, dt):g} s on "
            f"station ({sizing}); handover {overlap * dt:g} s{served}")
    cutter = WaveCutter(scenario, [z for z, _ in sized], cruise, probes, overlap, even)
    windows = plan_in_waves(cutter, work.plan, work.planned, work.workers, say)
    records = [work.planned(w) for w in windows]
    times = sortie_times(scenario, windows, records)
    assignment, per_group = assign_by_group([(w.site, w.vehicle_type) for w in windows], times,
                                            scenario.fleet.turnaround_s, cutter.limits)
    bound = campaign_lower_bound(scenario, [z for z, _ in sized], times, overlap, records, level[1])
    return Schedule(level, windows, records, times, assignment, per_group, sized, cutter.limits, bound)


def _probe_doc(work: _Work, scenario: Scenario) -> dict | None:
    """The rate-optimal probe's result.json (where the service's speeds come from), None when none was planned."""
    path = work.stage / _window_name(probe_window(scenario, 0)) / "result.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _chosen(scenario: Scenario, work: _Work, file_params, say, overlap: int):
    """The campaign's schedule: the rate-optimal one, or the service flown for the fleet (uavplan.fleet.trade)."""
    return choose(lambda level: _schedule(scenario, work, file_params, say, level),
                  lambda first: levels_for(_probe_doc(work, scenario), first,
                                           user_length=scenario.fleet.sortie_service_s != "auto"),
                  float(scenario.fleet.min_rate_bps_hz), say, fewest_possible=lambda first: (
                      fewest_any_service(scenario, [z for z, _ in first.sized], overlap)
                      if not any(cap is not None and reach is None
                                 for cap, reach in levels_for(_probe_doc(work, scenario), first)) else 1),
                  between=lambda first: midpoint_of(_probe_doc(work, scenario), first))


def _campaign(scenario: Scenario, out: Path, work: _Work, file_params, say, force: bool,
              cuts_from: dict | None = None) -> dict[str, Any]:
    stage = work.stage
    dt = scenario.time.slot_s
    overlap = handover_slots(scenario.fleet.handover_s, dt)
    types = vehicle_types_of(scenario)
    if cuts_from is not None:                      # the rest of an earlier campaign, on its cuts
        chosen = kept_schedule(scenario, work, file_params, say, cuts_from)
        tried = [chosen]
    else:
        chosen, tried = _chosen(scenario, work, file_params, say, overlap)
    work.level = chosen.level
    windows, records, times, assignment, sized = (chosen.windows, chosen.records, chosen.times, chosen.assignment,
                                                  chosen.sized)
    per_group, limits = chosen.per_group, chosen.limits
    fewest = chosen.fewest
    given = None if any(v is None for v in limits) else sum(v for v in limits if v is not None)
    table = trade_table(chosen, tried)
    if assignment.gap_sortie is not None:
        raise CampaignGap(gap_message(scenario, times, assignment, given, fewest, stage)
                          + trade_text(table, chosen.bound))
    bound = chosen.bound
    doc = campaign_document(scenario, windows, records, times, assignment, fewest, overlap, sized[0][1], bound)
    for entry, rec in zip(doc["sorties"], records):
        entry["reused"] = bool(rec.get("cached"))          # planned before for the same inputs (sortie_cache)
    doc["sorties_reused"] = sum(1 for s in doc["sorties"] if s["reused"])
    floor = float(scenario.fleet.min_rate_bps_hz)
    doc["trade"] = {"min_rate_floor_bps_hz": floor or None, "service_speed_cap_m_s": chosen.level[0],
                    "reach_m": chosen.level[1], "service": level_text(chosen.level), "table": table}
    more = [r for r in table if r["vehicles"] > fewest and r["min_rate_bps_hz"] > chosen.min_rate_bps_hz + 1e-9]
    if more:
        r = min(more, key=lambda r: r["vehicles"])
        doc["one_more_vehicle"] = (f"rate: {r['vehicles']} vehicles guarantee {r['min_rate_bps_hz']:.3f} bit/s/Hz "
                                   f"against {chosen.min_rate_bps_hz:.3f} (the service "
                                   f"{level_text((r['service_speed_cap_m_s'], r['reach_m']))})")
    if floor > 0:
        low = [s for s in doc["sorties"] if s["min_rate_flown_bps_hz"] is not None
               and s["min_rate_flown_bps_hz"] < floor]
        doc["reasons"] += [f"sortie {s['sortie']}: flown {s['min_rate_flown_bps_hz']:.3f} bit/s/Hz, below the "
                           f"floor {floor:g}" for s in low]
        if low:
            doc["verdict"] = "FAIL"
    doc["fleet"]["sites"] = sites_doc(scenario, [sum(v for (site, _), v in per_group.items() if site == k)
                                                  for k in range(len(launch_sites_m(scenario)))])
    if scenario.fleet.vehicle_types:
        doc["fleet"]["vehicle_types"] = [
            {"name": t["name"], "count": t["count"], "capacity_mah": t["capacity_mah"], "sizing": sized[k][1],
             "vehicles_used": sum(v for (_, vehicle_type), v in per_group.items() if vehicle_type == k),
             "sorties": sum(1 for w in windows if w.vehicle_type == k)} for k, t in enumerate(types)]
    write_campaign(out, stage, [stage / work.name(w) for w in windows], doc, force)
    return doc


def _type_label(vehicle_type: dict) -> str:
    return f"{vehicle_type['name']}: " if vehicle_type["name"] else ""


def _check_out(out: Path, force: bool) -> None:
    check_output_dir(out, force=force)
    if not out.resolve().parent.is_dir():
        raise InputError(f"--out {out}: parent directory {out.resolve().parent} does not exist")
