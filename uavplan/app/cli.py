"""Command line: argument parsing, calling the library, formatting, and error -> exit code.

Exit codes: 0 ok; 2 bad input (the message names the key/line); 3 infeasible plan or failed
check; 4 vehicle/link error.  Tracebacks only with ``--debug``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from uavplan import __version__
from uavplan.errors import InputError, UavplanError, UploadError
from uavplan.model.scenario import PRESETS, Scenario, load_scenario, scenario_to_toml

__all__ = ["main", "build_parser", "format_summary"]


def _versions() -> str:
    import importlib.metadata as md

    parts = [f"uavplan {__version__}"]
    for dist in ("numpy", "scipy", "cvxpy", "clarabel", "pyproj", "pymavlink", "matplotlib"):
        try:
            parts.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            parts.append(f"{dist} (not installed)")
    return ", ".join(parts)


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, help="print versions of uavplan and its dependencies")

    def __call__(self, parser, namespace, values, option_string=None):
        print(_versions())
        parser.exit()


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line message (argparse's default is the same code)."""

    def error(self, message: str):  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number(lo: float | None = None, hi: float | None = None, *, integer: bool = False, lo_open: bool = False,
            unit: str = ""):
    """An argparse ``type``: a finite number (an integer with ``integer``) in [lo, hi] ((lo, hi] with
    ``lo_open``); argparse turns the ValueError into one line naming the option, exit 2."""
    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if integer else 'a number'}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number")
        below = lo is not None and (value <= lo if lo_open else value < lo)
        if below or (hi is not None and value > hi):
            left = "(" if lo_open else "["
            f = (lambda v: f"{int(v):d}") if integer else (lambda v: f"{v:g}")
            span = (f"in {left}{f(lo)}, {f(hi)}]" if lo is not None and hi is not None else
                    f"{'>' if lo_open else '>='} {f(lo)}" if lo is not None else f"<= {f(hi)}")
            raise argparse.ArgumentTypeError(f"{text}: must be {span}{(' ' + unit) if unit else ''}")
        return value

    parse.__name__ = "integer" if integer else "number"
    return parse


