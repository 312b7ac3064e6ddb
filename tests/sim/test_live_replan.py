"""``fly --ais`` on sim-vehicle over real sockets: the served ship of examples/small_uav.toml turns 60 deg and slows
to 60 % mid-service, heard as NMEA over UDP (encoded with pyais, each report with its tag-block time, sent on the
vehicle's clock as a receiver forwards what it hears).  With ``--replan`` the new mission is on the vehicle within a
slot of the departure being detectable, read back equal, the vehicle never leaves AUTO, and the rate along the flown
path against the ship's *true* track (the generator's, not the live forecast) keeps the last re-plan's guarantee.
Without it fly only advises (the vehicle keeps the mission it was given), and the plan flown against the true track
falls below its guarantee: the case is real.  Lock-step at up to 100x: the same flight on a loaded machine.
(fly answers the vehicle's TIMESYNC while it uploads a re-plan, so an upload's wall time is flown at up to the
speed-up: at 250x a loaded machine's 0.1 s upload was 25 s of flight, past the re-plan's first waypoint.)"""

from __future__ import annotations

import csv
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mission_io.link import MavLink
from mission_io.schedule import read_schedule
from mission_io.transfer import TransferSettings, compare_missions, download_mission
from mission_io.vehicle_io import read_mission_file
from sim.comms import comms_at
from uavplan.app.cli import main
from uavplan.model.channel import link_model
from uavplan.model.scenario import load_scenario, scenario_to_toml
from uavplan.voyage.tracks import datetime_text

from ..campaigns import utc_s as utc_text_s
from ..conftest import free_udp_port
from ..live_ais import AisSender, turning_ship
from .test_vehicle import Served

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
MMSI = 367000001
pytestmark = pytest.mark.slow        # every test here is a served flight of several seconds

SPEEDUP = 100.0
TURN_AT_S = 100.0


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("live") / "plan"
    assert main(["plan", str(EXAMPLE), "--out", str(out), "--no-check"]) == 0
    return out


def _truth(sc, start: int, rows, tmp_path: Path) -> Path:
    """The scenario with the ship on its true track (what it did), as a file."""
    truth = sc.replace(**{"time.start_utc": datetime_text(start), "ship.track": rows, "ship.antenna_height_m": 5.0,
                          "ship.extrapolate_max_s": 3600.0})
    path = tmp_path / "truth.toml"
    path.write_text(scenario_to_toml(truth), encoding="utf-8")
    return path


def _fly(plan_dir: Path, out: Path, *extra: str, turn_deg: float = 60.0, refuse_uploads_in_flight: bool = False,
         turn_at_s: float = TURN_AT_S, before_s: float = 30.0):
    sc = load_scenario(EXAMPLE)
    start = int(time.time()) + 400
    lines, rows = turning_ship(sc, start_unix_s=start, turn_at_s=turn_at_s, turn_deg=turn_deg, slow_to=0.6, mmsi=MMSI,
                               before_s=before_s)
    served = Served(sc, speedup=SPEEDUP, lockstep=True)
    port = free_udp_port()
    v = served.vehicle
    sender = AisSender(port, lines, lambda: v.utc_boot_s + v.sim_t_s)
    if refuse_uploads_in_flight:     # once armed, the vehicle's mission protocol answers MISSION_COUNT with DENIED

        def refuse():
            while not v.core.armed:
                time.sleep(0.01)
            v.core.protocol.read_only = True

        threading.Thread(target=refuse, daemon=True).start()
    try:
        rc = main(["fly", str(plan_dir / "mission.plan"), "--scenario", str(plan_dir / "result.json"), "--connect",
                   f"udpin:127.0.0.1:{served.port}", "--arm", "--on-time", "--out", str(out), "--start-utc",
                   datetime_text(start), "--ais", f"udp://127.0.0.1:{port}", "--mmsi", str(MMSI), *extra])
        back = None
        if "--stop-at-mission-s" in extra:     # the vehicle's mission as it is now
            link = MavLink(f"udpin:127.0.0.1:{served.port}")
            try:
                target = link.wait_autopilot(timeout_s=5.0)
                back = download_mission(link, target, settings=TransferSettings())
            finally:
                link.close()
    finally:
        sender.stop()
        served.stop()
    assert rc == 0
    return sc, start, rows, json.loads((out / "fly.json").read_text()), back


