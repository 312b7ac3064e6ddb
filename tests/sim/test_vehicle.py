"""``uavplan sim-vehicle`` and ``uavplan fly`` over real UDP sockets.

* The simulated vehicle takes an upload from ``uavplan upload`` and from MAVSDK's own client
  (MissionRaw), is armed and started by MAVSDK's Action/MissionRaw, and its telemetry follows
  the mission: the track it reports matches what ``uavplan check`` flies for the same mission
  (mean distance at the same instant, bar 30 m).
* ``uavplan fly --on-time`` keeps the timed waypoints on the plan's clock after a launch 20 s
  late (from the 4th on within 2 s) and in a head wind (better than without it); lost links
  and a vehicle leaving AUTO are reported and the monitor carries on.
"""

from __future__ import annotations

import json
import math
import re
import struct
import threading
import time

import numpy as np
import pytest

from mission_io.schedule import read_schedule
from mission_io.vehicle_io import read_mission_file
from sim.vehicle import PLANE_MODES, SimVehicle
from uavplan.app.cli import main
from uavplan.arduplane.flight import Flight, fly_mission
from uavplan.model.scenario import load_scenario
from uavplan.model.vehicle import params_for

from ..conftest import FIXTURES, LIVENESS_WALL_S, LOCKSTEP_PATIENCE_S, free_udp_port

SMALL = FIXTURES / "sitl" / "small_uav"
SPEEDUP = 40.0
ON_TIME_SPEEDUP = 1000.0
"""The closed-loop flights run in lock-step (``SimVehicle(lockstep=True)``: the vehicle's clock never more than 0.2 s
of simulated time past the ground station's last TIMESYNC answer), so the speedup is only the upper bound and the
result does not depend on the machine's load.  Free running, every millisecond the ground station (in this process,
sharing its GIL) fell behind was SPEEDUP milliseconds of simulated time: at 40x a loaded 2-core machine missed the
2 s bar one run in three, and 20x took 38 s a flight."""
TRACK_SPEEDUP = 80.0
"""The track read by the test's own link, in lock-step: a locked clock sends its telemetry on simulated time (1 Hz
GLOBAL_POSITION_INT, about 250 rows in the 250 s compared)."""


def _home(sc):
    frame = sc.frame
    return frame, tuple(float(v) for v in frame.local_to_geodetic(*sc.launch_site_m))


class Served:
    """A SimVehicle running in a thread, sending to a ground station on a free UDP port."""

    def __init__(self, scenario, *, speedup=SPEEDUP, wind=(0.0, 0.0), lockstep=False, battery_drain=1.0):
        self.port = free_udp_port()
        frame, home = _home(scenario)
        self.vehicle = SimVehicle(f"udpout:127.0.0.1:{self.port}", params_for(scenario), home=home, speedup=speedup,
                                  wind_en_m_s=wind, lockstep=lockstep, lockstep_patience_s=LOCKSTEP_PATIENCE_S,
                                  battery_drain=battery_drain)
        self.thread = threading.Thread(target=self.vehicle.run, daemon=True)
        self.thread.start()

    def stop(self):
        self.vehicle.stop()
        self.thread.join(5.0)


@pytest.fixture(scope="module")
def small():
    sc = load_scenario(SMALL / "scenario.toml")
    return sc, read_mission_file(SMALL / "mission.plan")


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory):
    """A fresh plan of examples/small_uav.toml (mission.plan + power_schedule.csv), exported only."""
    from pathlib import Path

    out = tmp_path_factory.mktemp("small") / "plan"
    example = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
    assert main(["plan", str(example), "--out", str(out), "--no-check"]) == 0
    return example, out


def test_live_rtl_loiters_at_home_on_the_commanded_circle(small):
    """ArduPlane circles home after RTL (AP_L1_Control::update_loiter) instead of ending the
    flight: a steady circle about home near the loiter radius (WP_LOITER_RAD x EAS2TAS^2; the
    PD law settles a little wide because the airframe turns with lift = weight, PERF_TURN_LOAD 0)."""
    sc, mission = small
    frame, _ = _home(sc)
    p = params_for(sc)
    f = Flight(mission, frame, p, live=True)
    seen_loiter = False
    radii = []
    while f.t_s < 2400.0:
        if f.step():
            f.complete()
        if f.runner.mode == "loiter":
            seen_loiter = True
        if seen_loiter and f.runner.loiter_center is not None:
            c = f.runner.loiter_center
            radii.append(math.hypot(f.ac.north_m - c[0], f.ac.east_m - c[1]))
        if len(radii) > 6000:     # two minutes on the circle
            break
    assert seen_loiter and not f.ended, f.ended
    settled = np.array(radii[3000:])
    expected = p.WP_LOITER_RAD * f.ac.eas2tas(p) ** 2
    assert expected <= float(np.mean(settled)) < 1.2 * expected, (np.mean(settled), expected)
    assert float(np.ptp(settled)) < 0.05 * expected
    c = f.runner.loiter_center
    assert math.hypot(c[0] - f.home[1], c[1] - f.home[0]) < 1e-6