def _path(text: str) -> Path:
    """An argparse ``type``: a non-empty path."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; give a file or directory name")
    return Path(text)


MAX_WIND_M_S = 100.0
SPEED = _number(0.0, 150.0, lo_open=True, unit="m/s")
HEADING = _number(-360.0, 360.0, unit="degrees")
WORKERS = _number(1, 1024, integer=True)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavplan", description="Communication-aware trajectory and power planning "
                     "for fixed-wing UAVs relaying broadband to ships.")
    parser.add_argument("--version", action=_VersionAction)
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("plan", help="optimise trajectory and power for a scenario")
    p.add_argument("scenario", nargs="?", type=_path, help="scenario TOML (default: the embedded paper preset)")
    p.add_argument("--out", type=_path, default=Path("uavplan-out"), help="output directory (default: %(default)s)")
    p.add_argument("--method", choices=("fast", "paper"), help="override [solver] method")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")
    p.add_argument("--no-check", action="store_true", help="do not fly the exported mission in the simulator")
    _export_options(p)
    _check_options(p)

    p = sub.add_parser("check", help="fly a mission in the fixed-wing simulator; PASS/FAIL with reasons")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints")
    p.add_argument("--scenario", required=True, type=_path,
                   help="the scenario TOML the mission was planned for (or its result.json)")
    p.add_argument("--power-schedule", type=_path, metavar="CSV",
                   help="power_schedule.csv (default: the one beside the mission, if any)")
    p.add_argument("--flown", type=_path, metavar="FLY_CSV",
                   help="judge a recorded flight instead of simulating one: fly.csv written by 'uavplan fly'")
    p.add_argument("--out", type=_path, default=Path("uavplan-check"), help="output directory (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")
    _check_options(p)

    p = sub.add_parser("export", help="write a plan's mission in one format")
    p.add_argument("result", type=_path, help="result.json written by 'uavplan plan'")
    p.add_argument("--format", required=True, choices=("plan", "wpl", "geojson", "kml", "csv"))
    p.add_argument("-o", "--output", required=True, type=_path, help="output file")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--launch-heading", type=HEADING, metavar="DEG",
                   help="heading of the aircraft at arming, for the launch lead (default: [flight] launch_heading_deg)")
    _export_options(p)

    p = sub.add_parser("upload", help="upload a mission to an autopilot over MAVLink and verify it by read-back")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints")
    _link_options(p)

    p = sub.add_parser("fly", help="upload a mission (verified), follow the flight on the plan's clock; --on-time "
                                   "keeps the slot waypoints on time by commanding the airspeed")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints")
    p.add_argument("--scenario", required=True, type=_path,
                   help="the scenario TOML the mission was planned for (or its result.json)")
    p.add_argument("--power-schedule", type=_path, metavar="CSV",
                   help="power_schedule.csv: the planned waypoint times and power (default: the one beside the mission)")
    p.add_argument("--out", type=_path, default=Path("uavplan-fly"), help="output directory for fly.csv, fly.json, "
                   "fly.png (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")
    p.add_argument("--arm", action="store_true", help="set AUTO and arm at the planned launch (SITL, tests); "
                   "without it the pilot arms in AUTO and the launch time is taken from the arming")
    p.add_argument("--on-time", action="store_true", help="keep the timed waypoints on time with DO_CHANGE_SPEED "
                   "inside the airframe's range")
    p.add_argument("--launch-utc", metavar="ISO", help="the planned launch, e.g. 2026-06-01T11:52:30Z (default: the arming)")
    p.add_argument("--start-utc", metavar="ISO", help="the planned service start instead (launch = start - lead)")
    p.add_argument("--arm-late-s", type=_number(0.0, 3600.0, unit="s"), default=0.0, metavar="S",
                   help="with --arm: arm S seconds after the planned launch (rehearse a late launch)")
    p.add_argument("--no-upload", action="store_true", help="the vehicle has the mission already: read it back and "
                   "compare instead of uploading")
    p.add_argument("--arm-timeout", type=_number(0.0, 3600.0, unit="s"), default=120.0, metavar="S",
                   help="with --arm: keep retrying while the vehicle refuses (pre-arm checks) for S seconds "
                        "(default: %(default)s)")
    p.add_argument("--link-lost", type=_number(0.5, 600.0, unit="s"), default=5.0, metavar="S",
                   help="silence reported as a lost link (default: %(default)s s)")
    p.add_argument("--max-time", type=_number(1.0, 86400.0, unit="s"), default=6 * 3600.0, metavar="S",
                   help="stop monitoring after S seconds of wall time (default: 6 h)")
    g = p.add_argument_group("vehicle model")
    g.add_argument("--params", type=_path, metavar="FILE", help="the vehicle's parameters (.parm or Mission Planner)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override one parameter")
    g.add_argument("--launch-heading", type=HEADING, metavar="DEG", help="heading at arming (default: [flight])")
    _link_options(p)

    p = sub.add_parser("sim-vehicle", help="serve the fixed-wing simulator as a MAVLink vehicle (an ArduPlane "
                                           "SITL stand-in for ground stations, MAVSDK and 'uavplan fly')")
    p.add_argument("--connect", default="udpout:127.0.0.1:14550", metavar="URL",
                   help="udpout:HOST:PORT (send to a ground station, SITL's default: %(default)s), udpin:HOST:PORT "
                        "(listen) or tcp:HOST:PORT (listen, like SITL's tcp:5760)")
    p.add_argument("--speedup", type=_number(0.01, 1000.0), default=1.0, metavar="N",
                   help="simulated seconds per wall second (default: %(default)s)")
    p.add_argument("--scenario", type=_path, help="take the vehicle (speed band, [flight] params) and the home "
                   "(the launch site) from a scenario TOML or result.json")
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home: latitude, longitude [deg], altitude AMSL [m] "
                   "(default: the scenario's launch site, else ArduPilot SITL's -35.363262,149.165237,584)")
    p.add_argument("--params", type=_path, metavar="FILE", help="the vehicle's parameters (.parm or Mission Planner)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override one parameter")
    p.add_argument("--wind", type=str, metavar="E,N", help="constant wind towards east,north [m/s]")
    p.add_argument("--launch-heading", type=HEADING, metavar="DEG", help="heading on the runway (default: 0, north)")
    p.add_argument("--system-id", type=_number(1, 255, integer=True), default=1, metavar="ID")
    p.add_argument("--telemetry-hz", type=_number(0.2, 50.0, unit="Hz"), default=4.0, metavar="HZ",
                   help="position telemetry rate in simulated time (default: %(default)s)")
    p.add_argument("--duration", type=_number(0.1, 86400.0, lo_open=True, unit="s"), metavar="S",
                   help="stop after S seconds of wall time (default: until interrupted)")
    p.add_argument("--quiet", action="store_true", help="no status lines")

    p = sub.add_parser("download", help="download an autopilot's mission into a file")
    p.add_argument("-o", "--output", required=True, type=_path, help="output file (.plan, else QGC WPL 110)")
    p.add_argument("--format", choices=("plan", "wpl"), help="file format (default: from the file name)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    _link_options(p)

    p = sub.add_parser("sweep", help="run a grid / random-scene sweep of plans (resumable, parallel)")
    p.add_argument("sweep", type=_path, help="sweep TOML (see 'uavplan.app.sweep')")
    p.add_argument("--out", type=_path, required=True, help="output directory; re-running resumes it")
    p.add_argument("--workers", type=WORKERS, help="local worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (uavplan[dask])")

    p = sub.add_parser("reproduce", help="regenerate the seed paper's Figs. 3-8 (PNG + CSV)")
    p.add_argument("--out", type=_path, required=True, help="output directory; re-running reuses finished points")
    p.add_argument("--figures", default=",".join(("fig3", "fig4", "fig5", "fig6", "fig7", "fig8")),
                   help="comma-separated subset of fig3..fig8 (default: all)")
    p.add_argument("--quick", action="store_true", help="fewer random scenes for fig8 (10 instead of 100)")
    p.add_argument("--monte-carlo", type=_number(1, 10_000_000, integer=True), nargs="?", const=1000, default=0, metavar="ROUNDS",
                   help="also estimate the min rate by Monte Carlo (default 1000 rounds, as the paper)")
    p.add_argument("--workers", type=WORKERS, help="local worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (uavplan[dask])")

    p = sub.add_parser("bench", help="benchmark solvers, the ergodic-rate evaluator and the simulator")
    p.add_argument("--quick", action="store_true", help="T = 10 and 100 only, one repeat")

    p = sub.add_parser("scenario", help="print a complete, commented scenario TOML")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    return parser


def _check_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("simulator check")
    g.add_argument("--params", type=_path, metavar="FILE",
                   help="the vehicle's parameters: ArduPilot .parm (NAME VALUE) or Mission Planner (NAME,VALUE)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (ArduPilot name), e.g. --param ROLL_LIMIT_DEG=35; repeatable")
    g.add_argument("--wind", type=str, metavar="E,N", help="constant wind towards east,north [m/s], e.g. --wind 3,2 (a negative east: --wind=-3,2)")
    g.add_argument("--rate-tolerance", type=_number(0.0, 100.0, unit="bit/s/Hz"), default=0.05, metavar="BPS_HZ",
                   help="allowed shortfall of the flown min rate vs the planned min (default: %(default)s)")
    g.add_argument("--timing-tolerance", type=_number(0.0, 3600.0, lo_open=True, unit="s"), metavar="S",
                   help="allowed waypoint arrival error (default: the scenario's [flight] timing_margin_s, "
                        "else max(5 s, 10%% of a slot))")
    g.add_argument("--launch-heading", type=HEADING, metavar="DEG",
                   help="heading of the aircraft at arming (default: [flight] launch_heading_deg, 0 = north)")


def _vehicle_params(scenario, args):
    """The vehicle: ArduPlane defaults, the scenario's [flight] params, --params FILE, --param N=V."""
    from uavplan.model.vehicle import load_param_file, parse_param_overrides, params_for

    file_params = load_param_file(args.params) if args.params else None
    return params_for(scenario, file_params=file_params, overrides=parse_param_overrides(args.param))