def _flown(out: Path):
    t, pos, modes = [], [], []
    with open(out / "fly.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        if r["armed"] == "True" or r["armed"] == "1":
            modes.append(int(r["mode"]))
        if r["t_s"]:
            t.append(float(r["t_s"]))
            pos.append([float(r["east_m"]), float(r["north_m"]), float(r["up_m"])])
    return np.array(t), np.array(pos), modes


def _holds_on_the_truth(sc, start, rows, tmp_path: Path, out: Path, t, pos, last: dict) -> None:
    """The rate along the flown path against the ship's true track, from the last re-plan's first slot on, at least
    its guarantee (- 0.05); the interference within the limit (+ 0.1 dB)."""
    truth = load_scenario(_truth(sc, start, rows, tmp_path))
    sched = read_schedule(out / "replanned_power_schedule.csv")
    sel = (t >= last["from_slot"] * sc.time.slot_s) & (t < sc.time.slots * sc.time.slot_s)
    c = comms_at(link_model(truth), t[sel], pos[sel], np.array([r.t_s for r in sched]),
                 np.array([r.power_w for r in sched]))
    assert c.rate_bps_hz.min() >= last["guarantee_bps_hz"] - 0.05, (c.rate_bps_hz.min(), last)
    assert c.interference_dbm.max() <= sc.channel.interference_limit_dbm + 0.1


def test_a_ship_that_turns_and_slows_is_replanned_in_flight_and_the_new_guarantee_holds(plan_dir, tmp_path):
    out = tmp_path / "replan"
    sc, start, rows, doc, _ = _fly(plan_dir, out, "--replan")
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1
    assert doc["max_abs_error_from_4th_s"] < 2.0
    done = [r for r in doc["replans"] if r["uploaded"]]
    assert done and all(r["verified"] for r in done), doc["replans"]
    first = doc["replans"][0]
    assert TURN_AT_S <= first["detected_t_s"] <= TURN_AT_S + 6.0         # the first reports after the turn began
    for r in done:
        # the lock-stepped clock waits while fly computes: the vehicle flew on only during the transfer, at up to
        # SPEEDUP (a loaded machine's slower transfer is more vehicle seconds, not a late mission at 1x)
        assert r["on_vehicle_t_s"] - r["detected_t_s"] <= SPEEDUP * r["upload_s"] + 2.0, r
    t, pos, modes = _flown(out)
    assert modes and set(modes[len(modes) // 10:]) == {10}, set(modes)     # AUTO from the takeoff to the end
    last = done[-1]
    _holds_on_the_truth(sc, start, rows, tmp_path, out, t, pos, last)
    # the mission flown is in the output, and it is a mission a ground station reads
    joined = read_mission_file(out / "replanned.plan")
    assert len(joined.items) == last["items"]
    assert doc["ais"]["reports"] > 100 and doc["ais"]["dropped"] == 0
    assert doc["ais"]["warm_up_s"] is not None        # the envelope and the solver made ready before the flight
    track = [r for r in doc["ais_track"] if r.get("deviation_m") is not None]
    assert max(r["deviation_m"] for r in track) > 1000.0                 # the ship really left the forecast


def test_a_ship_that_turned_before_the_launch_is_replanned_on_the_ground(plan_dir, tmp_path):
    """The ship turned and slowed before the vehicle's launch: the departure is seen while fly waits to arm, and with
    the launch minutes away the whole service is planned again — its first waypoint and the transit to it too, the
    service start kept (a relief still takes over as planned), the launch moved by the new transit — because it
    guarantees more than the re-plan from the second timed waypoint would (both computed, said and recorded); it is
    uploaded on the ground, verified, the vehicle armed at the new launch, and it keeps its guarantee against the
    ship's true track from the service's first slot."""
    out = tmp_path / "ground"
    sc, start, rows, doc, _ = _fly(plan_dir, out, "--replan", turn_at_s=-360.0, before_s=700.0)
    done = [r for r in doc["replans"] if r["uploaded"]]
    assert done and all(r["verified"] for r in done), doc["replans"]
    first = done[0]
    launch_t_s = -doc["launch_lead_s"] + doc["launch_late_s"]                      # mission time of the arming
    assert first["detected_t_s"] < 0.0 and first["from_slot"] == 0 and first["whole"] == "used", first
    assert first["guarantee_bps_hz"] == first["whole_bps_hz"] > first["remainder_bps_hz"] + 1e-3, first
    assert all(r["on_vehicle_t_s"] < launch_t_s for r in done), (done, launch_t_s)   # each before the launch
    assert abs(doc["launch_late_s"]) < 1.0                                          # armed at the moved launch
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1
    timed = doc["waypoints"]
    assert abs(timed[0]["error_s"]) < 2.0                                           # the first arrival kept
    t, pos, _ = _flown(out)
    _holds_on_the_truth(sc, start, rows, tmp_path, out, t, pos, done[-1])


def test_without_replan_fly_only_advises_and_the_plan_falls_below_its_guarantee(plan_dir, tmp_path):
    out = tmp_path / "advice"
    sc, start, rows, doc, back = _fly(plan_dir, out, "--stop-at-mission-s", str(TURN_AT_S + 30.0))
    advice = doc["replans"]
    assert len(advice) == 1 and not advice[0]["uploaded"], advice
    assert advice[0]["guarantee_bps_hz"] > advice[0]["old_guarantee_live_bps_hz"]
    assert any("fly --replan uploads it" in e for e in doc["events"])
    # the vehicle still holds the mission it was given
    mission = read_mission_file(plan_dir / "mission.plan")
    assert back is not None and not compare_missions(mission.wire_items(), back, skip_first=True)
    # the plan flown (the simulator's flight of it) against the ship's true track: below its guarantee
    truth = _truth(sc, start, rows, tmp_path)
    main(["check", str(plan_dir / "mission.plan"), "--scenario", str(truth), "--out", str(tmp_path / "check")])
    check = json.loads((tmp_path / "check" / "check.json").read_text())
    guarantee = json.loads((plan_dir / "result.json").read_text())["min_rate_bps_hz"]
    assert check["min_rate_flown_bps_hz"] < guarantee - 0.5, (check["min_rate_flown_bps_hz"], guarantee)


def test_a_refused_upload_leaves_the_old_mission_flying_and_says_so(plan_dir, tmp_path):
    out = tmp_path / "refused"
    sc, _, _, doc, _ = _fly(plan_dir, out, "--replan", refuse_uploads_in_flight=True)
    tried = doc["replans"]
    assert tried and not any(r["uploaded"] for r in tried), tried
    failed = [r for r in tried if "upload failed" in r.get("error", "")]
    assert failed and all(r["restored"] for r in failed), tried
    assert all(b["detected_t_s"] - a["detected_t_s"] >= sc.time.slot_s - 1e-6 for a, b in zip(tried, tried[1:]))
    assert any("NOT uploaded" in e and "the old mission keeps flying" in e for e in doc["events"])
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1            # the old mission, flown through
    assert not (out / "replanned.plan").exists()


def test_a_recorded_voyage_replayed_from_a_file_keeps_the_plans_timeline(tmp_path):
    """The scenario planned for 2026-06-01T12:00Z, its ship's AIS recorded then (an NMEA file, tag-block times);
    flown now: ``--ais FILE`` replays the recording on the flight's clock — the plan's t = 100 s is the recording's —
    and the re-plan follows the turn as in the live case."""
    s0 = int(utc_text_s("2026-06-01T12:00:00Z"))
    sc = load_scenario(EXAMPLE).replace(**{"time.start_utc": "2026-06-01T12:00:00Z"})
    scenario = tmp_path / "recorded.toml"
    scenario.write_text(scenario_to_toml(sc.replace(
        **{"flight.params_file": str(EXAMPLE.parent / "arduplane_sitl_plane.parm")})), encoding="utf-8")
    plan = tmp_path / "plan"
    assert main(["plan", str(scenario), "--out", str(plan), "--no-check"]) == 0
    lines, rows = turning_ship(sc, start_unix_s=s0, turn_at_s=TURN_AT_S, turn_deg=60.0, slow_to=0.6, mmsi=MMSI)
    recording = tmp_path / "voyage.nmea"
    recording.write_text("".join(line + "\n" for _, line in lines), encoding="utf-8")
    served = Served(sc, speedup=SPEEDUP, lockstep=True)
    start = int(time.time()) + 400
    out = tmp_path / "fly"
    try:
        assert main(["fly", str(plan / "mission.plan"), "--scenario", str(plan / "result.json"), "--connect",
                     f"udpin:127.0.0.1:{served.port}", "--arm", "--on-time", "--out", str(out), "--start-utc",
                     datetime_text(start), "--ais", str(recording), "--mmsi", str(MMSI), "--replan"]) == 0
    finally:
        served.stop()
    doc = json.loads((out / "fly.json").read_text())
    done = [r for r in doc["replans"] if r["uploaded"]]
    assert done and all(r["verified"] for r in done)
    assert TURN_AT_S <= doc["replans"][0]["detected_t_s"] <= TURN_AT_S + 6.0
    track = [r for r in doc["ais_track"] if r["t_s"] is not None and 0 <= r["t_s"] <= 90]
    assert track and max(r["deviation_m"] for r in track) < 5.0      # before the turn: on the plan's forecast
    t, pos, _ = _flown(out)
    shifted = [[r[0] + (start - s0), *r[1:]] for r in rows]          # the truth on the flight's clock
    truth = load_scenario(_truth(sc.replace(**{"time.start_utc": ""}), start, shifted, tmp_path))
    sched = read_schedule(out / "replanned_power_schedule.csv")
    sel = (t >= done[-1]["from_slot"] * sc.time.slot_s) & (t < sc.time.slots * sc.time.slot_s)
    c = comms_at(link_model(truth), t[sel], pos[sel], np.array([r.t_s for r in sched]),
                 np.array([r.power_w for r in sched]))
    assert c.rate_bps_hz.min() >= done[-1]["guarantee_bps_hz"] - 0.05