@pytest.mark.slow
def test_uavplan_upload_to_sim_vehicle_and_its_track_matches_the_check(small, tmp_path, capsys):
    """Upload with the CLI (verified by read-back), arm in AUTO over MAVLink, and compare the
    reported GLOBAL_POSITION_INT track with the check's flight of the same mission."""
    from mission_io.link import MavLink

    sc, mission = small
    served = Served(sc, speedup=TRACK_SPEEDUP, lockstep=True)     # the test's link answers its TIMESYNC requests
    try:
        # --timeout at loopback's pace: the plan is for a calibrated pitot, and the vehicle (as ArduPilot before 4.7)
        # does not answer a request for SITL's SIM_ARSPD_RATIO: the check waits out its whole patience
        rc = main(["upload", str(SMALL / "mission.plan"), "--connect", f"udpin:127.0.0.1:{served.port}", "--json",
                   "--timeout", "0.2"])
        report = json.loads(capsys.readouterr().out)
        assert rc == 0 and report["status"] == "ok", report
        assert len(served.vehicle.protocol.mission) == len(mission.wire_items())
        link = MavLink(f"udpin:127.0.0.1:{served.port}")
        try:
            target = link.wait_autopilot(timeout_s=5.0)
            assert (target.autopilot, target.vehicle_type) == (3, 1)       # ArduPilot, fixed wing
            link.mav.command_long_send(1, 1, 176, 0, 1, PLANE_MODES["AUTO"], 0, 0, 0, 0, 0)
            assert link.recv(["COMMAND_ACK"], 3.0).result == 0
            link.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            assert link.recv(["COMMAND_ACK"], 3.0).result == 0
            t_arm = served.vehicle.arm_t_s
            frame, _ = _home(sc)
            rows, reached = [], []
            deadline = time.monotonic() + LIVENESS_WALL_S
            while time.monotonic() < deadline and served.vehicle.sim_t_s - t_arm < 250.0:
                msg = link.recv(["GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED"], 0.5)
                if msg is None:
                    continue
                if msg.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(msg.seq)
                    continue
                e, n, u = frame.geodetic_to_local(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)
                rows.append((msg.time_boot_ms / 1000.0 - t_arm, float(e), float(n), float(u)))
        finally:
            link.close()
    finally:
        served.stop()
    track = fly_mission(mission, frame, params_for(sc), record_every=1)
    got = np.array([r for r in rows if 0.0 < r[0] < 250.0])
    assert len(got) > 100
    ref = np.column_stack([np.interp(got[:, 0], track.t_s, track.pos_local_m[:, k]) for k in range(3)])
    dist = np.linalg.norm(got[:, 1:] - ref, axis=1)
    assert float(np.mean(dist)) < 30.0, float(np.mean(dist))
    # ArduPilot's one reached index per channel, overwritten by the DO_CHANGE_SPEED that completes right
    # after each NAV item (GCS::send_mission_item_reached_message, Plane::verify_command_callback): the
    # ground station hears the DO items' seqs 2, 4, 6 for the takeoff (1) and the waypoints 3 and 5
    kinds = {k: int(it.command) for k, it in enumerate(mission.wire_items())}
    assert reached[:3] == [2, 4, 6] and all(kinds[s] == 178 for s in reached[:3]), reached