def _launch_heading(scenario, args) -> float:
    heading = scenario.flight.launch_heading_deg if args.launch_heading is None else args.launch_heading
    if not -360.0 <= heading <= 360.0:
        raise InputError(f"--launch-heading {heading!r}: must be within [-360, 360] degrees")
    return heading


def _run_check(mission, scenario, args, schedule, params=None):
    from sim.check import CheckOptions, run_check

    params = params or _vehicle_params(scenario, args)
    flown = None
    if getattr(args, "flown", None) is not None:
        from uavplan.frames import LocalFrame
        from sim.monitor import read_fly_log

        flown = read_fly_log(args.flown, mission, LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg,
                                                             scenario.origin.alt_amsl_m), params)
    timing = args.timing_tolerance
    if timing is None and scenario.flight.timing_margin_s != "auto":
        timing = float(scenario.flight.timing_margin_s)
    options = CheckOptions(rate_tolerance_bps_hz=args.rate_tolerance, timing_tolerance_s=timing,
                           wind_en_m_s=_wind(args), launch_heading_deg=_launch_heading(scenario, args))
    return run_check(mission, scenario, params, schedule=schedule, options=options, flown=flown)


def _wind(args) -> tuple[float, float]:
    """``--wind E,N`` [m/s], validated."""
    wind = (0.0, 0.0)
    if args.wind:
        try:
            we, wn = (float(x) for x in args.wind.split(","))
        except ValueError:
            raise InputError(f"--wind {args.wind!r}: expected E,N in m/s, e.g. --wind 3,-2") from None
        if not (math.isfinite(we) and math.isfinite(wn)) or math.hypot(we, wn) > MAX_WIND_M_S:
            raise InputError(f"--wind {args.wind!r}: give finite east,north components of at most "
                             f"{MAX_WIND_M_S:g} m/s in all (a wind above the airspeed is allowed: the check fails it)")
        wind = (we, wn)
    return wind


def _check_summary(doc) -> list[str]:
    lines = [f"  check: {doc['verdict']} — min rate flown {doc['min_rate_flown_bps_hz']} vs planned "
             f"{doc['min_rate_planned_bps_hz']} bit/s/Hz; bank max {doc['feasibility']['bank_max_deg']:.1f} deg, "
             f"airspeed {doc['feasibility']['airspeed_min_m_s']:.1f}-{doc['feasibility']['airspeed_max_m_s']:.1f} m/s"]
    lines += [f"    - {r}" for r in doc["reasons"][:12]]
    if len(doc["reasons"]) > 12:
        lines.append(f"    ... {len(doc['reasons']) - 12} more in check.json")
    lines += [f"    note: {n}" for n in doc.get("notes", [])]
    return lines


def _link_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("MAVLink link")
    g.add_argument("--connect", required=True, metavar="URL",
                   help="udpin:HOST:PORT (the vehicle connects to us, as ArduPilot SITL), udpout:HOST:PORT "
                        "(the vehicle listens), tcp:HOST:PORT or a serial device")
    g.add_argument("--target-system", type=_number(1, 255, integer=True), metavar="ID", help="autopilot system id (default: the first heard)")
    g.add_argument("--target-component", type=_number(0, 255, integer=True), metavar="ID", help="autopilot component id")
    g.add_argument("--timeout", type=_number(0.0, 60.0, lo_open=True, unit="s"), default=1.5, metavar="S",
                   help="silence before a resend (default: %(default)s s)")
    g.add_argument("--retries", type=_number(0, 1000, integer=True), default=5, help="resends in a row before giving up (default: %(default)s)")
    g.add_argument("--wait", type=_number(0.0, 3600.0, lo_open=True, unit="s"), metavar="S",
                   help="how long to wait for the autopilot's heartbeat (default: timeout x (retries + 1))")
    g.add_argument("--signing-key-file", type=_path, metavar="FILE",
                   help="MAVLink 2 signing key: 32 raw bytes, 64 hex digits or a passphrase (never printed)")
    g.add_argument("--sign", action="store_true", help="sign outgoing messages (needs --signing-key-file)")
    g.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def _open_link(args: argparse.Namespace):
    from mission_io.link import MavLink, load_signing_key
    from mission_io.transfer import TransferSettings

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


