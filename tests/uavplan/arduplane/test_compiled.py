"""The compiled flight model (setup.py: mypyc on a regular install) flies to the bit what its Python source flies.

Two fresh interpreters fly the same flights: one imports the installed ``uavplan`` (compiled where the install
compiled it), the other a copy of that package's sources without the compiled modules.  The flights cover
every part of the model: the envelope's probes (the corner cut, the limit-case zig-zags with the leg timing's
speed commands, calm and in a forecast wind with layers and a temperature), a mission with NAV_TAKEOFF,
DO_CHANGE_SPEED (one ignored), waypoints and RTL, the launch timing, and a live vehicle that loiters at home.
Skipped where the installed package is the plain-Python one (editable installs, UAVPLAN_PURE_PYTHON=1)."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

FLIGHTS = r'''
import hashlib, json, math, os, sys
os.environ["UAVPLAN_CACHE_DIR"] = "off"
import numpy as np
import uavplan
import uavplan.arduplane.flight as flight
from uavplan.arduplane import envelope
from uavplan.arduplane.mission import MAV_CMD, MAV_FRAME, Mission, MissionItem, home_item
from uavplan.arduplane.timing import time_to_waypoint_s
from uavplan.model.scenario import PRESETS
from uavplan.model.vehicle import params_for

def hexes(values):
    return [float(v).hex() for v in values]

def digest(track):
    h = hashlib.sha256()
    for a in (track.t_s, track.pos_local_m, track.airspeed_m_s, track.bank_deg, track.heading_deg, track.climb_m_s,
              track.seq):
        h.update(np.ascontiguousarray(a).tobytes())
    for w in track.waypoints:
        h.update(repr((w.seq, w.reached_t_s, w.closest_m, w.xtrack_max_m, w.xtrack_sq_sum, w.how)).encode())
    h.update(repr((sorted(track.stats.items()), track.ended, track.steps, track.ignored_speed_commands)).encode())
    return h.hexdigest()

import importlib.metadata
try:     # pip's record of the install (PEP 610); none: the source tree itself runs
    url = json.loads(importlib.metadata.distribution("uavplan").read_text("direct_url.json") or "{}")
    editable = bool(url.get("dir_info", {}).get("editable"))
except importlib.metadata.PackageNotFoundError:
    editable = True
out = {"package": uavplan.__file__, "compiled": not flight.__file__.endswith(".py"), "editable": editable}
sc = PRESETS["paper"].replace(**{"time.slots": 6, "time.slot_s": 30.0})
windy = sc.replace(**{"weather.layers": [{"alt_amsl_m": 0.0, "wind_en_m_s": [4.0, 1.0]},
                                         {"alt_amsl_m": 600.0, "wind_en_m_s": [7.0, -2.0]}],
                      "weather.isa_deviation_c": 12.0, "weather.wind_uncertainty_m_s": 0.5})
for name, s in (("calm", sc), ("windy", windy)):
    env = envelope._flight_envelope(s, params_for(s))
    out[name] = {k: float(v).hex() for k, v in env.as_dict().items()}

p = params_for(sc)
frame = sc.frame
def wp(e, n, alt):
    lat, lon, _ = frame.local_to_geodetic(e, n, 0.0)
    return MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=MAV_FRAME["GLOBAL_RELATIVE_ALT"],
                       latitude_deg=float(lat), longitude_deg=float(lon), altitude_m=alt)
def speed(v):
    return MissionItem(command=MAV_CMD["DO_CHANGE_SPEED"], frame=MAV_FRAME["MISSION"], param1=0.0, param2=v,
                       param3=-1.0)
lat0, lon0, _ = frame.local_to_geodetic(0.0, 0.0, 0.0)
items = (MissionItem(command=MAV_CMD["NAV_TAKEOFF"], frame=MAV_FRAME["GLOBAL_RELATIVE_ALT"], param1=15.0,
                     latitude_deg=0.0, longitude_deg=0.0, altitude_m=60.0),
         speed(p.AIRSPEED_MIN + 2.0), wp(300.0, 1500.0, 150.0), speed(p.AIRSPEED_MAX + 5.0), wp(1800.0, 1900.0, 90.0),
         speed(p.AIRSPEED_MAX - 1.0), wp(1200.0, 300.0, 220.0), wp(400.0, 900.0, 140.0),
         MissionItem(command=MAV_CMD["NAV_RETURN_TO_LAUNCH"], frame=MAV_FRAME["MISSION"]))
mission = Mission(items=items, home=home_item(float(lat0), float(lon0), sc.origin.alt_amsl_m), flavour="px4")
air = windy.weather.air()
out["mission"] = [digest(flight.fly_mission(mission, frame, p, air=a, record_every=1, launch_heading_deg=30.0))
                  for a in (None, air)]
out["launch"] = hexes([time_to_waypoint_s(mission, frame, p, 4, launch_heading_deg=30.0, air=air)])
live = flight.Flight(mission, frame, p, air=air, live=True)
for _ in range(12000):
    if live.step():
        live.complete()
live.return_to_launch()
for _ in range(20000):
    live.step()
out["live"] = hexes([live.t_s, live.ac.north_m, live.ac.east_m, live.ac.up_m, live.ac.heading_rad, live.ac.bank_rad,
                     live.ac.speed.airspeed_m_s]) + [live.runner.mode]
from dataclasses import replace
from uavplan.model.vehicle import AutopilotParams
def outcome(make):
    try:
        make()
        return ["accepted"]
    except Exception as exc:
        return [type(exc).__name__, str(exc)]
bad = ("12", None, True, float("nan"), float("inf"), [1.0], -5.0)
out["bad"] = ([outcome(lambda v=v: AutopilotParams(AIRSPEED_MIN=v)) for v in bad]
              + [outcome(lambda v=v: replace(p, ROLL_LIMIT_DEG=v)) for v in bad]
              + [outcome(lambda: AutopilotParams(NOT_A_PARAM=1.0))])
print(json.dumps(out))
'''


def _fly(cwd: Path, pythonpath: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "UAVPLAN_WORKERS")}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    done = subprocess.run([sys.executable, "-c", FLIGHTS], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _can_compile() -> bool:
    """A C compiler and Python's headers here: what setup.py needs to compile."""
    cc = (sysconfig.get_config_var("CC") or "cc").split()[0]
    return shutil.which(cc) is not None and (Path(sysconfig.get_paths()["include"]) / "Python.h").is_file()


