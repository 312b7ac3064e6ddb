"""uavplan against real ArduPlane SITL: upload, fly --on-time after a late launch and in a wind off the
forecast, fly's own arrivals against the MISSION_CURRENT transitions SITL sends, check --flown of the
telemetry log, and the vehicle-parameter check."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario, scenario_to_toml
from uavplan.model.weather import wind_from_to_en_m_s

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "small_uav.toml"


def _home(sc):
    return tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))


def _plan(tmp_path, scenario_path):
    out = tmp_path / "plan"
    assert main(["plan", str(scenario_path), "--out", str(out), "--no-check"]) == 0
    return out


def _fly(plan, scenario_path, sitl, out, *extra):
    assert main(["fly", str(plan / "mission.plan"), "--scenario", str(scenario_path), "--connect", sitl.url, "--arm",
                 "--arm-timeout", "300", "--out", str(out), "--max-time", "900", *extra]) == 0
    return json.loads((out / "fly.json").read_text())


def _report(name, doc, check):
    """What docs/results/sitl-fidelity.md's SITL table reports (pytest -s shows it)."""
    fly_err = {w["seq"]: w["error_s"] for w in doc["waypoints"]}
    both = [abs(w["error_s"] - fly_err[w["seq"]]) for w in check["waypoints"]
            if w["planned_t_s"] is not None and w["error_s"] is not None and w["seq"] in fly_err]
    print(f"\n{name}: reached {doc['reached']}/{doc['timed_waypoints']}, worst from the 4th "
          f"{doc['max_abs_error_from_4th_s']} s, worst {doc['max_abs_error_s']} s; check of fly.tlog "
          f"{check['verdict']} {check['reasons']}, arrivals vs fly's max {max(both):.2f} s mean "
          f"{sum(both) / len(both):.2f} s; rate flown {check['min_rate_flown_bps_hz']:.2f} vs planned "
          f"{check['min_rate_planned_bps_hz']:.2f}")


def test_upload_to_sitl_is_verified(tmp_path, sitl_factory, capsys):
    plan = _plan(tmp_path, EXAMPLE)
    sitl = sitl_factory(_home(load_scenario(EXAMPLE)))
    capsys.readouterr()
    assert main(["upload", str(plan / "mission.plan"), "--connect", sitl.url, "--wait", "60", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["status"] == "ok" and report["vehicle_check"]["checked"], report


def test_on_time_after_a_20_s_late_launch_counts_every_waypoint(tmp_path, sitl_factory):
    plan = _plan(tmp_path, EXAMPLE)
    sc = load_scenario(EXAMPLE)
    sitl = sitl_factory(_home(sc))
    doc = _fly(plan, EXAMPLE, sitl, tmp_path / "fly", "--on-time", "--arm-late-s", "20")
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1, doc["waypoints"]
    assert doc["max_abs_error_from_4th_s"] < 2.0, [w["error_s"] for w in doc["waypoints"]]
    # the recorded telemetry, judged on the plan's clock by the check
    assert main(["check", str(plan / "mission.plan"), "--scenario", str(EXAMPLE), "--flown",
                 str(tmp_path / "fly" / "fly.tlog"), "--launch-utc", doc["planned_launch_utc"],
                 "--out", str(tmp_path / "chk")]) in (0, 3)
    check = json.loads((tmp_path / "chk" / "check.json").read_text())
    timed = [w for w in check["waypoints"] if w["planned_t_s"] is not None]
    fly_err = {w["seq"]: w["error_s"] for w in doc["waypoints"]}
    _report("late launch", doc, check)
    # fly's arrivals (MISSION_CURRENT transitions) against the check's from the same telemetry, within 1 s
    assert all(abs(w["error_s"] - fly_err[w["seq"]]) < 1.0 for w in timed if w["error_s"] is not None)
    assert check["min_rate_flown_bps_hz"] >= check["min_rate_planned_bps_hz"] - 0.1


def test_on_time_in_a_wind_off_the_forecast(tmp_path, sitl_factory):
    """Planned for 4 m/s from 270 deg with 2 m/s uncertainty; SITL blows 5.5 m/s from 290 deg (1.8 m/s off)."""
    sc = load_scenario(EXAMPLE).replace(**{"weather.wind_speed_m_s": 4.0, "weather.wind_from_deg": 270.0,
                                          "weather.wind_uncertainty_m_s": 2.0})
    path = tmp_path / "windy.toml"
    path.write_text(scenario_to_toml(sc))
    plan = _plan(tmp_path, path)
    sitl = sitl_factory(_home(sc), {"SIM_WIND_SPD": 5.5, "SIM_WIND_DIR": 290})
    readings: dict = {}

    def second_ground_station():      # in flight: read SITL's own wind estimate, and plan for it
        time.sleep(25.0)
        run = subprocess.run([sys.executable, "-m", "uavplan", "wind", "--connect", sitl.url2, "--duration", "3",
                              "--json"], capture_output=True, text=True, timeout=120)
        readings["wind"] = (run.returncode, run.stdout, run.stderr)
        run = subprocess.run([sys.executable, "-m", "uavplan", "plan", str(path), "--wind-from", sitl.url2,
                              "--wind-duration", "3", "--no-check", "--out", str(tmp_path / "replan")],
                             capture_output=True, text=True, timeout=300)
        readings["plan"] = (run.returncode, run.stderr)

    reader = threading.Thread(target=second_ground_station)
    reader.start()
    doc = _fly(plan, path, sitl, tmp_path / "fly", "--on-time")
    reader.join(300)
    rc, out, err = readings["wind"]
    assert rc == 0, err
    truth = wind_from_to_en_m_s(5.5, 290.0)                 # SIM_WIND_SPD / SIM_WIND_DIR (from)
    est = json.loads(out)["wind_en_m_s"]
    assert math.dist(est, truth) < 1.5, (est, truth)         # ArduPlane's own estimate, converged
    assert readings["plan"][0] == 0, readings["plan"][1]
    replanned = json.loads((tmp_path / "replan" / "result.json").read_text())["scenario"]["weather"]
    assert replanned["source"].startswith("vehicle 1 WIND via") and math.dist(replanned["wind_en_m_s"], truth) < 1.5
    assert doc["reached"] == doc["timed_waypoints"]
    assert doc["max_abs_error_from_4th_s"] < 2.0, [w["error_s"] for w in doc["waypoints"]]
    assert main(["check", str(plan / "mission.plan"), "--scenario", str(path), "--flown",
                 str(tmp_path / "fly" / "fly.tlog"), "--launch-utc", doc["planned_launch_utc"],
                 "--out", str(tmp_path / "chk")]) in (0, 3)
    check = json.loads((tmp_path / "chk" / "check.json").read_text())
    guaranteed = json.loads((plan / "result.json").read_text())["min_rate_bps_hz"]
    _report("wind off the forecast", doc, check)
    assert check["min_rate_flown_bps_hz"] >= guaranteed - 0.1
    assert not check["intervals"]["interference_above_limit_s"], check["reasons"]