def _export_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("mission export")
    g.add_argument("--autopilot", choices=("ardupilot", "px4"), default="ardupilot",
                   help="ArduPilot keeps home at seq 0; PX4 has no home item (default: %(default)s)")
    g.add_argument("--frame", choices=("relative", "amsl"), default="relative",
                   help="waypoint altitudes relative to home or above mean sea level (default: %(default)s)")
    g.add_argument("--airspeed-min", type=SPEED, metavar="M_S",
                   help="vehicle AIRSPEED_MIN [m/s] (default: [uav] speed_min_m_s)")
    g.add_argument("--airspeed-max", type=SPEED, metavar="M_S",
                   help="vehicle AIRSPEED_MAX [m/s] (default: [uav] speed_max_m_s)")
    g.add_argument("--transit-speed", type=SPEED, metavar="M_S",
                   help="airspeed from takeoff to the first slot (default: middle of the airspeed range)")
    g.add_argument("--takeoff-alt", type=_number(0.0, 10_000.0, lo_open=True, unit="m"), metavar="M", help="NAV_TAKEOFF height above home (default: 100)")
    g.add_argument("--speed-policy", choices=("refuse", "clamp"), default="refuse",
                   help="a leg speed outside the airspeed range: refuse the export or clamp it (default: %(default)s)")
    g.add_argument("--reduce-tolerance-m", type=_number(0.0, 100_000.0, lo_open=True, unit="m"), metavar="M",
                   help="drop slot waypoints while the timed path stays within M metres of the plan")
    g.add_argument("--speed-lead", type=_number(0.0, 60.0, unit="s"), metavar="S",
                   help="lead the speed commands by the autopilot's speed-loop time constant (ArduPlane: about "
                        "TECS_TIME_CONST, 5 s); default 0 = command the leg-average speeds")


def _export_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {
        "autopilot": args.autopilot, "altitude_mode": args.frame, "speed_policy": args.speed_policy,
        "reduce_tolerance_m": args.reduce_tolerance_m,
        "profile_overrides": {"airspeed_min_m_s": args.airspeed_min, "airspeed_max_m_s": args.airspeed_max,
                              "transit_speed_m_s": args.transit_speed, "takeoff_alt_m": args.takeoff_alt,
                              "speed_lead_s": args.speed_lead},
    }


def _export_summary(exp, scenario=None) -> list[str]:
    lines = [f"  mission: {len(exp.mission.wire_items())} items ({exp.mission.autopilot}, altitudes {exp.altitude_mode}); "
             f"{len(exp.waypoints_geo)} slot waypoints, leg speeds {exp.leg_speeds_m_s.min():.1f}-"
             f"{exp.leg_speeds_m_s.max():.1f} m/s; launch {exp.launch_lead_s:.0f} s before service "
             f"({exp.transit_distance_m / 1000:.1f} km transit)"]
    if scenario is not None and scenario.start_unix_s is not None:
        from uavplan.optimise.result import utc_text

        lines.append(f"  launch at {utc_text(scenario, -exp.launch_lead_s)} (UTC) for the service starting "
                     f"{scenario.time.start_utc}; ArduPlane cannot hold for a clock in flight, so launch on time "
                     f"(arrivals stay within the plan's timing margin for a launch a few seconds off)")
    if exp.reduce_tolerance_m is not None:
        lines.append(f"  waypoint reduction: tolerance {exp.reduce_tolerance_m:g} m, largest timed-position "
                     f"error {exp.max_sync_error_m:.2f} m")
    fe = exp.flat_earth
    if fe:
        lines.append(f"  flat-earth error: backhaul distance up to {fe['backhaul']['max_distance_error_m']:.0f} m "
                     f"({fe['backhaul']['max_pathloss_error_db']:.3f} dB), access "
                     f"{fe['access']['max_distance_error_m']:.1f} m; Earth bulge under the backhaul up to "
                     f"{fe['backhaul']['max_bulge_m']:.0f} m, line-of-sight clearance "
                     f"{fe['backhaul']['min_line_of_sight_clearance_m']:.0f} m")
    lines += [f"  warning: {w}" for w in exp.warnings]
    return lines


def _fmt_row(label: str, snr_db: float, rate: float) -> str:
    return f"  {label:<28s} {snr_db:>12.3f} {rate:>20.4f}"