@pytest.mark.slow
def test_mavsdk_client_uploads_arms_starts_and_follows(small):
    """MAVSDK's Python API as the ground station: MissionRaw upload, Action arm, MissionRaw
    start (AUTO), mission progress and Telemetry position from the simulated vehicle."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission_raw import MissionItem as RawItem
    from mavsdk.plugins.mission_raw import MissionRaw
    from mavsdk.plugins.telemetry import Telemetry

    sc, mission = small
    # free-running at x20 (MAVSDK does not answer the vehicle's TIMESYNC requests): MAVSDK's cached fix, compared
    # within 1e-3 deg (~90 m) below, lags the vehicle by its age and a scheduling stall at 20 x 22 m/s
    served = Served(sc, speedup=20.0)
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{served.port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None and system.is_connected()
        raw, action, telemetry = MissionRaw(system), Action(system), Telemetry(system)
        items = []
        for seq, it in enumerate(mission.wire_items()):
            items.append(RawItem(seq=seq, frame=it.frame, command=it.command, current=int(seq == 0), autocontinue=1,
                                 param1=it.param1 or 0.0, param2=it.param2 or 0.0, param3=it.param3 or 0.0,
                                 param4=it.param4 or 0.0, x=round((it.latitude_deg or 0.0) * 1e7),
                                 y=round((it.longitude_deg or 0.0) * 1e7), z=it.altitude_m or 0.0, mission_type=0))
        raw.upload_mission(items)
        stored = served.vehicle.protocol.mission
        assert len(stored) == len(items)
        assert [r[1] for r in stored[1:]] == [it.command for it in items[1:]]
        progress = []
        raw.subscribe_mission_progress(lambda p, _ud: progress.append((p.current, p.total)))
        action.arm()
        raw.start_mission()
        assert served.vehicle.armed and served.vehicle.mode == "AUTO"
        deadline = time.monotonic() + LIVENESS_WALL_S
        while time.monotonic() < deadline and not any(c >= 5 for c, _ in progress):
            time.sleep(0.2)
        assert any(c >= 5 for c, _ in progress), progress
        assert progress[-1][1] == len(items)
        pos = telemetry.position()
        lat, lon, _ = served.vehicle.position_geo()
        assert abs(pos.latitude_deg - lat) < 1e-3 and abs(pos.longitude_deg - lon) < 1e-3
        assert pos.relative_altitude_m > 50.0     # climbed out of the takeoff
    finally:
        sdk.destroy()
        served.stop()


def _fly(plan_dir, example, served, out, *extra):
    rc = main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect",
               f"udpin:127.0.0.1:{served.port}", "--arm", "--out", str(out), "--max-time", str(LIVENESS_WALL_S),
               *extra])
    assert rc == 0
    return json.loads((out / "fly.json").read_text())


@pytest.mark.slow
def test_on_time_recovers_a_20_s_late_launch(small_plan, tmp_path):
    """Bar: launched 20 s late, every timed waypoint from the 4th on within 2 s of plan."""
    example, plan_dir = small_plan
    sc = load_scenario(example)
    served = Served(sc, speedup=ON_TIME_SPEEDUP, lockstep=True)
    try:
        doc = _fly(plan_dir, example, served, tmp_path / "late", "--on-time", "--arm-late-s", "20")
    finally:
        served.stop()
    assert doc["launch_late_s"] >= 19.9
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1
    assert doc["max_abs_error_from_4th_s"] < 2.0, [w["error_s"] for w in doc["waypoints"]]
    results = [c["result"] for c in doc["speed_commands"]]      # from the vehicle's COMMAND_ACKs
    assert results and set(results) <= {"ACCEPTED", None} and results.count(None) <= 2, results
    rows = (tmp_path / "late" / "fly.csv").read_text().splitlines()
    assert rows[0].startswith("t_vehicle_s,t_s,lat_deg") and len(rows) > 100
    assert (tmp_path / "late" / "fly.png").stat().st_size > 10_000
    # the check reads the log: the recorded flight, judged on the plan's clock, passes
    rc = main(["check", str(plan_dir / "mission.plan"), "--scenario", str(example), "--flown",
               str(tmp_path / "late" / "fly.csv"), "--out", str(tmp_path / "check")])
    check = json.loads((tmp_path / "check" / "check.json").read_text())
    assert rc == 0 and check["verdict"] == "PASS", check["reasons"]
    assert check["min_rate_flown_bps_hz"] >= check["min_rate_planned_bps_hz"]


@pytest.mark.slow
def test_on_time_in_a_head_wind_beats_the_open_loop_mission(small_plan, tmp_path):
    """A 2 m/s wind from the east (against the transit): open loop, the mission arrives late by
    more than the check's timing tolerance; with --on-time within it, and far better."""
    example, plan_dir = small_plan
    sc = load_scenario(example)
    results = {}
    for name, extra in (("open", ()), ("on_time", ("--on-time",))):     # both in lock-step: fly answers either way
        served = Served(sc, wind=(-2.0, 0.0), speedup=ON_TIME_SPEEDUP, lockstep=True)
        try:
            results[name] = _fly(plan_dir, example, served, tmp_path / name, *extra)
        finally:
            served.stop()
    open_loop, closed = results["open"]["max_abs_error_s"], results["on_time"]["max_abs_error_s"]
    assert open_loop > 10.0, open_loop
    assert closed < 5.0 and closed < open_loop / 4, (closed, open_loop)
    # the open-loop flight, checked from its log, fails on its timing and the rate the ship got
    rc = main(["check", str(plan_dir / "mission.plan"), "--scenario", str(example), "--flown",
               str(tmp_path / "open" / "fly.csv"), "--out", str(tmp_path / "check")])
    check = json.loads((tmp_path / "check" / "check.json").read_text())
    assert rc == 3 and check["verdict"] == "FAIL"
    assert any("off plan" in r for r in check["reasons"]), check["reasons"]
    assert check["min_rate_flown_bps_hz"] < check["min_rate_planned_bps_hz"] - 0.05