@pytest.mark.slow
def test_the_compiled_flight_model_flies_what_its_source_flies(tmp_path):
    installed = _fly(tmp_path, None)           # cwd without the repository: the installed package
    if not installed["compiled"]:
        if installed["editable"] or os.environ.get("UAVPLAN_PURE_PYTHON") or not _can_compile():
            pytest.skip("the installed uavplan runs its flight model as plain Python (an editable install, "
                        "UAVPLAN_PURE_PYTHON=1, or no C compiler)")
        pytest.fail("a regular install with a C compiler at hand did not compile the flight model: "
                    "`pip install -v .` shows why (setup.py's 'uavplan:' line); if it was installed with "
                    "UAVPLAN_PURE_PYTHON=1, set it for the tests too")
    src = Path(installed["package"]).parent
    pure = tmp_path / "pure"
    shutil.copytree(src, pure / "uavplan", ignore=shutil.ignore_patterns("*.so", "*.pyd", "__pycache__"))
    source = _fly(tmp_path, str(pure))
    assert not source["compiled"] and Path(source["package"]).is_relative_to(pure)
    for key in ("calm", "windy", "mission", "launch", "live"):
        assert installed[key] == source[key], key
    # bad parameter values: the same InputError, word for word, from the compiled build and from its source (the
    # compiled dataclass once raised a bare TypeError for "12" or None, and took True)
    assert installed["bad"] == source["bad"]
    assert [o[0] for o in installed["bad"]] == ["InputError"] * 14 + ["TypeError"], installed["bad"]
    # the flights did happen: a margin measured, a takeoff that reached its waypoints, a live vehicle at home
    assert float.fromhex(installed["calm"]["position_margin_m"]) > 1.0
    assert installed["live"][-1] == "loiter"