def format_summary(doc: dict[str, Any]) -> str:
    """The short table printed by ``uavplan plan``."""
    sc = doc["scenario"]
    lines = [f"uavplan plan — method {doc['method']}, T = {len(doc['slots'])} slots x {doc['slot_s']:g} s, "
             f"K = {sc['channel']['rician_k']:g}, P_max = {sc['uav']['max_tx_power_dbm']:g} dBm, "
             f"I0 = {sc['channel']['interference_limit_dbm']:g} dBm, E0 = {sc['uav']['energy_budget_j']:g} J",
             f"  {'':<28s} {'min SNR [dB]':>12s} {'min rate [bit/s/Hz]':>20s}",
             _fmt_row(f"optimised ({doc['method']})", doc["min_snr_db"], doc["min_rate_bps_hz"])]
    labels = {"flyover": "fly-over", "power_only": "power only", "trajectory_only": "trajectory only"}
    for name, b in doc["baselines"].items():
        if b["min_snr_db"] is not None:
            label = labels.get(name, name) + (" (not flyable)" if b.get("flyable") is False else "")
            lines.append(_fmt_row(label, b["min_snr_db"], b["min_rate_bps_hz"]))
    fl = doc.get("flight", {})
    if fl.get("model") == "autopilot":
        env = fl["envelope"]
        lines.append(f"  flight model autopilot: the minimum above is guaranteed at every instant along the flown "
                     f"path (arrivals up to {env['timing_margin_s']:g} s off plan, path within "
                     f"{env['position_margin_m']:.1f} m of the legs); at the slot waypoints "
                     f"{doc['min_snr_at_samples_db']:.3f} dB, {doc['min_rate_at_samples_bps_hz']:.4f} bit/s/Hz")
        lines.append(f"  legs {env['speed_min_m_s']:.1f}-{env['speed_max_m_s']:.1f} m/s (true airspeed), speed change "
                     f"<= {env['speed_change_m_s']:.2f} m/s and turn <= {env['turn_max_deg']:g} deg per waypoint, "
                     f"climb <= {env['climb_max_m_s']:g} m/s, sink <= {env['sink_max_m_s']:g} m/s")
    else:
        lines.append("  flight model paper: the seed paper's idealised double integrator, constrained at the slot "
                     "samples only (not what an autopilot flies; see 'uavplan check')")
    bind: dict[str, int] = {}
    for s in doc["slots"]:
        bind[s["binding"]] = bind.get(s["binding"], 0) + 1
    cons = doc["constraints"]
    worst = max(v for k, v in cons.items() if k not in ("tolerance", "satisfied"))
    lines += [
        f"  iterations {doc['iterations']} (best start: {doc['start']}; {len(doc['starts'])} start(s)), "
        f"solver calls {doc['solver_calls']}, solve time {doc['solve_time_s']:.3f} s "
        f"(+ baselines {doc['baselines_time_s']:.3f} s)",
        f"  throughput at the min rate: {doc['min_throughput_mbit_s']:.2f} Mbit/s; "
        f"energy used {doc['energy_used_j']:.1f} of {sc['uav']['energy_budget_j']:g} J",
        "  power limited by: " + ", ".join(f"{k} {v}/{len(doc['slots'])}" for k, v in sorted(bind.items())),
        f"  constraints: max relative violation {worst:.1e} (tolerance {cons['tolerance']:g}) — "
        + ("satisfied" if cons["satisfied"] else "VIOLATED"),
    ]
    return "\n".join(lines)


def _progress(desc: str):
    from tqdm import tqdm

    bar = tqdm(desc=desc, unit=" solve", file=sys.stderr, disable=None, leave=False)
    return bar


class StageError(UavplanError):
    """A stage after the solve (export, check) failed; the solved plan was written."""

    exit_code = 5


def _run_stage(name: str, stage: Path, fn, debug: bool):
    """Run one later stage of ``plan``; on failure remove what it wrote and return the error text."""
    before = {p.name for p in stage.iterdir()}
    try:
        return fn(), None
    except Exception as exc:  # noqa: BLE001 - a failed later stage must not lose the solved plan
        if debug:
            raise
        for p in stage.iterdir():
            if p.name not in before:
                p.unlink()
        what = str(exc) if isinstance(exc, UavplanError) else f"internal error {type(exc).__name__}: {exc}"
        return None, f"{name} failed: {what}"


def cmd_plan(args: argparse.Namespace) -> int:
    from mission_io.export import export_files, make_export
    from sim.check import write_check_outputs

    from uavplan.output import check_output_dir, staged_output
    from uavplan.optimise.planner import make_plan
    from uavplan.app.plots import plot_plan
    from uavplan.optimise.result import read_result, write_result

    scenario: Scenario = load_scenario(args.scenario) if args.scenario else PRESETS["paper"]
    check_output_dir(args.out, force=args.force)
    params = _vehicle_params(scenario, args)
    heading = _launch_heading(scenario, args)
    if args.wind:
        _wind(args)  # a bad --wind is refused before the solve
    bar = _progress("planning")
    try:
        outcome = make_plan(scenario, method=args.method, progress=bar.update, params=params)
    finally:
        bar.close()
    doc = outcome.doc
    failure = exp = check = None
    inputs = [args.scenario] if args.scenario else []
    with staged_output(args.out, force=args.force, command="plan", inputs=inputs) as stage:
        write_result(stage / "result.json", doc)
        baselines = {name: run.trajectory.pos_m for name, run in outcome.plan.baselines.items()
                     if name != "power_only"}
        plot_plan(doc, stage / "plan.png", baselines=baselines)

        def export():
            plan_data = read_result(stage / "result.json")  # export exactly what result.json says
            e = make_export(plan_data, **_export_kwargs(args), params=params, launch_heading_deg=heading)
            export_files(stage, e, plan_data, doc)
            return e

        exp, failure = _run_stage("export", stage, export, args.debug)
        if exp is not None and not args.no_check:
            def run():
                c = _run_check(exp.mission, outcome.scenario, args, exp.schedule, params=params)
                write_check_outputs(stage, c, outcome.scenario)
                return c

            check, failure = _run_stage("check", stage, run, args.debug)
        written = sorted(p.name for p in stage.iterdir())
    print(format_summary(doc))
    if outcome.scenario.ship.track_note:
        print(f"  ship track: {outcome.scenario.ship.track_note}")
    if exp is not None:
        print("\n".join(_export_summary(exp, outcome.scenario)))
    if check is not None:
        print("\n".join(_check_summary(check.doc)))
        if not check.passed:
            hint = ("plan it for the autopilot: [flight] model = \"autopilot\" (README, 'Flyable plans')"
                    if outcome.scenario.flight.model == "paper" else
                    "the reasons above name what breaks; plan with the vehicle's own parameters (--params)")
            print(f"  the written mission is NOT flyable as planned (see check.json): {hint}")
    print(f"  wrote {', '.join(str(args.out / name) for name in written)}")
    if failure is not None:
        raise StageError(f"the plan is solved and kept in {args.out / 'result.json'}, but the {failure}")
    # an autopilot-model plan promises that it flies as planned: a failed check is a failed plan (exit 3);
    # a paper-model plan is not made to be flown, its check only informs
    if check is not None and not check.passed and outcome.scenario.flight.model == "autopilot":
        print("uavplan: error: the plan's mission fails its check (reasons above); the files are kept for "
              "inspection", file=sys.stderr)
        return 3
    return 0


