"""A campaign flown: two vehicles of one ``uavplan sim-vehicle --count 2`` (system ids 1 and 2, a link each), the
campaign by ``uavplan fly campaign.json --arm --on-time`` (each sortie on its vehicle, armed at the launch campaign.json
gives it, the handover said as the relief reaches its station); each recorded flight judged by ``uavplan check
--flown``.  The ship's rate along both recorded tracks
is at least the guarantee - 0.1 bit/s/Hz, each timed waypoint from the 4th on within 2 s, and the relief reaches its
first service waypoint before the handover instant (both vehicles' clocks are UTC, as GPS gives real ones)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import pytest

from uavplan.app.cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "fleet_small_uav.toml"
SPEEDUP = 200.0
RELAND_SPEEDUP = 20.0
"""Between a vehicle's two sorties one fly process ends and the next starts: the vehicle's clock is held for 3 s wall
(lock-step) and then runs free — at x20 a slow start costs seconds of the 24 s from landing to the next launch, at
x200 minutes."""


def _free_port_pair() -> int:
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port >= 65535:
                continue
            try:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b:
                    b.bind(("127.0.0.1", port + 1))
                    return port
            except OSError:
                continue
    raise RuntimeError("no two free UDP ports in a row")


def _utc_s(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


@pytest.mark.slow
def test_two_vehicles_fly_a_campaign_through_its_handover(tmp_path):
    start = datetime.fromtimestamp(round(time.time()) + 420, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    text = EXAMPLE.read_text(encoding="utf-8")
    text = text.replace("slots = 120\n", f'slots = 40\nstart_utc = "{start}"\n')
    text = text.replace('handover_s = 30.0', "handover_s = 30.0\nsortie_service_s = 220.0")
    text = text.replace('params_file = "arduplane_sitl_plane.parm"',
                        f'params_file = "{EXAMPLE.parent / "arduplane_sitl_plane.parm"}"')
    scenario = tmp_path / "fleet.toml"
    scenario.write_text(text, encoding="utf-8")
    out = tmp_path / "campaign"
    assert main(["campaign", str(scenario), "--out", str(out), "--no-check"]) == 0
    doc = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2] and len(doc["handovers"]) == 1
    guarantee = doc["min_rate_bps_hz"]

    port = _free_port_pair()
    first = out / "sortie_01"
    # fly first, listening; then the vehicles: lock-step from their first second, so the clocks run as fast as
    # fly keeps up (not faster: SPEEDUP is the ceiling) on a loaded machine too
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect",
                            f"udpin:127.0.0.1:{port}", "--arm", "--on-time", "--wait", "30", "--out",
                            str(tmp_path / "fly")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    vehicles = subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--count", "2", "--connect",
                                 f"udpout:127.0.0.1:{port}", "--scenario", str(first / "result.json"), "--speedup",
                                 str(SPEEDUP), "--lockstep", "--quiet", "--duration", "600"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        stdout, stderr = fly.communicate(timeout=540)
    finally:
        vehicles.terminate()
        vehicles.communicate(timeout=30)
    assert fly.returncode == 0, stdout[-4000:] + stderr[-2000:]
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    assert report["verdict"] == "PASS" and report["handovers"][0]["relief_on_station_before"]
    told = [line for line in stdout.splitlines() if line.startswith("handover to sortie 02")]
    assert len(told) == 1 and "the relief is on station" in told[0], stdout[-3000:]   # said as it happened
    logs = stdout.split("[sortie 02]", 1)
    arrivals = []
    for k, s in enumerate(doc["sorties"]):
        d = out / s["dir"]
        assert main(["check", str(d / "mission.plan"), "--scenario", str(d / "result.json"), "--flown",
                     str(tmp_path / "fly" / s["dir"] / "fly.csv"), "--out", str(tmp_path / f"check_{k + 1}")]) in (0, 3)
        chk = json.loads((tmp_path / f"check_{k + 1}" / "check.json").read_text(encoding="utf-8"))
        flown = json.loads((tmp_path / "fly" / s["dir"] / "fly.json").read_text(encoding="utf-8"))
        assert flown["system_id"] == s["system_id"] == k + 1
        assert chk["min_rate_flown_bps_hz"] >= guarantee - 0.1, (k, chk["reasons"])
        timed = [w for w in chk["waypoints"] if w["planned_t_s"] is not None and w["planned_t_s"] >= 0]
        late = [(w["seq"], w["error_s"]) for w in timed[3:] if w["error_s"] is None or abs(w["error_s"]) > 2.0]
        assert not late, (k, late, logs[k][-2000:])
        arrivals.append(_utc_s(timed[0]["arrival_utc"]))
    handover = _utc_s(doc["handovers"][0]["at_utc"])
    assert arrivals[1] < handover                   # the relief on station before the outgoing vehicle leaves


@pytest.mark.slow
def test_a_vehicle_lands_and_flies_its_next_sortie(tmp_path):
    """Three vehicles for four sorties: vehicle 1 lands after sortie 1 ([launch] recovery = "land"), is given sortie
    4's mission on the ground, armed at its launch and flies it on time; every sortie's fly succeeds."""
    start = datetime.fromtimestamp(round(time.time()) + 420, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    text = EXAMPLE.read_text(encoding="utf-8")
    text = text.replace("slots = 120\n", f'slots = 70\nstart_utc = "{start}"\n')
    text = text.replace("turnaround_s = 300.0", "turnaround_s = 0.0\nsortie_service_s = 220.0")
    text = text.replace('params_file = "arduplane_sitl_plane.parm"',
                        f'params_file = "{EXAMPLE.parent / "arduplane_sitl_plane.parm"}"')
    text += '\n[launch]\nposition_m = [2500.0, 300.0, 0.0]\nrecovery = "land"\n'
    scenario = tmp_path / "fleet.toml"
    scenario.write_text(text, encoding="utf-8")
    out = tmp_path / "campaign"
    assert main(["campaign", str(scenario), "--out", str(out), "--no-check"]) == 0
    doc = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2, 3, 1]
    port = _free_port_pair()
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect",
                            f"udpin:127.0.0.1:{port}", "--arm", "--on-time", "--wait", "30", "--out",
                            str(tmp_path / "fly")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    vehicles = subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--count", "3", "--connect",
                                 f"udpout:127.0.0.1:{port}", "--scenario", str(out / "sortie_01" / "result.json"),
                                 "--speedup", str(RELAND_SPEEDUP), "--lockstep", "--quiet", "--duration", "600"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        stdout, stderr = fly.communicate(timeout=540)
    finally:
        vehicles.terminate()
        vehicles.communicate(timeout=30)
    assert fly.returncode == 0, stdout[-5000:] + stderr[-2000:]
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    assert report["verdict"] == "PASS" and all(h["relief_on_station_before"] for h in report["handovers"])
    last = report["sorties"][3]
    assert last["system_id"] == 1 and last["reached"] == last["timed_waypoints"]
    assert last["max_abs_error_from_4th_s"] < 2.0
    with open(tmp_path / "fly" / "sortie_04" / "fly.json", encoding="utf-8") as fh:
        battery = json.load(fh)["battery"]
    assert battery["consumed_mah"] < 0.8 * 3300.0, battery              # a fresh battery after the landing    assert "the vehicle disarmed" in stdout.split("[sortie 04]")[0]       # sortie 1 followed to its landing
