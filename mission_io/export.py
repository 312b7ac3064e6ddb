"""Write the mission exports of a plan: ``.plan``, ``.waypoints``, GeoJSON, KML, power CSV."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mission_io.build import ExportedMission, VehicleProfile, build_mission
from mission_io.geojson import write_geojson
from mission_io.kml import write_kml
from mission_io.qgc_plan import write_qgc_plan
from mission_io.schedule import write_schedule
from mission_io.wpl import write_wpl
from uavplan.model.vehicle import params_for
from uavplan.optimise.result import PlanResult

__all__ = ["FORMATS", "DEFAULT_NAMES", "render", "export_files", "make_export"]

FORMATS = ("plan", "wpl", "geojson", "kml", "csv")
DEFAULT_NAMES = {"plan": "mission.plan", "wpl": "mission.waypoints", "geojson": "track.geojson",
                 "kml": "track.kml", "csv": "power_schedule.csv"}


def make_export(plan: PlanResult, *, flavour: str = "ardupilot", altitude_mode: str = "relative",
                speed_policy: str = "refuse", reduce_tolerance_m: float | None = None,
                profile_overrides: dict | None = None, params=None,
                launch_heading_deg: float | None = None) -> ExportedMission:
    overrides = {k: v for k, v in (profile_overrides or {}).items() if v is not None}
    overrides = {**(plan.economy or {}), **overrides}      # a plan fitted to its battery flies out and home as fitted
    if plan.flight_model == "autopilot":

        params = params or plan.params or params_for(plan.scenario)
        lo = overrides.get("airspeed_min_m_s", params.AIRSPEED_MIN)
        hi = overrides.get("airspeed_max_m_s", params.AIRSPEED_MAX)
        kw = {"airspeed_min_m_s": lo, "airspeed_max_m_s": hi,
              "transit_speed_m_s": min(max(params.AIRSPEED_CRUISE, lo), hi)}
        kw.update(overrides)
        kw.pop("speed_lead_s", None)
        profile = VehicleProfile(**kw)
    else:
        profile = VehicleProfile.from_plan(plan, **overrides)
    return build_mission(plan, flavour=flavour, altitude_mode=altitude_mode, profile=profile,
                         speed_policy=speed_policy, reduce_tolerance_m=reduce_tolerance_m, params=params,
                         launch_heading_deg=launch_heading_deg)


def render(fmt: str, exp: ExportedMission, plan: PlanResult, doc: dict[str, Any] | None = None) -> str:
    """The text of one export format."""
    if fmt == "plan":
        return write_qgc_plan(exp.mission)
    if fmt == "wpl":
        return write_wpl(exp.mission)
    if fmt == "geojson":
        return write_geojson(exp, plan, doc)
    if fmt == "kml":
        return write_kml(exp, plan)
    if fmt == "csv":
        return write_schedule(exp.schedule, start_unix_s=plan.scenario.start_unix_s)
    raise ValueError(f"unknown format {fmt!r}; use one of {', '.join(FORMATS)}")


def export_files(directory: Path, exp: ExportedMission, plan: PlanResult,
                 doc: dict[str, Any] | None = None) -> list[Path]:
    """Write every format into ``directory`` under its default name."""
    out = []
    for fmt in FORMATS:
        path = Path(directory) / DEFAULT_NAMES[fmt]
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(render(fmt, exp, plan, doc))
        out.append(path)
    return out