def _schedule_of(args: argparse.Namespace):
    """(path, rows) of ``--power-schedule``, else of the power_schedule.csv beside the mission, else (None, None)."""
    from mission_io.schedule import read_schedule

    path = args.power_schedule
    if path is None and (args.mission.parent / "power_schedule.csv").exists():
        path = args.mission.parent / "power_schedule.csv"
    return path, (read_schedule(path) if path else None)


def cmd_check(args: argparse.Namespace) -> int:
    from mission_io.vehicle_io import read_mission_file
    from sim.check import write_check_outputs

    from uavplan.output import check_output_dir, staged_output
    from uavplan.optimise.result import read_result

    if args.scenario.suffix.lower() == ".json":
        scenario = read_result(args.scenario).scenario
    else:
        scenario = load_scenario(args.scenario)
    mission = read_mission_file(args.mission)
    sched_path, schedule = _schedule_of(args)
    check_output_dir(args.out, force=args.force)
    result = _run_check(mission, scenario, args, schedule)
    inputs = [args.mission, args.scenario] + ([sched_path] if sched_path else []) + ([args.flown] if args.flown else [])
    with staged_output(args.out, force=args.force, command="check", inputs=inputs) as stage:
        write_check_outputs(stage, result, scenario)
    print(f"uavplan check {args.mission}: {result.doc['verdict']}")
    print("\n".join(_check_summary(result.doc)))
    print(f"  wrote {args.out / 'check.json'}, {args.out / 'track.csv'}, {args.out / 'check.png'}")
    return 0 if result.passed else 3


def _check_output_file(path: Path, force: bool) -> None:
    """Refuse an output file that cannot be written, before any work (the write re-checks)."""
    if path.is_dir():
        raise InputError(f"-o {path}: is a directory; give a file name")
    if path.exists() and not force:
        raise InputError(f"-o {path}: file exists; choose another name or add --force to overwrite it")
    if not path.resolve().parent.is_dir():
        raise InputError(f"-o {path}: directory {path.resolve().parent} does not exist")


def cmd_export(args: argparse.Namespace) -> int:
    import json

    from mission_io.export import make_export, render

    from uavplan.output import write_file_atomically
    from uavplan.optimise.result import read_result

    _check_output_file(args.output, args.force)
    plan_data = read_result(args.result)
    doc = json.loads(args.result.read_text(encoding="utf-8"))
    exp = make_export(plan_data, **_export_kwargs(args),
                      launch_heading_deg=_launch_heading(plan_data.scenario, args))
    write_file_atomically(args.output, render(args.format, exp, plan_data, doc), force=args.force)
    print("\n".join(_export_summary(exp, plan_data.scenario)))
    print(f"  wrote {args.output} ({args.format})")
    return 0


def cmd_upload(args: argparse.Namespace) -> int:
    from mission_io.vehicle_io import check_uploadable, read_mission_file, upload_and_verify

    from uavplan.output import dump_json

    mission = read_mission_file(args.mission)
    check_uploadable(mission, str(args.mission))
    link, settings, wait_s = _open_link(args)
    from tqdm import tqdm

    bar = tqdm(desc="upload", unit=" item", file=sys.stderr, disable=True if args.json else None, leave=False)

    def set_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    try:
        report = upload_and_verify(mission, link, settings=settings, wait_s=wait_s, target_system=args.target_system,
                                   target_component=args.target_component, progress=bar.update, on_total=set_total)
    finally:
        bar.close()
        link.close()
    if args.json:
        print(dump_json(report), file=args.stdout)
    else:
        t = report["target"]
        print(f"uploaded {report['items']} items to system {t['system']}/{t['component']} ({t['flavour']}) in "
              f"{report['upload_s']:.2f} s ({report['items_per_s']} items/s, {report['resends']} resends, "
              f"{report['restarts']} restarts); "
              + ("the vehicle's final ACK was lost; " if report["final_ack_lost"] else "acknowledged and ")
              + f"verified by read-back (items {report['compared_from_seq']}..{report['items'] - 1})")
    return 0


def _scenario_or_result(path: Path):
    from uavplan.optimise.result import read_result

    return read_result(path).scenario if path.suffix.lower() == ".json" else load_scenario(path)


def _parse_home(text: str) -> tuple[float, float, float]:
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