@pytest.mark.slow
def test_lost_link_and_leaving_auto_are_reported(small_plan, tmp_path):
    example, plan_dir = small_plan
    sc = load_scenario(example)
    served = Served(sc)
    v = served.vehicle
    events = []

    def flown(sim_s: float, wall_s: float = 0.0) -> None:
        """Wait until the vehicle has flown ``sim_s`` more simulated seconds (and at least ``wall_s`` have passed)."""
        t_end, wall_end = v.sim_t_s + sim_s, time.monotonic() + wall_s
        while v.sim_t_s < t_end or time.monotonic() < wall_end:
            time.sleep(0.02)

    def saboteur():
        while v.flight is None or v.flight.current_seq is None or v.flight.current_seq < 9:
            time.sleep(0.05)
        v.endpoint.mute = True          # the radio goes quiet; the aircraft flies on
        flown(20.0, wall_s=1.5)         # silence past --link-lost 1 (wall seconds: a link's silence is the wall's)
        v.endpoint.mute = False
        flown(20.0)                     # fly hears the link back (20 heartbeats)
        v._set_mode(PLANE_MODES["RTL"])
        events.append("rtl")
        flown(20.0)                     # fly hears RTL's heartbeats, then the flight ends
        v.core.arm(False, force=True)
        events.append("disarmed")

    threading.Thread(target=saboteur, daemon=True).start()
    try:
        rc = main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect",
                   f"udpin:127.0.0.1:{served.port}", "--arm", "--on-time", "--out", str(tmp_path / "f"),
                   "--link-lost", "1", "--max-time", str(LIVENESS_WALL_S)])
    finally:
        served.stop()
    assert rc == 0 and events == ["rtl", "disarmed"]
    doc = json.loads((tmp_path / "f" / "fly.json").read_text())
    text = " | ".join(doc["events"])
    assert "link lost" in text and "link back" in text, text
    assert "left AUTO (mode 11)" in text, text
    assert text.index("left AUTO (mode 11)") < text.index("the vehicle disarmed"), text


@pytest.mark.slow
@pytest.mark.parametrize("fault, needle", [
    ("arm", r"the vehicle refused to arm for 1 s, to 20\d\d-\d\d-\d\dT[\d:.]+Z \(FAILED\)"),   # its clock's UTC
    ("mode", r"the vehicle refused AUTO \(DENIED\)"),
    ("silent", r"no COMMAND_ACK for command 176 after 3 attempts")])
def test_a_vehicle_that_refuses_is_one_line_exit_4(small_plan, tmp_path, capsys, fault, needle):
    """The mission is uploaded and verified, then the vehicle refuses: one line, exit 4, nothing written."""
    example, plan_dir = small_plan
    served = Served(load_scenario(example))
    if fault == "arm":
        served.vehicle.core.prearm_failure = "Battery 1 below minimum arming voltage"    # a check that never passes
    elif fault == "mode":
        served.vehicle.core.set_mode = lambda number: 2
    else:                                                      # commands are never answered
        handle = served.vehicle._handle
        served.vehicle._handle = lambda msg: None if msg.get_type() == "COMMAND_LONG" else handle(msg)
    try:
        rc = main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect",
                   f"udpin:127.0.0.1:{served.port}", "--arm", "--arm-timeout", "1", "--out", str(tmp_path / "f")])
    finally:
        served.stop()
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4 and len(err) == 1 and re.search(needle, err[0]), err
    assert not (tmp_path / "f").exists()


