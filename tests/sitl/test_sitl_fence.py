"""``[airspace]`` in real ArduPlane SITL: examples/small_uav.toml with an operating area around the airfield and the
service, a keep-out circle across the unconstrained plan's path and two rally points; ``uavplan fly`` uploads the
mission, the fence (mission type 1) and the rally points (type 2), verified by read-back, to ArduPlane with
FENCE_ENABLE = 1 (FENCE_TYPE = 4: the uploaded polygons and circles; FENCE_ACTION = 1: RTL on a breach) and flies
it: ArduPlane reports no breach, never leaves AUTO for RTL during the service, and the fence and rally points it
holds afterwards are the plan's."""

from __future__ import annotations

import json
from pathlib import Path

from pymavlink import mavutil

from mission_io.airspace import MISSION_TYPE_FENCE, MISSION_TYPE_RALLY, fence_items, rally_items
from mission_io.link import MavLink
from mission_io.transfer import TransferSettings, compare_missions, download_mission
from mission_io.vehicle_io import read_mission_file
from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario, scenario_to_toml
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.result import read_result

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"


def _fenced_scenario(tmp_path: Path) -> Path:
    sc = load_scenario(EXAMPLE)
    wp = read_result(plan_scenario(sc).doc).waypoints_m
    c = wp[len(wp) // 2]
    geo = lambda x, y: [float(v) for v in sc.frame.local_to_geodetic(x, y, 0.0)[:2]]   # noqa: E731
    fenced = sc.replace(**{
        "airspace.inclusion_geo": [geo(-3000, -3000), geo(9000, -3000), geo(9000, 6000), geo(-3000, 6000)],
        "airspace.circles_geo": [{"lat_deg": geo(c[0], c[1])[0], "lon_deg": geo(c[0], c[1])[1], "radius_m": 220.0}],
        "airspace.rally_geo": [[*geo(300, 300), 100.0], [*geo(-300, 500), 120.0]],
        "flight.params_file": str(EXAMPLE.parent / "arduplane_sitl_plane.parm")})
    path = tmp_path / "fenced.toml"
    path.write_text(scenario_to_toml(fenced))
    return path


def test_sitl_flies_a_fenced_plan_with_the_fence_enabled_and_no_breach(tmp_path, sitl_factory):
    scenario = _fenced_scenario(tmp_path)
    plan = tmp_path / "plan"
    assert main(["plan", str(scenario), "--out", str(plan)]) == 0            # check included: PASS
    check = json.loads((plan / "check.json").read_text())
    assert check["verdict"] == "PASS" and all(z["least_clearance_m"] > 0 for z in check["airspace"])
    sc = load_scenario(scenario)
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    sitl = sitl_factory(home, {"FENCE_ENABLE": 1, "FENCE_TYPE": 4, "FENCE_ACTION": 1})
    out = tmp_path / "fly"
    assert main(["fly", str(plan / "mission.plan"), "--scenario", str(plan / "result.json"), "--connect", sitl.url,
                 "--arm", "--arm-timeout", "300", "--on-time", "--out", str(out), "--max-time", "900"]) == 0
    doc = json.loads((out / "fly.json").read_text())
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1
    # everything ArduPlane said: no breach, no fence action
    log = mavutil.mavlink_connection(str(out / "fly.tlog"))
    texts, modes, fence_on = [], [], []
    try:
        while (msg := log.recv_match(type=["STATUSTEXT", "HEARTBEAT", "SYS_STATUS"])) is not None:
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.get_type() == "SYS_STATUS":       # MAV_SYS_STATUS_GEOFENCE: present, enabled, healthy
                bit = 1 << 20
                fence_on.append((bool(msg.onboard_control_sensors_enabled & bit),
                                 bool(msg.onboard_control_sensors_health & bit)))
            elif msg.get_srcSystem() == 1 and msg.type == 1:
                modes.append(msg.custom_mode)
    finally:
        log.close()
    print("\nSITL said:", [t for t in texts if "ence" in t], "fence enabled in", sum(e for e, _ in fence_on), "of",
          len(fence_on), "SYS_STATUS")
    assert not [t for t in texts if "breach" in t.lower()], texts
    assert 11 not in modes[: len(modes) * 3 // 4]                   # no RTL before the service is over
    flying = fence_on[len(fence_on) // 4: len(fence_on) * 3 // 4]   # the middle of the flight: the service
    assert flying and all(enabled and healthy for enabled, healthy in flying)
    # what ArduPlane holds now is the plan's fence and rally points
    mission = read_mission_file(plan / "mission.plan")
    link = MavLink(sitl.url2)
    try:
        target = link.wait_autopilot(timeout_s=30.0)
        fence = download_mission(link, target, settings=TransferSettings(), mission_type=MISSION_TYPE_FENCE)
        rally = download_mission(link, target, settings=TransferSettings(), mission_type=MISSION_TYPE_RALLY)
    finally:
        link.close()
    assert not compare_missions(fence_items(mission.geofence), fence, skip_first=False)
    assert not compare_missions(rally_items(mission.rally_points), rally, skip_first=False)
