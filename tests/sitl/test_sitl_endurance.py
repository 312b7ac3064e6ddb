"""The endurance budget against real ArduPlane SITL (runs where ``ARDUPILOT_DIR`` is set, ``conftest.py``).

The founders' bar: a small-UAV scene the model never saw, planned, uploaded and flown home in SITL; the charge
SITL reports consumed (BATTERY_STATUS.current_consumed, its monitor integrating its plane's current) when the
vehicle is home within 10 % of the plan's prediction, and the charge left at every timed waypoint within
10 % of the capacity of the plan's (the check's simulated flight of the same mission in the forecast air)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario, scenario_to_toml

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "small_uav.toml"
SCENES = {
    # a ship further out and faster, a longer service; and one nearer, on another heading
    "far_fast": {"ship.start_m": (4200.0, -800.0, 5.0), "ship.end_m": (7600.0, 900.0, 5.0), "time.slots": 36},
    "near_north": {"ship.start_m": (2200.0, 1500.0, 5.0), "ship.end_m": (2900.0, 3900.0, 5.0), "time.slots": 26},
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_sitls_consumption_is_the_plans(tmp_path, sitl_factory, name):
    sc = load_scenario(EXAMPLE).replace(**SCENES[name])
    scen = tmp_path / "scene.toml"
    scen.write_text(scenario_to_toml(sc))
    plan = tmp_path / "plan"
    assert main(["plan", str(scen), "--out", str(plan)]) == 0
    predicted = json.loads((plan / "result.json").read_text())["endurance"]
    simulated = json.loads((plan / "check.json").read_text())
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    sitl = sitl_factory(home)
    out = tmp_path / "fly"
    assert main(["fly", str(plan / "mission.plan"), "--scenario", str(scen), "--connect", sitl.url, "--arm",
                 "--arm-timeout", "300", "--out", str(out), "--max-time", "1200", "--until", "home"]) == 0
    doc = json.loads((out / "fly.json").read_text())
    flown = doc["battery"]["consumed_mah"]
    print(f"\n{name}: SITL {flown:.0f} mAh at home, plan {predicted['consumed_mah']:.0f} mAh "
          f"({flown / predicted['consumed_mah']:.3f})")
    assert abs(flown / predicted["consumed_mah"] - 1.0) <= 0.10, (flown, predicted)
    # the charge left at each timed waypoint: SITL's (fly.csv at the arrival) against the simulated flight's
    with open(out / "fly.csv", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["consumed_mah"] and r["t_s"]]
    t = np.array([float(r["t_s"]) for r in rows])
    used = np.array([float(r["consumed_mah"]) for r in rows])
    arrivals = {w["seq"]: w["planned_t_s"] + w["error_s"] for w in doc["waypoints"] if w["error_s"] is not None}
    worst = 0.0
    for w in simulated["waypoints"]:
        if w["planned_t_s"] is None or w["seq"] not in arrivals or w.get("consumed_mah") is None:
            continue
        sitl_used = float(np.interp(arrivals[w["seq"]], t, used))
        worst = max(worst, abs(sitl_used - w["consumed_mah"]))
    print(f"  worst timed waypoint: {worst:.0f} mAh of {predicted['capacity_mah']:.0f}")
    assert worst <= 0.10 * predicted["capacity_mah"]