def cmd_sim_vehicle(args: argparse.Namespace) -> int:
    from uavplan.frames import LocalFrame
    from sim.vehicle import SITL_HOME, SimVehicle

    from uavplan.model.vehicle import AutopilotParams, load_param_file, parse_param_overrides

    home = SITL_HOME
    if args.scenario is not None:
        sc = _scenario_or_result(args.scenario)
        params = _vehicle_params(sc, args)
        frame = LocalFrame(sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_amsl_m)
        home = tuple(float(v) for v in frame.local_to_geodetic(*sc.launch_site_m))
    else:
        from dataclasses import replace

        merged = {**(load_param_file(args.params) if args.params else {}), **parse_param_overrides(args.param)}
        params = replace(AutopilotParams(), **merged) if merged else AutopilotParams()
    if args.home:
        home = _parse_home(args.home)
    heading = args.launch_heading if args.launch_heading is not None else 0.0
    say = (lambda text: None) if args.quiet else (lambda text: print(f"sim-vehicle: {text}", flush=True))
    vehicle = SimVehicle(args.connect, params, home=home, speedup=args.speedup, wind_en_m_s=_wind(args),
                         launch_heading_deg=heading, system_id=args.system_id, telemetry_hz=args.telemetry_hz, log=say)
    say(f"ArduPlane-like vehicle {args.system_id} on {vehicle.endpoint.url}, home {home[0]:.6f},{home[1]:.6f} "
        f"{home[2]:.1f} m AMSL, x{args.speedup:g}; Ctrl-C stops")
    import threading

    if not args.quiet:
        def status() -> None:
            while not vehicle._stop:
                time.sleep(5.0)
                print(f"sim-vehicle: {vehicle.state_text()}", flush=True)

        threading.Thread(target=status, daemon=True).start()
    try:
        vehicle.run(duration_s=args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        vehicle.stop()
    return 0


def _parse_utc_option(name: str, text: str | None) -> float | None:
    if text is None:
        return None
    from uavplan.voyage.ais import parse_utc

    return parse_utc(text, name)


def cmd_fly(args: argparse.Namespace) -> int:
    from mission_io.transfer import compare_missions, download_mission
    from mission_io.vehicle_io import check_uploadable, read_mission_file, upload_and_verify
    from sim.monitor import FlightMonitor, FlyOptions

    from uavplan.output import check_output_dir, dump_json, staged_output

    scenario = _scenario_or_result(args.scenario)
    mission = read_mission_file(args.mission)
    check_uploadable(mission, str(args.mission))
    sched_path, schedule = _schedule_of(args)
    if args.launch_utc and args.start_utc:
        raise InputError("--launch-utc and --start-utc: give one of them (the other follows from the plan's lead)")
    if args.arm_late_s and not args.arm:
        raise InputError("--arm-late-s needs --arm (without it the pilot chooses the launch)")
    if args.on_time and schedule is None:
        raise InputError("--on-time needs the plan's waypoint times: give --power-schedule (the plan's "
                         "power_schedule.csv), or put it beside the mission")
    options = FlyOptions(arm=args.arm, on_time=args.on_time, launch_utc_s=_parse_utc_option("--launch-utc", args.launch_utc),
                         start_utc_s=_parse_utc_option("--start-utc", args.start_utc), arm_late_s=args.arm_late_s,
                         link_lost_s=args.link_lost, max_wall_s=args.max_time, arm_timeout_s=args.arm_timeout,
                         launch_heading_deg=_launch_heading(scenario, args))
    params = _vehicle_params(scenario, args)
    from uavplan.frames import LocalFrame
    from uavplan.arduplane.flight import mission_points_local
    from sim.check import match_inputs

    for note in match_inputs(mission, scenario, schedule):      # mismatches raise (exit 2)
        print(f"note: {note}", file=sys.stderr)
    mission_points_local(mission, LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg,
                                             scenario.origin.alt_amsl_m))
    check_output_dir(args.out, force=args.force)
    link, settings, wait_s = _open_link(args)
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if args.json else \
        (lambda text: print(text, flush=True))
    try:
        if args.no_upload:
            target = link.wait_autopilot(timeout_s=wait_s, target_system=args.target_system,
                                         target_component=args.target_component)
            items = mission.wire_items()
            got = download_mission(link, target, settings=settings)
            diffs = compare_missions(items, got, skip_first=(target.flavour or mission.autopilot) == "ardupilot")
            if diffs:
                raise UploadError(f"{link.url}: the vehicle's mission differs from {args.mission}: {diffs[0]}; "
                                  "upload it (drop --no-upload)")
            say(f"the vehicle's mission matches {args.mission} ({len(items)} items, read back)")
        else:
            report = upload_and_verify(mission, link, settings=settings, wait_s=wait_s,
                                       target_system=args.target_system, target_component=args.target_component)
            t = report["target"]
            target = link.wait_autopilot(timeout_s=wait_s, target_system=t["system"], target_component=t["component"])
            say(f"uploaded {report['items']} items to system {t['system']}/{t['component']}, verified by read-back")
        monitor = FlightMonitor(mission, scenario, params, schedule, link, target, options, say=say)
        try:
            doc = monitor.run()
        except KeyboardInterrupt:
            doc = monitor.report(0.0 if monitor.t_arm_s is None else monitor.t_arm_s - (monitor.t_launch_s or 0.0))
            doc["status"] = "interrupted"
    finally:
        link.close()
    inputs = [args.mission, args.scenario] + ([sched_path] if sched_path else [])
    with staged_output(args.out, force=args.force, command="fly", inputs=inputs) as stage:
        monitor.write_log(stage)
        from sim.monitor import plot_fly

        plot_fly(stage / "fly.png", monitor)
    if args.json:
        print(dump_json(doc), file=args.stdout)
    else:
        worst = doc["max_abs_error_s"]
        print(f"uavplan fly {args.mission}: {doc['reached']}/{doc['timed_waypoints']} timed waypoints reached; "
              f"worst arrival error {worst if worst is None else f'{worst:.1f} s'}"
              + ("" if doc["max_abs_error_from_4th_s"] is None else
                 f", from the 4th on {doc['max_abs_error_from_4th_s']:.1f} s")
              + f"; {len(doc['speed_commands'])} airspeed commands")
        print(f"  wrote {args.out / 'fly.csv'}, {args.out / 'fly.json'}, {args.out / 'fly.png'}")
    return 0


