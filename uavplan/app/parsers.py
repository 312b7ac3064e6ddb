"""The command line's grammar: every command's options, their types and ranges (argparse; bad values are one line
naming the option, exit 2).  Parsing only: :mod:`uavplan.app.cli` dispatches."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from uavplan.model.scenario import PRESETS

__all__ = ["build_parser", "SPEED", "HEADING", "WORKERS"]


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


SPEED = _number(0.0, 150.0, lo_open=True, unit="m/s")

HEADING = _number(-360.0, 360.0, unit="degrees")

WORKERS = _number(1, 1024, integer=True)


def build_parser(version_action: type[argparse.Action]) -> argparse.ArgumentParser:
    """The whole command line; ``--version`` answered by ``version_action``."""
    parser = _Parser(prog="uavplan", description="Communication-aware trajectory and power planning "
                     "for fixed-wing UAVs relaying broadband to ships.")
    parser.add_argument("--version", action=version_action)
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_plan(sub)
    _add_check(sub)
    _add_export(sub)
    _add_upload(sub)
    _add_fly(sub)
    _add_sim_vehicle(sub)
    _add_download(sub)
    _add_wind(sub)
    _add_weather(sub)
    _add_sweep(sub)
    _add_campaign(sub)
    _add_reproduce(sub)
    _add_bench(sub)
    _add_scenario(sub)
    return parser


def _plots_option(p, what: str) -> None:
    p.add_argument("--plots", choices=("background", "wait", "none"), default="background", help=f"{what}, the "
                   "command's exit not waiting for them (default); drawn before it exits (wait); not drawn")


def _add_plan(sub) -> None:
    p = sub.add_parser("plan", help="optimise trajectory and power for a scenario")
    p.add_argument("scenario", nargs="?", type=_path, help="scenario TOML (default: the embedded paper preset)")
    p.add_argument("--out", type=_path, default=Path("uavplan-out"), help="output directory (default: %(default)s)")
    p.add_argument("--method", choices=("fast", "paper"), help="override [solver] method")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")
    p.add_argument("--no-check", action="store_true", help="do not fly the exported mission in the simulator")
    _plots_option(p, "plan.png and check.png: drawn in the background after the other files are written")
    p.add_argument("--wind-from", metavar="URL", help="plan for the wind a flying vehicle estimates (its WIND "
                   "message, e.g. udpin:127.0.0.1:14550): a constant wind instead of the scenario's [weather] wind")
    p.add_argument("--wind-duration", type=_number(1.0, 600.0, unit="s"), default=10.0, metavar="S",
                   help="with --wind-from: average the vehicle's estimate over S seconds (default: %(default)s)")
    _export_options(p)
    _check_options(p)


def _add_check(sub) -> None:
    p = sub.add_parser("check", help="fly a mission in the fixed-wing simulator; PASS/FAIL with reasons")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints; or a campaign's campaign.json "
                                               "(every sortie flown, the handovers judged)")
    p.add_argument("--scenario", type=_path,
                   help="the scenario TOML the mission was planned for (or its result.json); not for a campaign")
    p.add_argument("--shared-link", action="store_true",
                   help="a campaign: every vehicle on the one --connect udpin:HOST:PORT (one radio or UDP port for the "
                        "fleet, as QGroundControl and MAVProxy run), told apart by system id (campaign.json's)")
    p.add_argument("--power-schedule", type=_path, metavar="CSV",
                   help="power_schedule.csv (default: the one beside the mission, if any)")
    p.add_argument("--flown", type=_path, metavar="LOG",
                   help="judge a recorded flight instead of simulating one: fly.csv written by 'uavplan fly', a "
                   "telemetry log (.tlog, as QGroundControl and MAVProxy record) or a dataflash log (.bin)")
    p.add_argument("--launch-utc", metavar="ISO", help="with a .tlog/.bin: the planned launch in UTC (default: the "
                   "arming in the log)")
    p.add_argument("--start-utc", metavar="ISO", help="with a .tlog/.bin: the planned service start in UTC instead")
    p.add_argument("--out", type=_path, default=Path("uavplan-check"), help="output directory (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory")
    _check_options(p)


def _add_export(sub) -> None:
    p = sub.add_parser("export", help="write a plan's mission in one format")
    p.add_argument("result", type=_path, help="result.json written by 'uavplan plan'")
    p.add_argument("--format", required=True, choices=("plan", "wpl", "geojson", "kml", "csv"))
    p.add_argument("-o", "--output", required=True, type=_path, help="output file")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    p.add_argument("--launch-heading", type=HEADING, metavar="DEG",
                   help="heading of the aircraft at arming, for the launch lead (default: [flight] launch_heading_deg)")
    _export_options(p)


def _add_upload(sub) -> None:
    p = sub.add_parser("upload", help="upload a mission to an autopilot over MAVLink and verify it by read-back")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints; or a campaign's campaign.json: "
                   "each vehicle's first sortie onto it, by its system id (--connect URL1,URL2,... or one URL whose "
                   "port counts up)")
    p.add_argument("--sortie", type=_number(1, 10000, integer=True), metavar="N",
                   help="with a campaign.json: upload sortie N only, to its vehicle")
    p.add_argument("--shared-link", action="store_true",
                   help="with a campaign.json: every vehicle on the one --connect udpin:HOST:PORT, told apart by "
                        "system id (campaign.json's)")
    p.add_argument("--scenario", type=_path, help="the scenario or result.json the mission was planned for: its "
                   "vehicle parameters are checked against the vehicle's (default: a result.json beside the mission)")
    p.add_argument("--force", action="store_true", help="upload even when the vehicle's parameters differ from the "
                   "plan's or it would refuse the mission's airspeed commands")
    _link_options(p)


def _add_fly(sub) -> None:
    p = sub.add_parser("fly", help="upload a mission (verified), follow the flight on the plan's clock; --on-time "
                                   "keeps the slot waypoints on time by commanding the airspeed")
    p.add_argument("mission", type=_path, help="mission.plan or mission.waypoints; or a campaign's campaign.json "
                                               "(every sortie on its vehicle: --connect URL1,URL2,... or one URL whose "
                                               "port counts up)")
    p.add_argument("--scenario", type=_path,
                   help="the scenario TOML the mission was planned for (or its result.json); not for a campaign")
    p.add_argument("--shared-link", action="store_true",
                   help="a campaign: every vehicle on the one --connect udpin:HOST:PORT (one radio or UDP port for the "
                        "fleet, as QGroundControl and MAVProxy run), told apart by system id (campaign.json's)")
    p.add_argument("--power-schedule", type=_path, metavar="CSV", help="power_schedule.csv: the planned waypoint "
                   "times and power (default: the one beside the mission)")
    p.add_argument("--spares", type=_number(0, 64, integer=True), default=0, metavar="N", help="a campaign: N spare "
                   "vehicles after its own (the next URLs or ports, system ids after the fleet's) for a failed sortie")
    p.add_argument("--out", type=_path, default=Path("uavplan-fly"), help="output directory (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="write into a non-empty output directory, and fly even "
                   "when the vehicle's parameters differ from the plan's")
    p.add_argument("--arm", action="store_true", help="set AUTO and arm at the planned launch (SITL, tests); "
                   "without it the pilot arms in AUTO and the launch time is taken from the arming")
    p.add_argument("--on-time", action="store_true", help="keep the timed waypoints on time with DO_CHANGE_SPEED "
                   "inside the airframe's range")
    p.add_argument("--launch-utc", metavar="ISO",
                   help="the planned launch, e.g. 2026-06-01T11:52:30Z (default: the arming)")
    p.add_argument("--start-utc", metavar="ISO", help="the planned service start instead (launch = start - lead)")
    p.add_argument("--arm-late-s", type=_number(0.0, 3600.0, unit="s"), default=0.0, metavar="S",
                   help="with --arm: arm S seconds after the planned launch (rehearse a late launch)")
    p.add_argument("--no-upload", action="store_true", help="the vehicle has the mission already: read it back and "
                   "compare instead of uploading")
    p.add_argument("--arm-timeout", type=_number(0.0, 3600.0, unit="s"), default=120.0, metavar="S",
                   help="with --arm: keep retrying while the vehicle refuses (pre-arm checks) for S seconds of its "
                        "clock (default: %(default)s)")
    p.add_argument("--link-lost", type=_number(0.5, 600.0, unit="s"), default=5.0, metavar="S",
                   help="silence reported as a lost link (default: %(default)s s)")
    p.add_argument("--max-time", type=_number(1.0, 86400.0, unit="s"), default=6 * 3600.0, metavar="S",
                   help="stop monitoring after S seconds of wall time (default: 6 h)")
    p.add_argument("--stop-at-mission-s", type=_number(-86400.0, 86400.0, unit="s"), metavar="S",
                   help="stop following the flight at mission time S: seconds from the planned service start on the "
                        "vehicle's clock (a sped-up or lock-stepped simulator's seconds, not the wall's); the vehicle "
                        "flies on")
    p.add_argument("--bingo-rtl", action="store_true", help="command RTL at the bingo point: the last moment from "
                   "which the vehicle still reaches home with its battery reserve in the forecast wind (without it, "
                   "fly only warns)")
    p.add_argument("--until", choices=("service", "home", "disarm"), default="service",
                   help="stop following the flight 10 s after the last timed waypoint (service, the default; or when "
                        "it comes home in RTL before it), when it is home in RTL (home), or when it disarms")
    a = p.add_argument_group("live ship (AIS)")
    a.add_argument("--ais", metavar="SOURCE", help="follow the served ship live: udp://HOST:PORT (udp://:PORT "
                   "listens on every interface), tcp://HOST:PORT, a serial device (/dev/ttyUSB0, serial:///dev/ttyUSB0"
                   "?baud=38400) or an NMEA file replayed on the flight's clock; the ship against the plan's forecast "
                   "is logged and a departure from what the plan tolerates is said, with the re-plan's guarantee")
    a.add_argument("--mmsi", type=_number(1, 999_999_999, integer=True), metavar="N",
                   help="the served ship's MMSI in the AIS feed (default: the scenario's [ship] mmsi)")
    a.add_argument("--replan", action="store_true", help="with --ais: when the ship leaves what the plan tolerates, "
                   "re-plan the rest of the service and upload it while the vehicle flies AUTO (verified by read-back; "
                   "without it fly only advises)")
    g = p.add_argument_group("vehicle model")
    g.add_argument("--params", type=_path, metavar="FILE", help="the vehicle's parameters (.parm or Mission Planner)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override one parameter")
    g.add_argument("--launch-heading", type=HEADING, metavar="DEG", help="heading at arming (default: [flight])")
    _link_options(p)


def _add_sim_vehicle(sub) -> None:
    p = sub.add_parser("sim-vehicle", help="serve the fixed-wing simulator as a MAVLink vehicle (an ArduPlane "
                                           "SITL stand-in for ground stations, MAVSDK and 'uavplan fly')")
    p.add_argument("--connect", default="udpout:127.0.0.1:14550", metavar="URL",
                   help="udpout:HOST:PORT (send to a ground station, SITL's default: %(default)s), udpin:HOST:PORT "
                        "(listen) or tcp:HOST:PORT (listen, like SITL's tcp:5760)")
    p.add_argument("--speedup", type=_number(0.01, 1000.0), default=1.0, metavar="N",
                   help="simulated seconds per wall second (default: %(default)s)")
    p.add_argument("--lockstep", action="store_true",
                   help="hold the simulated clock within 0.2 s of the ground station's TIMESYNC answers (uavplan fly "
                        "answers; MAVSDK as a ground station does not): at the start it waits for one, a ground "
                        "station that does not answer leaves the clock free (--lockstep-patience); a closed loop "
                        "flies the same on a loaded machine, --speedup is then the fastest it runs")
    p.add_argument("--lockstep-patience", type=_number(0.1, 3600.0, unit="s"), default=3.0, metavar="S",
                   help="with --lockstep: wall seconds the clock waits for the ground station's first answer, and for "
                        "its next one, before it runs free (default: %(default)s; a ground station that computes "
                        "for longer — a re-plan on a loaded machine — needs more)")
    p.add_argument("--scenario", type=_path, help="take the vehicle (speed band, [flight] params) and the home "
                   "(the launch site) from a scenario TOML or result.json")
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home: latitude, longitude [deg], altitude AMSL [m] "
                   "(default: the scenario's launch site, else ArduPilot SITL's -35.363262,149.165237,584)")
    p.add_argument("--params", type=_path, metavar="FILE", help="the vehicle's parameters (.parm or Mission Planner)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="override one parameter")
    p.add_argument("--wind", type=str, metavar="E,N", help="constant wind towards east,north [m/s] (default: the "
                   "scenario's [weather], else still air)")
    p.add_argument("--wind-error", type=str, metavar="E,N", help="the scenario's [weather] plus this wind [m/s]")
    p.add_argument("--launch-heading", type=HEADING, metavar="DEG", help="heading on the runway (default: 0, north)")
    p.add_argument("--system-id", type=_number(1, 255, integer=True), default=1, metavar="ID")
    p.add_argument("--count", type=_number(1, 64, integer=True), default=1, metavar="N",
                   help="N vehicles in this process (a fleet): vehicle k has system id --system-id + k and its own "
                        "link, --connect's port + k (default: %(default)s)")
    p.add_argument("--battery-drain", type=_number(0.1, 10.0), default=1.0, metavar="X",
                   help="the battery draws X times the energy model's current (default: %(default)s; 1.3 = a battery "
                        "that drains 30 %% faster than planned, to try fly's warnings and --bingo-rtl)")
    p.add_argument("--telemetry-hz", type=_number(0.2, 50.0, unit="Hz"), default=1.0, metavar="HZ",
                   help="every telemetry stream's rate in simulated time until a ground station asks for another "
                        "(default: %(default)s, ArduPlane's SRn_ defaults)")
    p.add_argument("--duration", type=_number(0.1, 86400.0, lo_open=True, unit="s"), metavar="S",
                   help="stop after S seconds of wall time (default: until interrupted)")
    p.add_argument("--prearm-fail", metavar="TEXT", help="refuse every arming with 'PreArm: TEXT', as ArduPlane does "
                   "while a pre-arm check fails (a fault to try a campaign's replacement on)")
    p.add_argument("--quiet", action="store_true", help="no status lines")


def _add_download(sub) -> None:
    p = sub.add_parser("download", help="download an autopilot's mission into a file")
    p.add_argument("-o", "--output", required=True, type=_path, help="output file (.plan, else QGC WPL 110)")
    p.add_argument("--format", choices=("plan", "wpl"), help="file format (default: from the file name)")
    p.add_argument("--force", action="store_true", help="overwrite an existing output file")
    _link_options(p)


def _add_wind(sub) -> None:
    p = sub.add_parser("wind", help="read a vehicle's own wind estimate (ArduPilot's WIND message)")
    p.add_argument("--duration", type=_number(1.0, 600.0, unit="s"), default=10.0, metavar="S",
                   help="average the estimate over S seconds (default: %(default)s)")
    _link_options(p)


def _add_weather(sub) -> None:
    p = sub.add_parser("weather", help="fetch the newest forecast for a scenario (ECMWF open data, GRIB2)")
    ws = p.add_subparsers(dest="weather_command", required=True, parser_class=_Parser)
    f = ws.add_parser("fetch", help="download the newest ECMWF IFS forecast covering the scenario's area, window and "
                      "altitude band, cut to them, as a GRIB2 file for [weather] grib2")
    f.add_argument("scenario", type=_path, help="scenario TOML (its [time] start_utc and slots are the window)")
    f.add_argument("-o", "--out", type=_path, help="the GRIB2 file to write (default: <scenario>.grib2 beside it)")
    f.add_argument("--source", choices=("ecmwf", "gfs"), default="ecmwf",
                   help="ECMWF's IFS open data (the default) or NOAA's GFS")
    f.add_argument("--mirror", metavar="URL", help="a copy of the source in its layout (data.ecmwf.int/forecasts; "
                   "for GFS noaa-gfs-bdp-pds.s3.amazonaws.com or NOMADS)")
    f.add_argument("--force", action="store_true", help="replace an existing output file")


def _add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="run a grid / random-scene sweep of plans (resumable, parallel)")
    p.add_argument("sweep", type=_path, help="sweep TOML (see 'uavplan.app.sweep')")
    p.add_argument("--out", type=_path, required=True, help="output directory; re-running resumes it")
    p.add_argument("--workers", type=WORKERS, help="local worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (uavplan[dask])")


def _add_campaign(sub) -> None:
    p = sub.add_parser("campaign", help="a fleet relieving each other over the whole [time] window: sorties "
                                        "planned, checked and scheduled (resumable, parallel)")
    p.add_argument("scenario", type=_path, help="scenario TOML; its [time] is the whole window, [fleet] the vehicles")
    p.add_argument("--out", type=_path, default=Path("uavplan-campaign"),
                   help="output directory (default: %(default)s); an interrupted run resumes from its staging")
    p.add_argument("--params", type=_path, metavar="FILE", help="every vehicle's parameters (.parm or Mission "
                   "Planner; default: the scenario's [flight] params / params_file)")
    p.add_argument("--workers", type=WORKERS, help="sorties planned side by side (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="plan the sorties on a Dask distributed scheduler "
                   "(uavplan[dask]); each sortie's files come back to --out")
    p.add_argument("--no-check", action="store_true", help="do not fly the sorties in the simulator")
    p.add_argument("--force", action="store_true", help="replace what an earlier campaign wrote in --out")
    _plots_option(p, "each sortie's plan.png and check.png: drawn in the background once the campaign is written")
    p.add_argument("--cuts-from", type=_path, metavar="CAMPAIGN_JSON", help="the rest of an earlier campaign "
                   "re-planned on its cuts (its campaign.json; unchanged sorties reused; the window may start later)")


def _add_reproduce(sub) -> None:
    p = sub.add_parser("reproduce", help="regenerate the seed paper's Figs. 3-8 (PNG + CSV)")
    p.add_argument("--out", type=_path, required=True, help="output directory; re-running reuses finished points")
    p.add_argument("--figures", default=",".join(("fig3", "fig4", "fig5", "fig6", "fig7", "fig8")),
                   help="comma-separated subset of fig3..fig8 (default: all)")
    p.add_argument("--quick", action="store_true", help="fewer random scenes for fig8 (10 instead of 100)")
    p.add_argument("--monte-carlo", type=_number(1, 10_000_000, integer=True), nargs="?", const=1000, default=0,
                   metavar="ROUNDS",
                   help="also estimate the min rate by Monte Carlo (default 1000 rounds, as the paper)")
    p.add_argument("--workers", type=WORKERS, help="local worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed scheduler (uavplan[dask])")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmark solvers, the ergodic-rate evaluator and the simulator")
    p.add_argument("--quick", action="store_true", help="T = 10 and 100 only, one repeat")


def _add_scenario(sub) -> None:
    p = sub.add_parser("scenario", help="print a complete, commented scenario TOML")
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper")


def _check_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("simulator check")
    g.add_argument("--params", type=_path, metavar="FILE",
                   help="the vehicle's parameters: ArduPilot .parm (NAME VALUE) or Mission Planner (NAME,VALUE)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (ArduPilot name), e.g. --param ROLL_LIMIT_DEG=35; repeatable")
    g.add_argument("--wind", type=str, metavar="E,N", help="fly in this constant wind (towards east,north [m/s]) "
                   "instead of the scenario's [weather], e.g. --wind 3,2 (a negative east: --wind=-3,2)")
    g.add_argument("--wind-error", type=str, metavar="E,N", help="fly in the scenario's [weather] plus this wind "
                   "[m/s]: the forecast off by that much")
    g.add_argument("--rate-tolerance", type=_number(0.0, 100.0, unit="bit/s/Hz"), default=0.05, metavar="BPS_HZ",
                   help="allowed shortfall of the flown min rate vs the planned min (default: %(default)s)")
    g.add_argument("--timing-tolerance", type=_number(0.0, 3600.0, lo_open=True, unit="s"), metavar="S",
                   help="allowed waypoint arrival error (default: the scenario's [flight] timing_margin_s, "
                        "else max(5 s, 10%% of a slot))")
    g.add_argument("--launch-heading", type=HEADING, metavar="DEG",
                   help="heading of the aircraft at arming (default: [flight] launch_heading_deg, 0 = north)")


def _link_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("MAVLink link")
    g.add_argument("--connect", required=True, metavar="URL",
                   help="udpin:HOST:PORT (the vehicle connects to us, as ArduPilot SITL), udpout:HOST:PORT "
                        "(the vehicle listens), tcp:HOST:PORT or a serial device")
    g.add_argument("--target-system", type=_number(1, 255, integer=True), metavar="ID",
                   help="autopilot system id (default: the first heard)")
    g.add_argument("--target-component", type=_number(0, 255, integer=True), metavar="ID",
                   help="autopilot component id")
    g.add_argument("--timeout", type=_number(0.0, 60.0, lo_open=True, unit="s"), default=1.5, metavar="S",
                   help="silence before a resend (default: %(default)s s)")
    g.add_argument("--retries", type=_number(0, 1000, integer=True), default=5,
                   help="resends in a row before giving up (default: %(default)s)")
    g.add_argument("--wait", type=_number(0.0, 3600.0, lo_open=True, unit="s"), metavar="S",
                   help="how long to wait for the autopilot's heartbeat (default: timeout x (retries + 1))")
    g.add_argument("--signing-key-file", type=_path, metavar="FILE",
                   help="MAVLink 2 signing key: 32 raw bytes, 64 hex digits or a passphrase (never printed)")
    g.add_argument("--sign", action="store_true", help="sign outgoing messages (needs --signing-key-file)")
    g.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def _export_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("mission export")
    g.add_argument("--autopilot", dest="flavour", choices=("ardupilot", "px4"), default="ardupilot",
                   help="ArduPilot keeps home at seq 0; PX4 has no home item (default: %(default)s)")
    g.add_argument("--frame", choices=("relative", "amsl"), default="relative",
                   help="waypoint altitudes relative to home or above mean sea level (default: %(default)s)")
    g.add_argument("--airspeed-min", type=SPEED, metavar="M_S",
                   help="vehicle AIRSPEED_MIN [m/s] (default: [uav] speed_min_m_s)")
    g.add_argument("--airspeed-max", type=SPEED, metavar="M_S",
                   help="vehicle AIRSPEED_MAX [m/s] (default: [uav] speed_max_m_s)")
    g.add_argument("--transit-speed", type=SPEED, metavar="M_S",
                   help="airspeed from takeoff to the first slot (default: middle of the airspeed range)")
    g.add_argument("--takeoff-alt", type=_number(0.0, 10_000.0, lo_open=True, unit="m"), metavar="M",
                   help="NAV_TAKEOFF height above home (default: 100)")
    g.add_argument("--speed-policy", choices=("refuse", "clamp"), default="refuse",
                   help="a leg speed outside the airspeed range: refuse the export or clamp it (default: %(default)s)")
    g.add_argument("--reduce-tolerance-m", type=_number(0.0, 100_000.0, lo_open=True, unit="m"), metavar="M",
                   help="drop slot waypoints while the timed path stays within M metres of the plan")
    g.add_argument("--speed-lead", type=_number(0.0, 60.0, unit="s"), metavar="S",
                   help="lead the speed commands by the autopilot's speed-loop time constant (ArduPlane: about "
                        "TECS_TIME_CONST, 5 s); default 0 = command the leg-average speeds")
