"""The ``[airspace]`` on the way to the vehicle: mission.plan's ``geoFence`` and ``rallyPoints`` as QGroundControl
writes them, read by MAVSDK's own importer (its geofence and rally items); ``uavplan upload`` sends them as mission
types 1 and 2 to sim-vehicle over real UDP, verified by read-back; a plan without them leaves the vehicle's alone;
the MAVLink items are the ones ArduPilot's MissionItemProtocol_Fence / _Rally store and send back."""

from __future__ import annotations

import json
import threading

import pytest

from mission_io.airspace import MISSION_TYPE_FENCE, MISSION_TYPE_RALLY, fence_items, rally_items
from mission_io.export import make_export
from mission_io.link import MavLink
from mission_io.qgc_plan import read_qgc_plan, write_qgc_plan
from mission_io.transfer import TransferSettings, download_mission
from sim.vehicle import SimVehicle
from uavplan.app.cli import main
from uavplan.arduplane.mission import MAV_CMD
from uavplan.model.scenario import PRESETS, scenario_to_toml
from uavplan.model.vehicle import params_for
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.result import read_result, write_result

from ..conftest import free_udp_port

SC = PRESETS["paper"]
LAT0, LON0 = SC.origin.lat_deg, SC.origin.lon_deg
AIRSPACE = {
    "airspace.inclusion_geo": [[LAT0 - 0.3, LON0 - 0.3], [LAT0 - 0.3, LON0 + 1.0], [LAT0 + 0.3, LON0 + 1.0],
                               [LAT0 + 0.3, LON0 - 0.3]],
    "airspace.exclusions_geo": [[[LAT0 + 0.10, LON0 + 0.20], [LAT0 + 0.10, LON0 + 0.25], [LAT0 + 0.15, LON0 + 0.22]]],
    "airspace.circles_geo": [{"lat_deg": LAT0 - 0.1, "lon_deg": LON0 + 0.1, "radius_m": 1500.4, "inclusion": False}],
    "airspace.rally_geo": [[LAT0 + 0.01, LON0 + 0.01, 120.0], [LAT0 - 0.01, LON0 + 0.02, 150.4]],
}


@pytest.fixture(scope="module")
def fenced(tmp_path_factory):
    sc = SC.replace(**AIRSPACE)
    params = params_for(sc)
    doc = plan_scenario(sc, params=params).doc
    exp = make_export(read_result(doc), params=params)
    path = tmp_path_factory.mktemp("fenced") / "mission.plan"
    write_qgc_plan(exp.mission, path)
    write_result(path.parent / "result.json", doc)        # as `uavplan plan` leaves it: the vehicle check reads it
    return sc, exp, path


def test_the_plan_carries_the_fence_and_rally_points_as_qgc_writes_them(fenced):
    sc, exp, path = fenced
    doc = json.loads(path.read_text())
    fence, rally = doc["geoFence"], doc["rallyPoints"]
    assert fence["version"] == 2 and rally["version"] == 2
    assert [p["inclusion"] for p in fence["polygons"]] == [True, False]
    assert fence["polygons"][0]["polygon"] == AIRSPACE["airspace.inclusion_geo"]
    assert fence["polygons"][0]["version"] == 1
    assert fence["circles"] == [{"circle": {"center": [LAT0 - 0.1, LON0 + 0.1], "radius": 1500.0}, "inclusion": False,
                                 "version": 1}]
    assert rally["points"] == [[LAT0 + 0.01, LON0 + 0.01, 120.0], [LAT0 - 0.01, LON0 + 0.02, 150.0]]
    back = read_qgc_plan(path)                     # our reader keeps them as read: written back unchanged
    assert write_qgc_plan(back) == path.read_text()


def test_mavsdk_imports_the_fence_and_rally_points(fenced, mavsdk_mission_raw):
    _, _, path = fenced
    data = mavsdk_mission_raw.import_qgroundcontrol_mission(str(path))
    ours = fence_items(json.loads(path.read_text())["geoFence"])
    theirs = data.geofence_items
    assert [it.command for it in theirs] == [it.command for it in ours] == \
        [5001] * 4 + [5002] * 3 + [5004]
    for a, b in zip(theirs, ours):
        assert a.x == round(b.latitude_deg * 1e7) and a.y == round(b.longitude_deg * 1e7)
        assert a.param1 == pytest.approx(b.param1) and a.mission_type == MISSION_TYPE_FENCE
    rally = data.rally_items
    assert [it.command for it in rally] == [MAV_CMD["NAV_RALLY_POINT"]] * 2
    assert [round(it.z) for it in rally] == [120, 150] and all(it.mission_type == MISSION_TYPE_RALLY for it in rally)