def cmd_download(args: argparse.Namespace) -> int:
    from mission_io.qgc_plan import write_plan
    from mission_io.vehicle_io import download_to_mission
    from mission_io.wpl import write_wpl

    from uavplan.output import dump_json, write_file_atomically

    _check_output_file(args.output, args.force)
    fmt = args.format or ("plan" if args.output.suffix.lower() == ".plan" else "wpl")
    link, settings, wait_s = _open_link(args)
    try:
        mission, info = download_to_mission(link, settings=settings, wait_s=wait_s, target_system=args.target_system,
                                            target_component=args.target_component)
    finally:
        link.close()
    text = write_plan(mission) if fmt == "plan" else write_wpl(mission)
    write_file_atomically(args.output, text, force=args.force)
    info["output"] = str(args.output)
    if args.json:
        print(dump_json(info), file=args.stdout)
    else:
        print(f"downloaded {info['items']} items from system {info['target']['system']} ({info['target']['flavour']}) "
              f"into {args.output} ({fmt})")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from uavplan.app.sweep import load_sweep, run_sweep

    spec = load_sweep(args.sweep)
    bar = tqdm(desc=f"sweep {spec.name}", unit=" plan", file=sys.stderr, disable=None)

    def set_total(n: int) -> None:
        bar.total = n
        bar.refresh()

    try:
        res = run_sweep(spec, args.out, workers=args.workers, scheduler=args.scheduler, progress=bar.update,
                        on_total=set_total)
    finally:
        bar.close()
    print(f"sweep {spec.name}: {res['tasks']} plans ({res['computed']} computed, {res['reused']} reused) in "
          f"{res['wall_s']:.1f} s; wrote {res['results']} and {res['timings']}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from uavplan.app.reproduce import FIGURES, reproduce

    figures = [f.strip() for f in args.figures.split(",") if f.strip()]
    unknown = [f for f in figures if f not in FIGURES]
    if not figures:
        raise InputError(f"--figures {args.figures!r}: name at least one of {','.join(FIGURES)}")
    if unknown:
        raise InputError(f"--figures {','.join(unknown)}: unknown; choose from {','.join(FIGURES)}")
    bars: dict[str, Any] = {}

    def progress(name: str, done: int, total: int) -> None:
        if name not in bars:
            bars[name] = tqdm(total=total, desc=name, unit=" plan", file=sys.stderr, disable=None)
        bar = bars[name]
        bar.n = done
        bar.refresh()

    t0 = __import__("time").perf_counter()
    try:
        summary = reproduce(args.out, figures=figures, quick=args.quick, monte_carlo_rounds=args.monte_carlo,
                            workers=args.workers, scheduler=args.scheduler, progress=progress)
    finally:
        for bar in bars.values():
            bar.close()
    for name in figures:
        info = summary.get(name + "_sweep")
        extra = f" ({info['computed']} plans computed, {info['reused']} reused)" if info else ""
        print(f"  {name}: {args.out / (name + '.png')}, {args.out / (name + '.csv')}{extra}")
    print(f"reproduce: {len(figures)} figure(s) in {__import__('time').perf_counter() - t0:.1f} s")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from uavplan.app.bench import run_all

    print(run_all(quick=args.quick, progress=lambda s: print(s, file=sys.stderr)))
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    sys.stdout.write(scenario_to_toml(PRESETS[args.preset], title=f"uavplan scenario — preset '{args.preset}'"))
    return 0


COMMANDS = {"plan": cmd_plan, "check": cmd_check, "export": cmd_export, "upload": cmd_upload, "fly": cmd_fly,
            "sim-vehicle": cmd_sim_vehicle,
            "download": cmd_download, "sweep": cmd_sweep, "reproduce": cmd_reproduce, "bench": cmd_bench,
            "scenario": cmd_scenario}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI.  Every failure is one line on stderr and an exit code (docs/ERRORS.md); with
    ``--json``, stdout carries exactly one JSON object (anything else printed goes to stderr)."""
    import contextlib

    parser = build_parser()
    args = parser.parse_args(argv)
    args.stdout = sys.stdout
    quiet = contextlib.redirect_stdout(sys.stderr) if getattr(args, "json", False) else contextlib.nullcontext()
    try:
        with quiet:
            return COMMANDS[args.command](args)
    except UavplanError as exc:
        if args.debug:
            raise
        return _fail(args, str(exc), exc.exit_code)
    except KeyboardInterrupt:
        print("uavplan: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
    except MemoryError:
        if args.debug:
            raise
        return _fail(args, "out of memory; reduce the problem (fewer slots, points or rounds)", 1)
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if args.debug:
            raise
        return _fail(args, f"internal error {type(exc).__name__}: {exc} — a bug in uavplan; rerun with --debug "
                     "for the traceback and report it", 1)


def _fail(args, message: str, code: int) -> int:
    message = " ".join(message.split()) if "\n" in message else message
    if getattr(args, "json", False):
        from uavplan.output import dump_json

        print(dump_json({"status": "error", "error": message, "exit_code": code}), file=args.stdout)
    print(f"uavplan: error: {message}", file=sys.stderr)
    return code
