"""One sortie of a campaign planned, exported, budgeted and checked (in a worker process, or on a cluster's machine):
:func:`plan_sortie` and its record; a sortie planned before for exactly the same inputs is reused
(:mod:`uavplan.app.sortie_cache`)."""

from __future__ import annotations

import shutil
import time
import warnings
from pathlib import Path
from typing import Any

from uavplan.app.drawing import Drawing, put_off
from uavplan.app.pipeline import BatteryRefusal, run_pipeline
from uavplan.app.sortie_cache import cached_sortie, keep_sortie, sortie_key
from uavplan.errors import InfeasibleError, ScenarioError
from uavplan.fleet.schedule import SortieWindow
from uavplan.fleet.sortie import probe_window, relay_geometry, sortie_scenario, sortie_sizer, vehicle_types_of
from uavplan.fleet.trade import FOR_RATE, Level
from uavplan.model.scenario import scenario_from_dict
from uavplan.model.scenario.io import with_grib2_weather
from uavplan.model.vehicle import params_for

__all__ = ["plan_sortie", "plan_sortie_files", "sortie_sizing"]


def plan_sortie(base: dict, file_params: dict, window: tuple[int, int, int], out_dir: str, check: bool,
                level: Level = FOR_RATE) -> dict:
    """Plan, export, budget and check one sortie into ``out_dir`` (a worker process), its service flown at ``level``
    (the service flown for the fleet; FOR_RATE: for the rate); its record.  The solvers' warnings are silenced for
    the sortie only."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _plan_sortie(base, file_params, window, out_dir, check, level)


def _plan_sortie(base: dict, file_params: dict, window: tuple[int, int, int], out_dir: str, check: bool,
                 level: Level) -> dict:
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
    key = sortie_key(scenario, file_params, check, level)
    kept = cached_sortie(key, out)                 # planned before for exactly these inputs: copied whole
    if kept is not None:
        return {**kept, "window": list(window), "wall_s": round(time.perf_counter() - t0, 2)}
    stage = out.with_name(f".{out.name}.stage")
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    drawings: list[Drawing] = []
    try:
        run = run_pipeline(scenario, params=params, export_options={"speed_policy": "clamp"}, check=check,
                           stage=stage, keep_going=True, economy=True, speed_cap_m_s=level[0],
                           reach_m=level[1], defer_plots=drawings)
    except BatteryRefusal as exc:
        record.update(status="battery", message=str(exc), endurance=_budget_dict(exc.run),
                      relay=relay_geometry(scenario, exc.run.outcome.doc) if exc.run is not None else None)
    except (InfeasibleError, ScenarioError) as exc:
        record.update(status="infeasible", message=str(exc))
    else:
        record.update(_sortie_facts(run), relay=relay_geometry(scenario, run.outcome.doc))
        put_off(stage, drawings)       # drawn once the campaign has chosen its sorties and written them
        stage.rename(out)
    shutil.rmtree(stage, ignore_errors=True)
    record["wall_s"] = round(time.perf_counter() - t0, 2)
    if record["status"] != "error":
        keep_sortie(key, record, out)
    return record


def plan_sortie_files(base: dict, file_params: dict, window: tuple[int, int, int], check: bool,
                      level: Level = FOR_RATE) -> tuple[dict, dict]:
    """:func:`plan_sortie` on a machine of a Dask cluster: planned in a scratch folder there, the record and the
    sortie's files (name -> bytes) sent back."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="uavplan-sortie-") as tmp:
        out = Path(tmp) / "sortie"
        record = plan_sortie(base, file_params, window, str(out), check, level)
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


def sortie_sizing(scenario, work, file_params) -> tuple[list, list, list]:
    """Per vehicle type: the probe plan's record (planned by ``work`` when the sortie length is "auto"), the cruise
    airspeed, and the sorties' sizer with what it is sized by."""
    types = vehicle_types_of(scenario)
    probes_w = [probe_window(scenario, k) for k in range(len(types))]
    if scenario.fleet.sortie_service_s == "auto":
        work.plan(probes_w, check=False)
    probes = [work.record(w) if scenario.fleet.sortie_service_s == "auto" else None for w in probes_w]
    cruise = [params_for(sortie_scenario(scenario, w), file_params=file_params or None).AIRSPEED_CRUISE
              for w in probes_w]
    return probes, cruise, [sortie_sizer(scenario, probes[k], cruise[k], k) for k in range(len(types))]