@pytest.mark.slow
def test_wind_message_as_arduplane_sends_it_and_plan_wind_from(small, tmp_path, capsys):
    """sim-vehicle sends WIND (168) as GCS_MAVLINK_Plane::send_wind: zero before it flies; in flight
    the direction the wind blows from in ArduPilot's -180..180 convention and the speed.  ``uavplan
    wind`` reads it, and ``plan --wind-from`` plans for it."""
    from mission_io.link import MavLink

    sc, mission = small
    served = Served(sc, wind=(4.0, -3.0), speedup=20.0)       # towards east-south-east: from 306.87 deg
    url = f"udpin:127.0.0.1:{served.port}"
    try:
        assert main(["upload", str(SMALL / "mission.plan"), "--connect", url, "--json", "--timeout", "0.2"]) == 0
        capsys.readouterr()
        assert main(["wind", "--connect", url, "--duration", "1"]) == 4          # on the ground: no estimate
        assert "estimates the wind only in flight" in capsys.readouterr().err
        link = MavLink(url)
        try:
            link.wait_autopilot(timeout_s=5.0)
            link.mav.command_long_send(1, 1, 176, 0, 1, PLANE_MODES["AUTO"], 0, 0, 0, 0, 0)
            assert link.recv(["COMMAND_ACK"], 3.0).result == 0
            link.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            assert link.recv(["COMMAND_ACK"], 3.0).result == 0
            deadline, msg = time.monotonic() + LIVENESS_WALL_S, None
            while time.monotonic() < deadline:
                got = link.recv(["WIND"], 1.0)
                if got is not None and got.speed > 0:
                    msg = got
                    break
        finally:
            link.close()
        assert msg is not None
        # the meteorological direction, from the vector itself: it blows towards atan2(east, north)
        towards_deg = math.degrees(math.atan2(4.0, -3.0))
        assert msg.direction == pytest.approx(towards_deg - 180.0, abs=1e-3)     # -53.13: ArduPilot's -180..180
        assert msg.speed == pytest.approx(5.0, abs=1e-4)
        assert main(["wind", "--connect", url, "--duration", "1", "--json"]) == 0
        wind = json.loads(capsys.readouterr().out)
        assert wind["wind_en_m_s"] == pytest.approx([4.0, -3.0], abs=1e-3)
        assert wind["wind_from_deg"] == pytest.approx(towards_deg + 180.0, abs=0.01)
        out = tmp_path / "plan"
        assert main(["plan", str(SMALL / "scenario.toml"), "--wind-from", url, "--wind-duration", "1", "--no-check",
                     "--out", str(out)]) == 0
    finally:
        served.stop()
    weather = json.loads((out / "result.json").read_text())["scenario"]["weather"]
    assert weather["wind_en_m_s"] == pytest.approx([4.0, -3.0], abs=1e-3)
    assert weather["source"].startswith("vehicle 1 WIND via udpin:")


