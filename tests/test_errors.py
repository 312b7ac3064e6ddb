"""docs/ERRORS.md, executed: every error it lists with an ID is produced here by the real CLI
(``uavplan.app.cli.main``) from the inputs the case names, with the documented exit code, one line on
stderr that contains the documented fragment, no traceback, and nothing written.

The IDs in docs/ERRORS.md and the cases below are the same set (checked), so neither can drift.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from uavplan.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
PLAN_WPL = ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t35.2505\t-75.5288\t0\t1\n"
            "1\t0\t3\t22\t15\t0\t0\t0\t35.2505\t-75.5288\t100\t1\n"
            "2\t0\t3\t16\t0\t0\t0\t0\t35.2605\t-75.5188\t2700\t1\n")
SCHEDULE = "t_s,seq,power_w,power_dbm\n0.0,2,1.0,30.0\n"
AIS_CSV = ("MMSI,BaseDateTime,LAT,LON,SOG,COG\n" + "".join(
    f"367000001,2026-06-01T12:{m:02d}:00,35.30,{-75.0 + 0.002 * m:.4f},10.0,90.0\n" for m in range(0, 21, 5)))
AIS_TOML = ('[time]\nstart_utc = "2026-06-01T12:00:00Z"\nslots = 10\nslot_s = 60.0\n'
            '[ship]\nais = "a.csv"\nmmsi = 367000001\n')
LINK = ["--connect", "udpout:127.0.0.1:9"]

# id: (argv, files {name: text | bytes | "@result" | "@mission" | "@schedule" | "@dir"}, exit code, fragment)
CASES = {
    # ---- exit 2: options
    "E201": (["plan", "--bogus"], {}, 2, "unrecognized arguments: --bogus"),
    "E202": (["plan", "--takeoff-alt", "1e6"], {}, 2, "argument --takeoff-alt: 1e6: must be in (0, 10000] m"),
    "E203": (["plan", "--timing-tolerance", "abc"], {}, 2, "argument --timing-tolerance: 'abc' is not a number"),
    "E204": (["check", "m.waypoints", "--scenario", "s.toml", "--launch-heading", "inf"], {}, 2,
             "argument --launch-heading: 'inf': must be a finite number"),
    "E205": (["plan", "--wind", "3"], {}, 2, "--wind '3': expected E,N in m/s"),
    "E206": (["plan", "--wind", "150,0"], {}, 2, "at most 100 m/s"),
    "E207": (["reproduce", "--out", "o", "--figures", "fig9"], {}, 2, "--figures fig9: unknown; choose from"),
    "E208": (["check", "m.waypoints", "--scenario", "s.toml", "--param", "ROLL"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--param 'ROLL': expected NAME=VALUE"),
    "E209": (["check", "m.waypoints", "--scenario", "s.toml", "--param", "ROLL_LIMT_DEG=30"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "did you mean ROLL_LIMIT_DEG?"),
    "E210": (["check", "m.waypoints", "--scenario", "s.toml", "--param", "NAVL1_PERIOD=0"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "parameter NAVL1_PERIOD = 0.0: must be within [1, 100]"),
    "E211": (["upload", "m.waypoints", *LINK, "--sign"], {"m.waypoints": PLAN_WPL}, 2,
             "--sign needs --signing-key-file"),
    "E212": (["upload", "m.waypoints", *LINK, "--signing-key-file", "key"], {"m.waypoints": PLAN_WPL, "key": ""}, 2,
             "--signing-key-file key: file is empty"),
    "E213": (["upload", "m.waypoints", "--connect", "udpin:127.0.0.1:99999"], {"m.waypoints": PLAN_WPL}, 2,
             "port '99999' must be an integer in 1-65535"),
    "E214": (["upload", "m.waypoints", "--connect", "udpout:nonexistent.invalid:14550"], {"m.waypoints": PLAN_WPL}, 2,
             "host 'nonexistent.invalid' cannot be resolved"),
    "E215": (["upload", "m.waypoints", "--connect", "/dev/ttyUSB-none"], {"m.waypoints": PLAN_WPL}, 2,
             "serial device /dev/ttyUSB-none does not exist"),
    "E216": (["upload", "m.waypoints", "--connect", "http://x"], {"m.waypoints": PLAN_WPL}, 2, "unknown link type"),
    # ---- exit 2: files and directories
    "E220": (["check", "nothere.plan", "--scenario", "s.toml"], {"s.toml": ""}, 2,
             "nothere.plan: mission file not found"),
    "E221": (["plan", "d"], {"d": "@dir"}, 2, "d: is a directory, expected a scenario file"),
    "E222": (["plan", "s.toml"], {"s.toml": b"\xff\xfe[uav]"}, 2, "s.toml: scenario file is not UTF-8 text"),
    "E223": (["plan", "--out", "o"], {"o/x": "mine"}, 2, "--out o: directory is not empty"),
    "E224": (["plan", "--out", "afile"], {"afile": "mine"}, 2, "--out afile: exists and is not a directory"),
    "E225": (["sweep", "s.toml", "--out", "afile"], {"s.toml": "[sweep]\n", "afile": "x"}, 2,
             "--out afile: exists and is not a directory; give a directory"),
    "E226": (["export", "r.json", "--format", "plan", "-o", "m.plan"], {"r.json": "@result", "m.plan": "mine"}, 2,
             "-o m.plan: file exists; choose another name or add --force"),
    "E227": (["export", "r.json", "--format", "plan", "-o", "d"], {"r.json": "@result", "d": "@dir"}, 2,
             "-o d: is a directory; give a file name"),
    "E229": (["plan", "--out", ""], {}, 2, "argument --out: an empty path"),
    "E228": (["export", "r.json", "--format", "plan", "-o", "nope/m.plan"], {"r.json": "@result"}, 2,
             "does not exist"),
    # ---- exit 2: scenario files
    "E286": (["check", "m.waypoints", "--scenario", "s.toml", "--flown", "f.tlog"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "f.tlog": b""}, 2,
             "--flown f.tlog: the log never arms; give --launch-utc or --start-utc"),
    "E287": (["check", "m.waypoints", "--scenario", "s.toml", "--flown", "f.tlog",
              "--launch-utc", "2026-06-01T12:00:00Z"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "f.tlog": b""}, 2,
             "--flown f.tlog: the log has no UTC (SYSTEM_TIME / GPS time) to put it on the plan's clock"),
    "E267": (["plan", "s.toml"], {"s.toml": "[weather]\nwind_speed_m_s = 5\nwind_en_m_s = [3, 1]\n"}, 2,
             "[weather] wind_en_m_s = (3.0, 1.0): give the wind as wind_speed_m_s + wind_from_deg or as wind_en_m_s, "
             "not both"),
    "E268": (["plan", "s.toml"], {"s.toml": "[weather]\nlayers = [{ alt_amsl_m = 500, wind_en_m_s = [1, 0] }, "
                                            "{ alt_amsl_m = 100, wind_en_m_s = [2, 0] }]\n"}, 2,
             "[weather] layers[1] alt_amsl_m = 100.0: the layers' altitudes must increase "
             "(the one before is at 500 m)"),
    "E269": (["plan", "s.toml"], {"s.toml": "[weather]\nlayers = [{ wind_speed_m_s = 5 }]\n"}, 2,
             "[weather] layers[0] = {'wind_speed_m_s': 5}: give its altitude, alt_amsl_m"),
    "E275": (["plan", "s.toml"], {"s.toml": "[weather]\nsea_level_temperature_c = \"warm\"\n"}, 2,
             "[weather] sea_level_temperature_c = 'warm': expected \"isa\" or a temperature in degC"),
    "E276": (["plan", "s.toml"], {"s.toml": "[weather]\ngrib2 = \"f.grib2\"\n"}, 2, "f.grib2': file not found"),
    "E277": (["plan", "s.toml"], {"s.toml": "[weather]\ngrib2 = \"x.grib2\"\n", "x.grib2": "not a forecast"}, 2,
             "x.grib2': not a readable GRIB2 forecast on pressure levels"),
    "E278": (["check", "m.waypoints", "--scenario", "s.toml", "--wind-error", "2"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--wind-error '2': expected E,N in m/s"),
    "E230": (["plan", "s.toml"], {"s.toml": "[uav\n"}, 2, "s.toml:1:5: malformed TOML"),
    "E231": (["plan", "s.toml"], {"s.toml": "[uv]\n"}, 2, "unknown table [uv] (did you mean 'uav'?)"),
    "E232": (["plan", "s.toml"], {"s.toml": "[uav]\nmax_power_dbm = 30\n"}, 2,
             "unknown key [uav] max_power_dbm (did you mean 'max_tx_power_dbm'?)"),
    "E233": (["plan", "s.toml"], {"s.toml": "[uav]\nenergy_budget_j = \"lots\"\n"}, 2,
             "[uav] energy_budget_j = 'lots': expected a number, got str"),
    "E234": (["plan", "s.toml"], {"s.toml": "[uav]\nenergy_budget_j = nan\n"}, 2,
             "[uav] energy_budget_j = nan: must be a finite number"),
    "E235": (["plan", "s.toml"], {"s.toml": "[time]\nslots = 1\n"}, 2, "[time] slots = 1: must be >= 2"),
    "E236": (["plan", "s.toml"], {"s.toml": "[flight]\nmodel = \"autopilt\"\n"}, 2,
             "(did you mean \"autopilot\"?)"),
    "E237": (["plan", "s.toml"], {"s.toml": "[uav]\nspeed_min_m_s = 80\n"}, 2,
             "[uav] speed_min_m_s = 80.0: must be below speed_max_m_s = 60.0"),
    "E238": (["plan", "s.toml"], {"s.toml": "[uav]\naltitude_min_m = 5\n"}, 2,
             "the ship antenna height 10.0 m must be below [uav] altitude_min_m = 5.0 m"),
    "E239": (["plan", "s.toml"], {"s.toml": "[flight]\nparams = { ROLL_LIMIT_DEG = \"steep\" }\n"}, 2,
             "[flight] params ROLL_LIMIT_DEG = 'steep': expected a finite number"),
    "E240": (["plan", "s.toml"], {"s.toml": "[flight]\nparams_file = \"nowhere.parm\"\n"}, 2,
             "[flight] params_file"),
    "E241": (["plan", "s.toml"], {"s.toml": "[ship]\nend_m = [3e6, 0, 10]\n"}, 2, "within +-2e+06 m of the origin"),
    "E242": (["plan", "s.toml"], {"s.toml": "[flight]\nparams = { AIRSPEED_MIN = 40, AIRSPEED_MAX = 30 }\n"}, 2,
             "parameter AIRSPEED_MIN = 40.0 must be below AIRSPEED_MAX = 30.0"),
    # ---- exit 2: AIS voyages
    "E255": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace("mmsi = 367000001\n", ""), "a.csv": AIS_CSV}, 2,
             "[ship] ais = 'a.csv': give [ship] mmsi, the served ship; the file has 1 vessel(s): 367000001"),
    "E256": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace("367000001", "367000002"), "a.csv": AIS_CSV}, 2,
             "[ship] mmsi = 367000002: not in a.csv (1 vessel(s): 367000001 (5 reports))"),
    "E257": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace('start_utc = "2026-06-01T12:00:00Z"\n', ""),
                                  "a.csv": AIS_CSV}, 2, "[time] start_utc: AIS tracks need the service start in UTC"),
    "E258": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace("12:00:00Z", "12:35:00Z"), "a.csv": AIS_CSV}, 2,
             "beyond the dead-reckoning horizon [ship] extrapolate_max_s = 600 s"),
    "E259": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace("12:00:00Z", "11:50:00Z"), "a.csv": AIS_CSV}, 2,
             "before the first report"),
    "E254": (["plan", "s.toml"], {"s.toml": AIS_TOML.replace("12:00:00Z", "12:00:00"), "a.csv": AIS_CSV}, 2,
             "[time] start_utc = '2026-06-01T12:00:00': give the UTC offset, e.g. 2026-06-01T12:00:00Z"),
    "E253": (["plan", "s.toml"], {"s.toml": AIS_TOML, "a.csv": "MMSI,Time,LAT,LON\n"}, 2,
             "an AIS CSV needs the columns MMSI, BaseDateTime, LAT, LON (SOG, COG optional); missing: BASEDATETIME"),
    # ---- exit 2: fly and sim-vehicle options
    "E217": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--launch-utc", "2026-06-01T12:00:00Z",
              "--start-utc", "2026-06-01T12:05:00Z"], {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2,
             "--launch-utc and --start-utc: give one of them"),
    "E218": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--arm-late-s", "20"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--arm-late-s needs --arm"),
    "E219": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--launch-utc", "2026-06-01T12:00:00"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2,
             "--launch-utc = '2026-06-01T12:00:00': give the UTC offset, e.g. 2026-06-01T12:00:00Z"),
    "E294": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--on-time"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--on-time needs the plan's waypoint times"),
    "E243": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--replan"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--replan needs --ais SOURCE (the live AIS feed)"),
    "E244": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--ais", "udp://:10110"],
             {"m.waypoints": PLAN_WPL, "s.toml": ""}, 2, "--ais: give --mmsi N, the served ship's MMSI"),
    "E247": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--ais", "udp:10110", "--mmsi", "367000001",
              "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "[time]\nslots = 2\n", "p.csv": SCHEDULE + "60,2,1,30\n"}, 2,
             "--ais udp:10110: write udp://HOST:PORT (udp://:PORT to listen on every interface) or tcp://HOST:PORT"),
    "E248": (["fly", "m.waypoints", "--scenario", "s.toml", *LINK, "--ais", "voyage.nmea", "--mmsi", "367000001",
              "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "[time]\nslots = 2\n", "p.csv": SCHEDULE + "60,2,1,30\n"}, 2,
             "--ais voyage.nmea: no such file; give udp://HOST:PORT, tcp://HOST:PORT, a serial device or an NMEA file"),
    "E249": (["plan", "s.toml"], {"s.toml": "[airspace]\nexclusions_geo = [[[35.0, -75.0], [35.1, -74.9], "
                                        "[35.1, -75.0], [35.0, -74.9]]]\n"}, 2,
             "[airspace] exclusions_geo[0]: the polygon crosses itself (edge 1, from vertex 1, crosses edge 3)"),
    "E318": (["plan", "s.toml"], {"s.toml": "[airspace]\ncircles_geo = [{ lat_deg = 35.2505, lon_deg = -75.5288, "
                                        "radius_m = 500 }]\n"}, 2,
             "[airspace] circle 1: the launch site (0, 0) m (local) is inside circle 1; move the fence or [launch]"),
    "E319": (["plan", "s.toml"], {"s.toml": "[airspace]\ninclusion_geo = [[35.2, -75.6], [35.2, -74.5], [35.3, -75.0], "
                                        "[35.4, -74.5], [35.4, -75.6]]\n"}, 2,
             "[airspace] inclusion_geo: the operating area is not convex"),
    "E295": (["sim-vehicle", "--home", "91,0,0", "--duration", "1"], {}, 2,
             "--home '91,0,0': latitude within [-90, 90]"),
    "E296": (["sim-vehicle", "--home", "here", "--duration", "1"], {}, 2, "--home 'here': expected LAT,LON,ALT"),
    "E297": (["sim-vehicle", "--connect", "/dev/null", "--duration", "1"], {}, 2,
             "a simulated vehicle serves UDP or TCP"),
    "E298": (["check", "m.waypoints", "--scenario", "s.toml", "--flown", "f.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "f.csv": "a,b\n1,2\n"}, 2,
             "--flown f.csv: not a fly.csv of 'uavplan fly' (missing t_s, east_m"),
    # ---- exit 2: vehicle parameter files
    "E245": (["check", "m.waypoints", "--scenario", "s.toml", "--params", "p.parm"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.parm": "WP_RADIUS\n"}, 2,
             "p.parm:1: expected 'NAME VALUE' or 'NAME,VALUE'"),
    "E246": (["check", "m.waypoints", "--scenario", "s.toml", "--params", "p.parm"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.parm": "WP_RADIUS big\n"}, 2,
             "p.parm:1: WP_RADIUS = 'big' is not a number"),
    # ---- exit 2: result.json
    "E250": (["export", "r.json", "--format", "csv", "-o", "p.csv"], {"r.json": "{"}, 2, "r.json:1:2: not valid JSON"),
    "E251": (["export", "r.json", "--format", "csv", "-o", "p.csv"], {"r.json": "{}"}, 2, "not a uavplan result"),
    "E252": (["export", "r.json", "--format", "csv", "-o", "p.csv"], {"r.json": "@result-no-slots"}, 2,
             "missing key 'slots'"),
    # ---- exit 2: mission files
    "E260": (["check", "m.txt", "--scenario", "s.toml"], {"m.txt": "hello\n", "s.toml": ""}, 2,
             "neither a QGroundControl .plan (JSON) nor a 'QGC WPL 110' file"),
    "E261": (["check", "m.waypoints", "--scenario", "s.toml"], {"m.waypoints": "QGC WPL 110\n0\t1\t0\n", "s.toml": ""},
             2,
             "m.waypoints:2: expected 12 tab-separated fields"),
    "E262": (["check", "m.waypoints", "--scenario", "s.toml"],
             {"m.waypoints": PLAN_WPL.replace("35.2605", "north"), "s.toml": ""}, 2, "m.waypoints:4: field 9"),
    "E263": (["check", "m.plan", "--scenario", "s.toml"], {"m.plan": "{\"fileType\": ", "s.toml": ""}, 2,
             "not valid JSON"),
    "E264": (["check", "m.plan", "--scenario", "s.toml"], {"m.plan": "{\"fileType\": \"Plan\"}", "s.toml": ""}, 2,
             "missing section (QGroundControl requires mission, geoFence and rallyPoints)"),
    "E265": (["check", "m.plan", "--scenario", "s.toml"], {"m.plan": "@mission-bad-param", "s.toml": ""}, 2,
             "expected a number, got \"x\""),
    "E266": (["upload", "m.plan", *LINK], {"m.plan": "@mission-no-latitude"}, 2,
             "m.plan: item 5 (NAV_WAYPOINT) has no latitude (null or NaN): the vehicle would fly to 0 deg, 0 deg"),
    # ---- exit 2: power schedules
    "E270": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": "t,seq\n"}, 2, "p.csv:1: expected the header"),
    "E271": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": SCHEDULE + "60,3\n"}, 2, "p.csv:3: expected 4 columns"),
    "E272": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": SCHEDULE + "60,x,1,30\n"}, 2,
             "p.csv:3: column seq: 'x' is not an integer"),
    "E273": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": SCHEDULE + "60,2,1.0,40.0\n"}, 2,
             "p.csv:3: power_dbm 40.0 contradicts power_w 1.0"),
    "E274": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": SCHEDULE + "0,2,1.0,30.0\n"}, 2,
             "p.csv:3: column t_s must increase"),
    # ---- exit 2: mission vs schedule vs scenario
    "E280": (["check", "m.waypoints", "--scenario", "s.toml"],
             {"m.waypoints": PLAN_WPL.replace("\t16\t0\t0\t0\t0\t35.2605", "\t19\t0\t0\t0\t0\t35.2605"), "s.toml": ""},
             2, "mission item 2: command 19 is not supported by the check"),
    "E281": (["check", "m.waypoints", "--scenario", "s.toml"],
             {"m.waypoints": PLAN_WPL.replace("35.2605\t-75.5188", "75.2605\t-75.5188"), "s.toml": ""}, 2,
             "km from the scenario's origin"),
    "E282": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": "t_s,seq,power_w,power_dbm\n0,7,1,30\n"}, 2,
             "power schedule: 1 of 1 rows name a seq that is no NAV_WAYPOINT of the mission (first: seq 7)"),
    "E283": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "", "p.csv": SCHEDULE}, 2,
             "power schedule: 1 rows, but the scenario has T = 10 slots"),
    "E284": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "[time]\nslots = 2\n", "p.csv": SCHEDULE + "30,2,1,30\n"}, 2,
             "power schedule: row 2 starts at t = 30 s, but the scenario's slot 2 starts at 60 s"),
    "E285": (["check", "m.waypoints", "--scenario", "s.toml", "--power-schedule", "p.csv"],
             {"m.waypoints": PLAN_WPL, "s.toml": "[time]\nslots = 2\n[tbs]\nposition_m = [5000, 0, 100]\n",
              "p.csv": SCHEDULE + "60,2,1,30\n"}, 2, "the mission's home is 5.0 km from the scenario's launch site"),
    # ---- exit 2: export
    "E290": (["export", "r.json", "--format", "plan", "-o", "m.plan", "--airspeed-min", "25", "--airspeed-max", "26"],
             {"r.json": "@result"}, 2, "cannot be reached on time with airspeed commands inside"),
    "E291": (["export", "r.json", "--format", "plan", "-o", "m.plan", "--takeoff-alt", "5000"],
             {"r.json": "@result"}, 2,
             "--takeoff-alt 5000 m is above the first service waypoint"),
    "E292": (["export", "r.json", "--format", "plan", "-o", "m.plan", "--reduce-tolerance-m", "5"],
             {"r.json": "@result"}, 2, "--reduce-tolerance-m: an autopilot-model plan's guarantee"),
    "E293": (["export", "r.json", "--format", "plan", "-o", "m.plan", "--airspeed-min", "30", "--airspeed-max", "20"],
             {"r.json": "@result"}, 2, "vehicle profile: airspeed_min_m_s = 30.0 must be below airspeed_max_m_s"),
    # ---- exit 2: sweeps
    # ---- exit 2 and 3: campaigns
    "E311": (["campaign", "s.toml"], {"s.toml": '[fleet]\nvehicles = "two"\n'}, 2,
             "[fleet] vehicles = 'two': expected \"auto\" or an integer"),
    "E312": (["campaign", "s.toml"], {"s.toml": '[satellite_users]\npattern = "random"\n'}, 2,
             '[satellite_users] pattern = "random": a campaign plans each sortie for its own slots'),
    "E313": (["campaign", "s.toml"], {"s.toml": '[flight]\nmodel = "paper"\n'}, 2,
             '[flight] model = "paper": a campaign flies its sorties; use model = "autopilot"'),
    "E314": (["sim-vehicle", "--count", "2", "--connect", "/dev/null", "--duration", "1"], {}, 2,
             "--connect '/dev/null': --count needs a URL ending in a port"),
    "E315": (["check", "campaign.json", "--flown", "f.csv"],
             {"campaign.json": '{"schema": "uavplan.campaign/1", "sorties": [], "handovers": []}', "f.csv": ""}, 2,
             "check campaign.json: --flown is for one mission; a campaign's sorties are read from their folders"),
    "E316": (["fly", "campaign.json", "--connect", "udpin:127.0.0.1:1,udpin:127.0.0.1:2,udpin:127.0.0.1:3"],
             {"campaign.json": '{"schema": "uavplan.campaign/1", "vehicles_used": 2, "handovers": [], "sorties": '
                               '[{"sortie": 1, "vehicle": 1, "system_id": 1, "dir": "s1", '
                               '"launch_utc": "2026-06-01T12:00:00Z"}, {"sortie": 2, "vehicle": 2, "system_id": 2, '
                               '"dir": "s2", "launch_utc": "2026-06-01T12:10:00Z"}]}'}, 2,
             "--connect: 3 URLs for a campaign of 2 vehicles; give one each"),
    "E317": (["fly", "campaign.json", "--connect", "udpin:127.0.0.1:1"],
             {"campaign.json": '{"schema": "uavplan.campaign/1", "vehicles_used": 2, "handovers": [], "sorties": '
                               '[{"sortie": 1, "vehicle": 1, "system_id": 1, "dir": "s1", "launch_utc": null}]}'}, 2,
             "fly campaign.json: the campaign has no UTC ([time] start_utc): its sorties cannot be armed at their "
             "planned launches"),
    "E334": (["check", "nowhere/campaign.json", "--out", "o"], {}, 2, "check nowhere/campaign.json: file not found"),
    "E335": (["check", "campaign.json", "--out", "o"],
             {"campaign.json": '{"schema": "uavplan.campaign/1", "handovers": [], "sorties": [{"sortie": 1, "dir": '
                               '"../../elsewhere"}]}'}, 2,
             "sortie 1's dir '../../elsewhere' is not a folder inside the campaign's folder"),
    "E329": (["plan", "s.toml", "--out", "o"], {"s.toml": "[airspace]\ninclusion_geo = [[35.24, -75.54], "
                                                   "[35.24, -75.51], [35.26, -75.51], [35.26, -75.54]]\n"}, 3,
             "infeasible: [airspace] leaves no flyable start"),
    "E333": (["upload", "m.waypoints", "--connect", "udpin:127.0.0.1:14599", "--sortie", "2"],
             {"m.waypoints": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t35.0\t-75.0\t0\t1\n"}, 2,
             "--sortie 2: for a campaign.json; m.waypoints is one mission"),
    "E330": (["campaign", "s.toml", "--params", "p.parm"],
             {"s.toml": '[fleet]\nvehicle_types = [{ name = "a" }]\n', "p.parm": "AIRSPEED_CRUISE 20\n"}, 2,
             "--params with [fleet] vehicle_types: each type's parameters are its own"),
    "E331": (["campaign", "s.toml"], {"s.toml": '[fleet]\nvehicles = 3\nvehicle_types = [{ name = "a" }]\n'}, 2,
             "[fleet] vehicles = 3: with vehicle_types give each type's count there"),
    "E332": (["campaign", "s.toml"], {"s.toml": '[fleet]\nvehicle_types = [{ name = "a", count = 0 }]\n'}, 2,
             "[fleet] vehicle_types[0] count = 0: a whole number of vehicles in [1, 250]"),
    "E328": (["campaign", "s.toml"], {"s.toml": "[fleet]\nsortie_service_s = 120\nhandover_s = 120\n"}, 3,
             "infeasible: battery: a sortie of 2 slots cannot serve past a handover of 2 (a sortie from 0 s of the "
             "window stays 120 s on station): no relief can take over; shorten [fleet] handover_s"),
    "E300": (["sweep", "s.toml", "--out", "o"], {"s.toml": "name = 1\n"}, 2, "s.toml: expected a [sweep] table"),
    "E301": (["sweep", "s.toml", "--out", "o"], {"s.toml": "[sweep]\nmethod = [\"fast\"]\n"}, 2,
             "unknown key [sweep] method"),
    "E302": (["sweep", "s.toml", "--out", "o"], {"s.toml": "[sweep]\nmethods = [\"slow\"]\n"}, 2,
             "[sweep] methods = ['slow']"),
    "E303": (["sweep", "s.toml", "--out", "o"], {"s.toml": "[sweep]\n[sweep.grid]\n\"uav.max_tx_power_dbm\" = 30\n"},
             2, "[sweep.grid] uav.max_tx_power_dbm = 30: expected a non-empty list"),
    "E304": (["sweep", "s.toml", "--out", "o"], {"s.toml": "[sweep]\n[sweep.random]\ncount = 0\n"}, 2,
             "[sweep.random] count = 0: must be an integer in [1, 100000]"),
    "E305": (["sweep", "s.toml", "--out", "o"],
             {"s.toml": "[sweep]\n[sweep.random]\ncount = 2\n"
                        "uniform = { \"uav.energy_budget_j\" = [4000.0, 500.0] }\n"},
             2, "low is above high; write [500.0, 4000.0]"),
    "E306": (["sweep", "s.toml", "--out", "o"],
             {"s.toml": "[sweep]\nmethods = [\"fast\", \"paper\"]\n[sweep.random]\ncount = 60000\n"}, 2,
             "the sweep has 120,000 plans"),
    "E307": (["sweep", "s.toml", "--out", "o"], {"s.toml": "[sweep]\n[sweep.grid]\n\"uav.energy_budget_j\" = [-1.0]\n"},
             2, "point {\"uav.energy_budget_j\": -1.0}: "),
    "E308": (["sweep", "s.toml", "--out", "o", "--scheduler", "nonexistent.invalid:8786"],
             {"s.toml": "[sweep]\n[sweep.grid]\n\"uav.max_tx_power_dbm\" = [30.0]\n"}, 2,
             "--scheduler 'nonexistent.invalid:8786': host 'nonexistent.invalid' cannot be resolved"),
    "E309": (["sweep", "s.toml", "--out", "o", "--scheduler", "tcp://h"],
             {"s.toml": "[sweep]\n[sweep.grid]\n\"uav.max_tx_power_dbm\" = [30.0]\n"}, 2,
             "--scheduler 'tcp://h': expected HOST:PORT"),
    # ---- exit 4
    "E401": (["upload", "m.waypoints", "--connect", "tcp:127.0.0.1:1"], {"m.waypoints": PLAN_WPL}, 4,
             "tcp:127.0.0.1:1: cannot open the connection: Connection refused"),
    "E402": (["upload", "m.waypoints", "--connect", "/dev/null"], {"m.waypoints": PLAN_WPL}, 4,
             "/dev/null: cannot open the connection"),
    "E403": (["upload", "m.waypoints", *LINK, "--timeout", "0.1", "--retries", "1"], {"m.waypoints": PLAN_WPL}, 4,
             "no autopilot heartbeat within 0.2 s"),
}


@pytest.fixture(scope="module")
def artefacts(flyable_result, tmp_path_factory):
    """A real result.json and its mission, for the cases that need them."""
    from mission_io.export import make_export
    from mission_io.qgc_plan import write_qgc_plan

    path, doc, plan = flyable_result
    exp = make_export(plan)
    return {"@result": path.read_text(), "@mission": write_qgc_plan(exp.mission),
            "@result-no-slots": json.dumps({k: v for k, v in doc.items() if k != "slots"})}


def _materialise(tmp_path: Path, files: dict, artefacts: dict) -> None:
    for name, content in files.items():
        target = tmp_path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if content == "@dir":
            target.mkdir()
        elif content == "@mission-no-latitude":
            doc = json.loads(artefacts["@mission"])
            waypoints = [it for it in doc["mission"]["items"] if it["command"] == 16]
            waypoints[1]["params"][4] = None
            target.write_text(json.dumps(doc))
        elif content == "@mission-bad-param":
            doc = json.loads(artefacts["@mission"])
            doc["mission"]["items"][0]["params"][0] = "x"
            target.write_text(json.dumps(doc))
        elif isinstance(content, str) and content.startswith("@"):
            target.write_text(artefacts[content])
        elif isinstance(content, bytes):
            target.write_bytes(content)
        else:
            target.write_text(content)


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"<dir>") for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize("case", sorted(CASES))
def test_cli_error(case, tmp_path, monkeypatch, capsys, artefacts):
    argv, files, code, fragment = CASES[case]
    _materialise(tmp_path, files, artefacts)
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse
        rc = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == code, err
    assert len(lines) == 1 and fragment in lines[0], err
    assert "Traceback" not in err
    assert _snapshot(tmp_path) == before  # nothing written, nothing removed


def test_internal_errors_and_interrupts_are_one_line(tmp_path, monkeypatch, capsys):
    """E101: a bug is one line (exit 1) pointing at --debug; E130: Ctrl-C exits 130."""
    import uavplan.app.cli as cli

    monkeypatch.chdir(tmp_path)

    def boom(args):
        raise RuntimeError("something impossible")

    monkeypatch.setitem(cli.COMMANDS, "scenario", boom)
    assert main(["scenario"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error RuntimeError: something impossible" in err[0] and "--debug" in err[0]
    with pytest.raises(RuntimeError):
        main(["--debug", "scenario"])

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli.COMMANDS, "scenario", interrupted)
    assert main(["scenario"]) == 130
    assert capsys.readouterr().err.strip() == "uavplan: interrupted"


def test_solver_failure_is_one_line_exit_3(tmp_path, monkeypatch, capsys):
    """E321: the convex solver reports a failure (as Clarabel does on a numerically broken
    problem) and no feasible iterate exists to fall back on."""
    import uavplan.optimise.power as power

    monkeypatch.setattr(power, "solve_problem", lambda prob, opts: "solver_error")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text("[flight]\nmodel = \"paper\"\n")
    assert main(["plan", "s.toml", "--method", "paper", "--out", "o"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "power LP (eq. 6): solver status solver_error" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.slow
def test_a_check_that_cannot_run_keeps_the_plan_and_its_mission(tmp_path, monkeypatch, capsys):
    """E502: the solve and the export succeeded, the check could not run: exit 5, result.json and
    the mission files kept, no check output."""
    import uavplan.app.pipeline as pipeline
    from uavplan.errors import InputError

    def refuse(*args, **kw):
        raise InputError("parameter X: refused by the simulator")

    monkeypatch.setattr(pipeline, "run_check", refuse)
    monkeypatch.chdir(tmp_path)
    assert main(["plan", "--out", "o", "--plots", "wait"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "kept in o/result.json, but the check failed: parameter X" in err[0]
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == [
        ".uavplan-run.json", "mission.plan", "mission.waypoints", "plan.png", "power_schedule.csv", "result.json",
        "track.geojson", "track.kml"]


def test_missing_dask_is_named(tmp_path, monkeypatch, capsys):
    """E310: --scheduler without the dask extra installed."""
    import sys

    (tmp_path / "s.toml").write_text("[sweep]\n[sweep.grid]\n\"uav.max_tx_power_dbm\" = [30.0]\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    assert main(["sweep", "s.toml", "--out", "o", "--scheduler", "127.0.0.1:8786"]) == 2
    assert "--scheduler needs Dask: pip install 'uavplan[dask]'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_errors_md_and_the_cases_are_the_same_set():
    doc = (ROOT / "docs" / "ERRORS.md").read_text(encoding="utf-8")
    documented = set(re.findall(r"^\| (E\d{3}) \|", doc, re.M))
    assert documented >= set(CASES), sorted(set(CASES) - documented)
    named = set(re.findall(r"test_cli_error\[(E\d{3})\]", doc))
    assert named == set(CASES), sorted(named ^ set(CASES))
    # every ID documented is shown by a test named beside it
    for eid in documented:
        row = re.search(rf"^\| {eid} \|.*$", doc, re.M).group(0)
        tests = re.findall(r"`(tests/[\w/]+\.py)::(\w+)(?:\[[^\]]*\])?`", row)
        assert tests, f"{eid}: no test named"
        for path, name in tests:
            assert re.search(rf"^def {name}\(", (ROOT / path).read_text(encoding="utf-8"), re.M), (eid, path, name)