@pytest.mark.slow
def test_upload_sends_the_fence_and_rally_points_and_reads_them_back(fenced, tmp_path, capsys):
    sc, exp, path = fenced
    port = free_udp_port()
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    # idle on the ground: at x5 its 1 Hz HEARTBEAT comes 5 times a wall second for each command's wait
    vehicle = SimVehicle(f"udpin:127.0.0.1:{port}", params_for(sc), home=home, speedup=5.0)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    try:
        capsys.readouterr()
        assert main(["upload", str(path), "--connect", f"udpout:127.0.0.1:{port}", "--json", "--timeout", "0.3"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["fence"]["items"] == 8 and report["fence"]["verified"]
        assert report["rally"]["items"] == 2 and report["rally"]["verified"]
        # the vehicle's own stores, read by a second client
        link = MavLink(f"udpout:127.0.0.1:{port}")
        try:
            target = link.wait_autopilot(timeout_s=5.0)
            got = download_mission(link, target, settings=TransferSettings(), mission_type=MISSION_TYPE_FENCE)
            pts = download_mission(link, target, settings=TransferSettings(), mission_type=MISSION_TYPE_RALLY)
        finally:
            link.close()
        assert [it.command for it in got] == [it.command for it in fence_items(exp.mission.geofence)]
        assert [it.altitude_m for it in pts] == [it.altitude_m for it in rally_items(exp.mission.rally_points)]
        # a plan without an airspace leaves the vehicle's fence as it is
        doc = plan_scenario(SC, params=params_for(SC)).doc
        write_qgc_plan(make_export(read_result(doc), params=params_for(SC)).mission, tmp_path / "plain.plan")
        write_result(tmp_path / "result.json", doc)
        assert main(["upload", str(tmp_path / "plain.plan"), "--connect", f"udpout:127.0.0.1:{port}", "--json",
                     "--timeout", "0.3"]) == 0
        assert "fence" not in json.loads(capsys.readouterr().out)
        assert len(vehicle.core.fence.mission) == 8
    finally:
        vehicle.stop()
        thread.join(5.0)


def test_a_scenario_with_an_airspace_round_trips_through_toml(tmp_path):
    sc = SC.replace(**AIRSPACE)
    path = tmp_path / "s.toml"
    path.write_text(scenario_to_toml(sc))
    from uavplan.model.scenario import load_scenario

    assert load_scenario(path).airspace == sc.airspace


@pytest.mark.slow
def test_a_mission_that_would_breach_its_own_fence_is_refused_before_upload(tmp_path, capsys):
    """The unconstrained plan of examples/small_uav.toml carrying a keep-out circle across its path: upload and fly
    refuse it (exit 2, nothing sent: no vehicle is even asked); --force uploads it with a warning."""
    from dataclasses import replace
    from pathlib import Path

    from mission_io.airspace import fence_breaches, qgc_geofence
    from uavplan.model.scenario import load_scenario

    sc = load_scenario(Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml")
    params = params_for(sc)
    doc = plan_scenario(sc, params=params).doc
    wp = read_result(doc).waypoints_m
    c = wp[len(wp) // 2]
    lat, lon, _ = sc.frame.local_to_geodetic(c[0], c[1], 0.0)
    fenced = sc.replace(**{"airspace.circles_geo": [{"lat_deg": float(lat), "lon_deg": float(lon), "radius_m": 250.0}]})
    mission = make_export(read_result(doc), params=params).mission
    mission = replace(mission, geofence=qgc_geofence(fenced))
    breaches = fence_breaches(mission)
    assert breaches and all("enters keep-out circle 1" in b for b in breaches)
    path = tmp_path / "breach.plan"
    write_qgc_plan(mission, path)
    capsys.readouterr()
    assert main(["upload", str(path), "--connect", "udpout:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "the mission would breach its own fence: the leg into item" in err and "enters keep-out circle 1 by" in err
    (tmp_path / "fenced.toml").write_text(scenario_to_toml(fenced))
    assert main(["fly", str(path), "--scenario", str(tmp_path / "fenced.toml"), "--connect", "udpout:127.0.0.1:9"]) == 2
    assert "the mission would breach its own fence" in capsys.readouterr().err
    # the plan made with the fence does not breach it
    planned = make_export(read_result(plan_scenario(fenced, params=params).doc), params=params).mission
    assert fence_breaches(planned) == []