def test_upload_and_fly_refuse_a_mission_planned_for_another_vehicle(small_plan, tmp_path, capsys):
    """sim-vehicle serving another airframe than the plan's (a lower AIRSPEED_MAX, a weaker climb): upload
    and fly read its parameters first and refuse, naming each difference and the airspeed commands it
    would refuse; --force goes on."""
    from uavplan.model.vehicle import AutopilotParams

    example, plan_dir = small_plan
    sc = load_scenario(example)
    planned = params_for(sc)
    other = AutopilotParams(**{**planned.as_dict(), "AIRSPEED_MAX": 20.0, "TECS_CLMB_MAX": 3.0})
    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", other, home=_home(sc)[1], speedup=SPEEDUP)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    url = f"udpin:127.0.0.1:{port}"
    try:
        differing = ["AIRSPEED_MAX", "TECS_CLMB_MAX"]
        assert main(["upload", str(plan_dir / "mission.plan"), "--connect", url]) == 2   # result.json beside it
        err = capsys.readouterr().err
        assert "the vehicle will not fly this mission as planned" in err and "--force" in err
        for name in differing:
            assert f"{name}: the plan was made for {getattr(planned, name):g}, the vehicle has" in err, (name, err)
        assert "airspeed commands are outside the vehicle's AIRSPEED_MIN/MAX" in err        # legs up to 23 m/s
        assert len(vehicle.protocol.mission) <= 1                            # nothing was uploaded
        assert main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect", url, "--arm",
                     "--out", str(tmp_path / "f")]) == 2
        assert "the vehicle will not fly this mission as planned" in capsys.readouterr().err
        assert main(["upload", str(plan_dir / "mission.plan"), "--connect", url, "--force", "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["vehicle_check"]["checked"] and report["vehicle_check"]["differences"]
    finally:
        vehicle.stop()
        thread.join(5.0)


@pytest.mark.slow
def test_check_judges_a_telemetry_log_a_ground_station_recorded(small_plan, tmp_path, capsys):
    """A .tlog recorded by a pymavlink ground station (as MAVProxy records one) while sim-vehicle flies
    the plan: check --flown judges it on the plan's clock from the arming in the log, every timed
    waypoint reached on time, the same verdict as the simulated check of the mission."""
    from mission_io.link import MavLink
    from mission_io.transfer import TransferSettings
    from mission_io.vehicle_io import upload_and_verify

    example, plan_dir = small_plan
    sc = load_scenario(example)
    mission = read_mission_file(plan_dir / "mission.plan")
    served = Served(sc, speedup=ON_TIME_SPEEDUP, lockstep=True)     # MavLink answers the vehicle's TIMESYNC
    tlog = tmp_path / "flight.tlog"
    try:
        link = MavLink(f"udpin:127.0.0.1:{served.port}")
        fh = open(tlog, "wb")
        post = link.conn.post_message

        def record(msg):        # a tlog: each message's bytes after an 8-byte big-endian UNIX time [us]
            fh.write(struct.pack(">Q", int(time.time() * 1e6)) + msg.get_msgbuf())
            post(msg)

        link.conn.post_message = record
        try:
            upload_and_verify(mission, link, settings=TransferSettings(), wait_s=5.0)
            link.mav.command_long_send(1, 1, 511, 0, 42, 2e5, 0, 0, 0, 0, 0)      # MISSION_CURRENT at 5 Hz
            link.mav.command_long_send(1, 1, 176, 0, 1, PLANE_MODES["AUTO"], 0, 0, 0, 0, 0)
            link.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            last_timed = int(max(r.seq for r in read_schedule(plan_dir / "power_schedule.csv")))
            deadline = time.monotonic() + LIVENESS_WALL_S
            while time.monotonic() < deadline:
                msg = link.recv(["MISSION_CURRENT"], 0.5)
                if msg is not None and msg.seq > last_timed + 1:
                    break
        finally:
            fh.close()
            link.close()
    finally:
        served.stop()
    code = main(["check", str(plan_dir / "mission.plan"), "--scenario", str(example), "--flown", str(tlog),
                 "--out", str(tmp_path / "chk")])
    assert code == 0, capsys.readouterr()
    doc = json.loads((tmp_path / "chk" / "check.json").read_text())
    timed = [w for w in doc["waypoints"] if w["planned_t_s"] is not None]
    assert len(timed) == sc.time.slots + 1 and all(w["error_s"] is not None for w in timed)
    assert max(abs(w["error_s"]) for w in timed) < 2.0, [w["error_s"] for w in timed]
    assert doc["verdict"] == "PASS" and doc["min_rate_flown_bps_hz"] >= doc["min_rate_planned_bps_hz"] - 0.05
    assert any("flight.tlog" in n for n in doc["notes"])


@pytest.mark.slow
def test_a_battery_draining_30_percent_fast_is_warned_before_bingo_and_comes_home_with_its_reserve(tmp_path):
    """The founders' bar.  examples/small_uav.toml on SITL's plane with a 2 300 mAh pack (the plan and the vehicle):
    the plan draws about 1 620 mAh with a 460 mAh reserve; a battery that drains 30 % faster would land with about
    180.  ``fly --bingo-rtl`` warns that the consumption runs ahead of the plan before the bingo point, commands RTL
    at bingo, and the vehicle is home with at least its reserve (what sim-vehicle's battery says, not fly's
    estimate)."""
    from pathlib import Path

    source = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
    example = tmp_path / "small_uav.toml"
    example.write_text(source.read_text(encoding="utf-8").replace(
        'params_file = "arduplane_sitl_plane.parm"', f'params_file = "{source.parent / "arduplane_sitl_plane.parm"}"')
        + "\n[battery]\ncapacity_mah = 2300.0\n", encoding="utf-8")
    plan_dir = tmp_path / "plan"
    assert main(["plan", str(example), "--out", str(plan_dir), "--no-check"]) == 0
    sc = load_scenario(example)
    plan = json.loads((plan_dir / "result.json").read_text())["endurance"]
    assert plan["capacity_mah"] == 2300.0 and plan["margin_mah"] > 0                  # the plan fits
    assert plan["consumed_mah"] * 1.3 > plan["capacity_mah"] - plan["reserve_mah"]      # the drained one would not
    served = Served(sc, speedup=ON_TIME_SPEEDUP, lockstep=True, battery_drain=1.3)
    try:
        doc = _fly(plan_dir, example, served, tmp_path / "f", "--bingo-rtl", "--until", "home")
        left_home = served.vehicle.battery.remaining_mah
        mode = served.vehicle.mode
    finally:
        served.stop()
    events = doc["events"]
    ahead = next(i for i, e in enumerate(events) if e.startswith("battery:") and "ahead of the plan" in e)
    bingo = next(i for i, e in enumerate(events) if e.startswith("BINGO"))
    assert ahead < bingo, events
    assert any(e.startswith("--bingo-rtl: RTL commanded (ACCEPTED)") for e in events), events
    assert mode == "RTL" and doc["battery"]["bingo"] and doc["battery"]["rtl_at_s"] > 0
    assert left_home >= plan["reserve_mah"], (left_home, plan["reserve_mah"])
    assert 1.2 < doc["battery"]["drain_ratio"] < 1.45            # fly measured the drain: 1.3
    rows = (tmp_path / "f" / "fly.csv").read_text().splitlines()
    assert "consumed_mah" in rows[0] and "bingo_in_s" in rows[0]
    # the check of the recorded flight compares the vehicle's own battery record with the energy model along the
    # flown path: sim-vehicle drew 1.3 x the model (its own integration of its own state, 0.2 s steps; the check's
    # of the 5 Hz telemetry)
    assert main(["check", str(plan_dir / "mission.plan"), "--scenario", str(example), "--flown",
                 str(tmp_path / "f" / "fly.csv"), "--out", str(tmp_path / "c")]) == 3     # it turned home early
    record = json.loads((tmp_path / "c" / "check.json").read_text())["endurance"]["battery_record"]
    assert record["measured_over_model"] == pytest.approx(1.3, rel=0.05), record


@pytest.mark.slow
def test_fly_no_upload_reads_the_vehicles_mission_back_and_compares(small_plan, tmp_path, capsys):
    """``fly --no-upload``: the vehicle's mission is read back and compared with the file — another mission on the
    vehicle is refused (exit 4, nothing uploaded, the fix named); the same one is followed (here until the
    monitor's patience for a pilot who never arms runs out: exit 4 saying so, after the match was said)."""
    example, plan_dir = small_plan
    sc = load_scenario(example)
    port = free_udp_port()
    vehicle = SimVehicle(f"udpout:127.0.0.1:{port}", params_for(sc), home=_home(sc)[1], speedup=SPEEDUP)
    thread = threading.Thread(target=vehicle.run, daemon=True)
    thread.start()
    url = f"udpin:127.0.0.1:{port}"
    try:
        mission = read_mission_file(plan_dir / "mission.plan")
        other = type(mission)(items=mission.items[:-2], home=mission.home, flavour=mission.flavour)
        vehicle.core.load_mission(other)
        stored = list(vehicle.core.mission_rows)
        capsys.readouterr()
        assert main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect", url,
                     "--no-upload", "--out", str(tmp_path / "a"), "--max-time", "3"]) == 4
        err = capsys.readouterr().err
        assert "the vehicle's mission differs from" in err and "upload it (drop --no-upload)" in err
        assert vehicle.core.mission_rows == stored and not (tmp_path / "a").exists()
        vehicle.core.load_mission(mission)
        assert main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(example), "--connect", url,
                     "--no-upload", "--out", str(tmp_path / "b"), "--max-time", "3"]) == 4
        out = capsys.readouterr()
        assert f"the vehicle's mission matches {plan_dir / 'mission.plan'}" in out.out
        assert "the vehicle was not armed" in out.err
    finally:
        vehicle.stop()
        thread.join(5.0)
