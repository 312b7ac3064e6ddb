"""``fly --ais --replan`` against real ArduPlane SITL: the served ship of examples/small_uav.toml turns 60 deg and slows
mid-service (NMEA over UDP); the re-planned remainder is uploaded while ArduPlane flies AUTO, read back equal, and
flown from the waypoint it was committed to — ArduPlane's own MISSION_CURRENT moving on to the new items, never
leaving AUTO — and the rate along the flown path against the ship's true track keeps the re-plan's guarantee."""

from __future__ import annotations

import csv
import json
import socket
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
from uavplan.model.scenario import load_scenario
from uavplan.voyage.tracks import datetime_text

from ..conftest import free_udp_port
from ..live_ais import turning_ship
from .conftest import SPEEDUP

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "small_uav.toml"
MMSI = 367000002


def _resend(port: int, lines, stop: threading.Event) -> None:
    """The whole recording every 2 s (a receiver's forwarder that does not know the vehicle's clock: fly takes each
    report when it is due on the vehicle's UTC and drops the repeats)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    while not stop.is_set():
        for k in range(0, len(lines), 8):
            sock.sendto("\r\n".join(ln for _, ln in lines[k:k + 8]).encode(), ("127.0.0.1", port))
        stop.wait(2.0)
    sock.close()


@pytest.mark.parametrize("turn_at_s, before_s", [(110.0, 30.0), (-360.0, 700.0)], ids=["in_flight", "on_the_ground"])
def test_sitl_flies_a_mission_replanned_for_a_ship_that_turns(tmp_path, sitl_factory, turn_at_s, before_s):
    """In flight: the remainder from the waypoint the vehicle is committed to.  On the ground (the ship turned six
    minutes before the service, while ArduPlane waits to arm): the whole service planned again, the launch moved by
    its new transit, uploaded and read back before the arming, ArduPlane armed at the moved launch."""
    sc = load_scenario(EXAMPLE)
    plan = tmp_path / "plan"
    assert main(["plan", str(EXAMPLE), "--out", str(plan), "--no-check"]) == 0
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    sitl = sitl_factory(home)
    start = int(time.time()) + 600                 # SITL's UTC runs at its speed-up from the wall clock at boot
    lines, rows = turning_ship(sc, start_unix_s=start, turn_at_s=turn_at_s, turn_deg=-60.0, slow_to=0.6, mmsi=MMSI,
                               before_s=before_s)
    port = free_udp_port()
    stop = threading.Event()
    sender = threading.Thread(target=_resend, args=(port, lines, stop), daemon=True)
    sender.start()
    out = tmp_path / "fly"
    try:
        rc = main(["fly", str(plan / "mission.plan"), "--scenario", str(plan / "result.json"), "--connect", sitl.url,
                   "--arm", "--arm-timeout", "300", "--on-time", "--out", str(out), "--max-time", "900",
                   "--start-utc", datetime_text(start), "--ais", f"udp://127.0.0.1:{port}", "--mmsi", str(MMSI),
                   "--replan"])
        link = MavLink(sitl.url2)
        try:
            target = link.wait_autopilot(timeout_s=30.0)
            back = download_mission(link, target, settings=TransferSettings())
        finally:
            link.close()
    finally:
        stop.set()
        sender.join(5.0)
    assert rc == 0
    doc = json.loads((out / "fly.json").read_text())
    done = [r for r in doc["replans"] if r["uploaded"]]
    replans = [(r["detected_t_s"], r["on_vehicle_t_s"], r["from_slot"], r["guarantee_bps_hz"]) for r in done]
    print(f"\nSITL re-plans: {replans}")
    assert done and all(r["verified"] for r in done), doc["replans"]
    if turn_at_s < 0.0:                    # on the ground: the whole service, on the vehicle before the arming
        launch_t_s = -doc["launch_lead_s"] + doc["launch_late_s"]
        assert done[0]["from_slot"] == 0 and done[0]["whole"] == "used", done[0]
        assert all(r["on_vehicle_t_s"] < launch_t_s for r in done if r["from_slot"] == 0), (done, launch_t_s)
        assert abs(doc["launch_late_s"]) < 2.0, doc["launch_late_s"]
    for r in done:
        # SITL runs free at SPEEDUP (it cannot be lock-stepped): the vehicle flew on while fly computed and uploaded,
        # SPEEDUP times the wall seconds that took (the compute and the transfer at a real flight's pace are
        # benchmarks/live_replan.py's figures), and the re-plan's first waypoint was chosen for that
        assert r["on_vehicle_t_s"] - r["detected_t_s"] <= SPEEDUP * (r["replan_s"] + r["upload_s"]) + 5.0, r
    assert doc["reached"] == doc["timed_waypoints"] == sc.time.slots + 1, doc["waypoints"]
    # the mission on ArduPlane after the flight is the one fly says it flew
    joined = read_mission_file(out / "replanned.plan")
    assert not compare_missions(joined.wire_items(), back, skip_first=True)
    modes, t, pos = [], [], []
    with open(out / "fly.csv", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if r["t_s"] and 0.0 <= float(r["t_s"]) < sc.time.slots * sc.time.slot_s:
                modes.append(int(r["mode"]))
                t.append(float(r["t_s"]))
                pos.append([float(r["east_m"]), float(r["north_m"]), float(r["up_m"])])
    assert set(modes) == {10}                                     # AUTO through the whole service
    truth = sc.replace(**{"time.start_utc": datetime_text(start), "ship.track": rows, "ship.antenna_height_m": 5.0,
                          "ship.extrapolate_max_s": 3600.0})
    sched = read_schedule(out / "replanned_power_schedule.csv")
    t, pos = np.array(t), np.array(pos)
    sel = t >= done[-1]["from_slot"] * sc.time.slot_s
    c = comms_at(link_model(truth), t[sel], pos[sel], np.array([r.t_s for r in sched]),
                 np.array([r.power_w for r in sched]))
    print(f"rate flown after the last re-plan {c.rate_bps_hz.min():.3f} "
          f"vs its guarantee {done[-1]['guarantee_bps_hz']}")
    assert c.rate_bps_hz.min() >= done[-1]["guarantee_bps_hz"] - 0.05
