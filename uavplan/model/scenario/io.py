"""The scenario's I/O: TOML text and files in (AIS tracks, ArduPilot parameter files and GRIB2 forecasts read
relative to the scenario), TOML text out."""

from __future__ import annotations

import dataclasses
import re
import tomllib
from pathlib import Path
from typing import Any

from uavplan.errors import InputError, ScenarioError, read_text_file
from uavplan.model.forecast import grib2_weather
from uavplan.model.scenario.core import PRESETS, Scenario, check_tables, scenario_from_dict
from uavplan.model.scenario.sections import _SECTIONS
from uavplan.model.vehicle import load_param_file
from uavplan.voyage.tracks import resolve_ais


def parse_scenario(text: str, *, source: str = "scenario", base_dir: Path | None = None) -> Scenario:
    """Parse TOML text into a :class:`Scenario` (missing keys take the paper preset's values).
    With ``base_dir`` (a scenario file's directory) AIS files are read, relative to it."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        where = f"{source}:{m.group(1)}:{m.group(2)}" if m else source
        reason = re.sub(r" *\(at line.*\)", "", msg)
        raise ScenarioError(f"{where}: malformed TOML: {reason}") from None
    check_tables(data, source)         # unknown keys named before an AIS file is read
    if base_dir is not None:
        try:
            data = resolve_ais(data, Path(base_dir), PRESETS["paper"])
        except ScenarioError as exc:
            raise ScenarioError(f"{source}: {exc}") from None
    return scenario_from_dict(data, source=source)


def load_scenario(path: str | Path, *, read_grib2: bool = True) -> Scenario:
    """Read and validate a scenario TOML file; a ``[flight] params_file`` is read here, relative to
    the scenario, and merged under ``[flight] params`` (which then carries every value).  A ``[weather] grib2``
    forecast is sampled here at the service's mid-point; ``read_grib2`` False keeps it unread, its path made
    absolute, for :func:`with_grib2_weather` to sample for part of the window (a campaign's sorties)."""
    scenario = parse_scenario(read_text_file(path, ScenarioError, "scenario file"), source=str(path),
                              base_dir=Path(path).parent)
    fl = scenario.flight
    if fl.params_file:

        file_path = Path(fl.params_file)
        if not file_path.is_absolute():
            file_path = Path(path).parent / file_path
        try:
            merged = {**load_param_file(file_path), **fl.params}
        except InputError as exc:
            raise ScenarioError(f"{path}: [flight] params_file: {exc}") from None
        scenario = dataclasses.replace(scenario, flight=dataclasses.replace(fl, params=merged, params_file=""))
    if any(t["params_file"] for t in scenario.fleet.vehicle_types):
        types = []
        for k, t in enumerate(scenario.fleet.vehicle_types):
            if t["params_file"]:
                file_path = Path(t["params_file"])
                file_path = file_path if file_path.is_absolute() else Path(path).parent / file_path
                try:
                    t = {**t, "params": {**load_param_file(file_path), **t["params"]}, "params_file": ""}
                except InputError as exc:
                    raise ScenarioError(f"{path}: [fleet] vehicle_types[{k}] params_file: {exc}") from None
            types.append(t)
        scenario = dataclasses.replace(scenario, fleet=dataclasses.replace(scenario.fleet, vehicle_types=tuple(types)))
    if scenario.weather.grib2 and not read_grib2:
        absolute = (Path(path).parent / scenario.weather.grib2).resolve()
        return dataclasses.replace(scenario, weather=dataclasses.replace(scenario.weather, grib2=str(absolute)))
    if scenario.weather.grib2:
        scenario = with_grib2_weather(scenario, Path(path).parent)
    return scenario


def with_grib2_weather(scenario: Scenario, base_dir: Path | None = None) -> Scenario:
    """``[weather] grib2`` read (relative to the scenario) at the served ship's mid-service position and
    time, into wind layers and an ISA deviation (:mod:`uavplan.model.forecast`)."""
    w = scenario.weather
    file_path = Path(w.grib2) if Path(w.grib2).is_absolute() else (base_dir or Path(".")) / w.grib2
    mid = scenario.time.slots // 2
    ship = scenario.ship_positions_m()[mid]
    lat, lon, _ = (float(v) for v in scenario.frame.local_to_geodetic(float(ship[0]), float(ship[1]), 0.0))
    start = scenario.start_unix_s
    datum = scenario.origin.alt_amsl_m
    layers, deviation, note = grib2_weather(
        file_path, lat_deg=lat, lon_deg=lon, t_unix_s=None if start is None else start + 0.5 * scenario.duration_s,
        alt_band_m=(datum + scenario.uav.altitude_min_m, datum + scenario.uav.altitude_max_m))
    temperature: dict[str, Any] = {} if w.sea_level_temperature_c != "isa" else {"isa_deviation_c": deviation}
    return dataclasses.replace(scenario, weather=dataclasses.replace(
        w, layers=layers, grib2="", source=note, **temperature))


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }" if value else "{}"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def scenario_to_toml(scenario: Scenario, *, title: str = "uavplan scenario") -> str:
    """A complete, commented TOML document that :func:`parse_scenario` reads back unchanged."""
    lines = [f"# {title}",
             "# Local frame: x east, y north, z up [m], azimuthal-equidistant about [origin];",
             "# altitude AMSL = origin.alt_amsl_m + z.  Every key is optional (missing keys take",
             "# the paper preset's value); unknown keys are errors.", ""]
    for name, cls in _SECTIONS.items():
        sec = getattr(scenario, name)
        lines.append(f"[{name}]")
        for f in dataclasses.fields(cls):
            lines.append(f"# {f.metadata['doc']}")
            lines.append(f"{f.name} = {_toml_value(getattr(sec, f.name))}")
        lines.append("")
    return "\n".join(lines)
