"""The command-line options that talk to a vehicle or read its logs — the MAVLink stack (pymavlink: about a third
of a second to import) — apart from :mod:`uavplan.app.options`, so that a command that does not talk (``plan``,
``export``) does not import it."""

from __future__ import annotations

import sys
from pathlib import Path

from mission_io.link import MavLink, load_signing_key
from mission_io.transfer import TransferSettings
from mission_io.vehicle_params import check_vehicle_fits
from mission_io.vehicle_wind import describe, read_vehicle_wind
from sim.flight_log import LOG_SUFFIXES, read_flight_log, read_fly_log
from uavplan.app.options import parse_utc_option
from uavplan.arduplane.mission import MAV_CMD
from uavplan.errors import InputError
from uavplan.model.scenario import Scenario

__all__ = ["open_link", "vehicle_check", "flown_track", "with_vehicle_wind"]


def open_link(args):
    try:
        settings = TransferSettings(timeout_s=args.timeout, retries=args.retries)
    except ValueError as exc:
        raise InputError(f"--timeout/--retries: {exc}") from None
    if args.sign and args.signing_key_file is None:
        raise InputError("--sign needs --signing-key-file FILE")
    key = load_signing_key(args.signing_key_file) if args.signing_key_file else None
    wait_s = args.wait if args.wait is not None else args.timeout * (args.retries + 1)
    link = MavLink(args.connect, signing_key=key, sign=args.sign)
    return link, settings, wait_s


def vehicle_check(args, link, wait_s: float, mission, planned) -> dict:
    """The vehicle's parameters against the plan's (:func:`mission_io.vehicle_params.check_vehicle_fits`),
    before anything is uploaded; skipped for a mission without speed commands and no known plan."""
    has_speeds = any(it.command == MAV_CMD["DO_CHANGE_SPEED"] for it in mission.items)
    if planned is None and not has_speeds:
        return {"checked": False, "differences": []}
    target = link.wait_autopilot(timeout_s=wait_s, target_system=args.target_system,
                                 target_component=args.target_component)
    return check_vehicle_fits(link, target, mission, planned, force=getattr(args, "force", False),
                              settings=TransferSettings(timeout_s=args.timeout, retries=args.retries),
                              say=lambda text: print(text, file=sys.stderr))


def flown_track(mission, scenario, args, params):
    """``--flown LOG`` as the check's flown track — ``uavplan fly``'s fly.csv (on the plan's clock), a
    telemetry log (.tlog) or a dataflash log (.bin) put on it by ``--launch-utc`` / ``--start-utc`` (else
    the log's arming is the launch) — or None to simulate the flight."""
    if getattr(args, "flown", None) is None:
        return None
    launch = parse_utc_option("--launch-utc", getattr(args, "launch_utc", None))
    start = parse_utc_option("--start-utc", getattr(args, "start_utc", None))
    if launch is not None and start is not None:
        raise InputError("--launch-utc and --start-utc: give one of them (the other follows from the plan's lead)")
    if Path(args.flown).suffix.lower() in LOG_SUFFIXES:
        return read_flight_log(args.flown, mission, scenario.frame, params, scenario.weather.air(),
                               launch_utc_s=launch, start_utc_s=start)
    return read_fly_log(args.flown, mission, scenario.frame, params, scenario.weather.air())


def with_vehicle_wind(scenario: Scenario, args) -> Scenario:
    """The scenario with the wind a vehicle estimates (``--wind-from URL``) as its constant wind."""
    link = MavLink(args.wind_from)
    try:
        target = link.wait_autopilot(timeout_s=10.0)
        wind = read_vehicle_wind(link, target, duration_s=args.wind_duration)
    finally:
        link.close()
    print(f"--wind-from {args.wind_from}: {describe(wind)}")
    return scenario.replace(**{"weather.layers": [], "weather.wind_speed_m_s": 0.0, "weather.grib2": "",
                               "weather.wind_en_m_s": wind["wind_en_m_s"],
                               "weather.source": f"vehicle {target.system} WIND via {args.wind_from}"})
