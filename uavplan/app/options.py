"""Command-line options -> library objects: the vehicle, the wind, the export and check settings (the link's and
the flight logs' are :mod:`uavplan.app.vehicle_link`'s).

Every command shares these; each refuses bad input with an :class:`~uavplan.errors.InputError`
that names the option and the fix."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from mission_io.schedule import read_schedule
from sim.check import CheckOptions
from uavplan.errors import InputError
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import load_param_file, params_for, parse_param_overrides
from uavplan.optimise.result import read_result
from uavplan.voyage.ais import parse_utc

__all__ = ["vehicle_params", "launch_heading", "check_options", "wind", "export_options", "schedule_of",
           "planned_params", "check_output_file", "scenario_or_result", "parse_home", "parse_utc_option",
           "progress_bar"]

MAX_WIND_M_S = 100.0


def vehicle_params(scenario, args):
    """The vehicle: ArduPlane defaults, the scenario's [flight] params, --params FILE, --param N=V."""
    file_params = load_param_file(args.params) if args.params else None
    return params_for(scenario, file_params=file_params, overrides=parse_param_overrides(args.param))


def launch_heading(scenario, args) -> float:
    heading = scenario.flight.launch_heading_deg if args.launch_heading is None else args.launch_heading
    if not -360.0 <= heading <= 360.0:
        raise InputError(f"--launch-heading {heading!r}: must be within [-360, 360] degrees")
    return heading


def check_options(scenario, args) -> CheckOptions:
    """The check's settings from ``--rate-tolerance``, ``--timing-tolerance`` (default: the scenario's
    ``[flight] timing_margin_s``), ``--wind`` (instead of the scenario's ``[weather]``), ``--wind-error``
    (added to it) and ``--launch-heading``."""
    timing = args.timing_tolerance
    if timing is None and scenario.flight.timing_margin_s != "auto":
        timing = float(scenario.flight.timing_margin_s)
    return CheckOptions(rate_tolerance_bps_hz=args.rate_tolerance, timing_tolerance_s=timing,
                        wind_en_m_s=wind(args), wind_error_en_m_s=wind(args, "wind_error") or (0.0, 0.0),
                        launch_heading_deg=launch_heading(scenario, args))


def wind(args, name: str = "wind") -> tuple[float, float] | None:
    """``--wind E,N`` (or ``--wind-error``) [m/s], validated; None when not given."""
    text = getattr(args, name, None)
    if not text:
        return None
    option = "--" + name.replace("_", "-")
    try:
        we, wn = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"{option} {text!r}: expected E,N in m/s, e.g. {option} 3,-2") from None
    if not (math.isfinite(we) and math.isfinite(wn)) or math.hypot(we, wn) > MAX_WIND_M_S:
        raise InputError(f"{option} {text!r}: give finite east,north components of at most "
                         f"{MAX_WIND_M_S:g} m/s in all (a wind above the airspeed is allowed: the check fails it)")
    return (we, wn)


def export_options(args) -> dict[str, Any]:
    return {
        "flavour": args.flavour, "altitude_mode": args.frame, "speed_policy": args.speed_policy,
        "reduce_tolerance_m": args.reduce_tolerance_m,
        "profile_overrides": {"airspeed_min_m_s": args.airspeed_min, "airspeed_max_m_s": args.airspeed_max,
                              "transit_speed_m_s": args.transit_speed, "takeoff_alt_m": args.takeoff_alt,
                              "speed_lead_s": args.speed_lead},
    }


def schedule_of(args):
    """(path, rows) of ``--power-schedule``, else of the power_schedule.csv beside the mission, else (None, None)."""
    path = args.power_schedule
    if path is None and (args.mission.parent / "power_schedule.csv").exists():
        path = args.mission.parent / "power_schedule.csv"
    return path, (read_schedule(path) if path else None)


def planned_params(args):
    """The vehicle parameters the mission was planned for: ``--scenario`` (a TOML or the plan's
    result.json), else a result.json beside the mission; None when neither says."""
    source = getattr(args, "scenario", None)
    if source is None and (args.mission.parent / "result.json").exists():
        source = args.mission.parent / "result.json"
    if source is None:
        return None
    if Path(source).suffix.lower() == ".json":
        result = read_result(source)
        return result.params or params_for(result.scenario)
    return params_for(load_scenario(source))


def check_output_file(path: Path, force: bool) -> None:
    """Refuse an output file that cannot be written, before any work (the write re-checks)."""
    if path.is_dir():
        raise InputError(f"-o {path}: is a directory; give a file name")
    if path.exists() and not force:
        raise InputError(f"-o {path}: file exists; choose another name or add --force to overwrite it")
    if not path.resolve().parent.is_dir():
        raise InputError(f"-o {path}: directory {path.resolve().parent} does not exist")


def scenario_or_result(path: Path):
    return read_result(path).scenario if path.suffix.lower() == ".json" else load_scenario(path)


def parse_home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise InputError(f"--home {text!r}: expected LAT,LON,ALT (degrees, degrees, metres AMSL), e.g. "
                         "--home=-35.363262,149.165237,584") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)) or abs(lat) > 90 or abs(lon) > 180 \
            or not -500.0 <= alt <= 10_000.0:
        raise InputError(f"--home {text!r}: latitude within [-90, 90], longitude within [-180, 180], altitude "
                         "within [-500, 10000] m AMSL")
    return lat, lon, alt


def parse_utc_option(name: str, text: str | None) -> float | None:
    return None if text is None else parse_utc(text, name)


def progress_bar(desc: str):
    return tqdm(desc=desc, unit=" solve", file=sys.stderr, disable=None, leave=False)


def fleet_url(url: str, k: int) -> str:
    """Vehicle ``k``'s (0-based) link in a fleet: ``url`` with its port + k (``udpout:127.0.0.1:14550`` ->
    ``...:14551`` for k = 1): how ``sim-vehicle --count`` serves one and ``fly campaign.json`` finds them."""
    if k == 0:
        return url
    head, sep, port = url.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) + k < 65536:
        raise InputError(f"--connect {url!r}: --count needs a URL ending in a port (udpout:HOST:PORT, udpin:HOST:PORT, "
                         "tcp:HOST:PORT), one more for each vehicle")
    return f"{head}:{int(port) + k}"
