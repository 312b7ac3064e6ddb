"""Campaigns flown by ``uavplan fly campaign.json --arm --on-time`` on ``uavplan sim-vehicle`` vehicles over real UDP
sockets, lock-stepped: each sortie on its vehicle, armed at the launch campaign.json gives it, the handovers said as
the reliefs reach their station; a link each (``--count``) or the whole fleet on one port (``--shared-link``); the
ship on its forecast or leaving it (``--ais --replan``); faults — a vehicle home early at bingo, one that never
arms — said live and closed by the next sortie launched early or by a spare.  Each recorded flight is judged by
``uavplan check --flown`` or against the ship's true track: the rate at least the guarantee in force, the timed
waypoints on time, every relief on station before its handover (all the vehicles' clocks are UTC, as GPS gives
real ones)."""

from __future__ import annotations

import csv
import json
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mission_io.qgc_plan import read_qgc_plan
from mission_io.transfer import compare_missions
from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario

from ..campaigns import plan_campaign, utc_s
from ..conftest import LIVENESS_WALL_S, LOCKSTEP_PATIENCE_S
from ..live_ais import turning_ship

SPEEDUP = 400.0
LIVE_SPEEDUP = 100.0        # a flight that re-plans and uploads in the air (tests/sim/test_live_replan.py's)
# Between a vehicle's two sorties one fly process ends and the next starts: the landed vehicle's clock is held
# (lock-step, up to 15 s wall on the ground) until the next fly answers, so the 28 s from landing to the next launch
# are flown in simulated time whatever the start-up takes (before the ground hold the test ran at x20: 67 s; at
# x200 19 s, at x400 15 s for the same CPU; three copies side by side with a busy core pass).


def _free_port_pair(count: int = 3) -> int:
    """The first of ``count`` free UDP ports in a row (a campaign's vehicles: one each)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a:
            a.bind(("127.0.0.1", 0))
            port = a.getsockname()[1]
            if port + count - 1 > 65535:
                continue
            others = []
            try:
                for k in range(1, count):
                    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                    others.append(b)
                    b.bind(("127.0.0.1", port + k))
                return port
            except OSError:
                continue
            finally:
                for b in others:
                    b.close()
    raise RuntimeError(f"no {count} free UDP ports in a row")


def _fly_on_sim_vehicles(out: Path, fly_out: Path, *, count: int, speedup: float,
                         extra: tuple[str, ...] = ()) -> tuple[int, str, str]:
    """``uavplan fly campaign.json --arm --on-time`` on ``count`` vehicles of one ``sim-vehicle --count``: fly first,
    listening, then the vehicles, in lock-step from their first second (their clocks run as fast as fly keeps up,
    at most ``speedup``) — on a loaded machine too.  fly's exit code, stdout and stderr."""
    port = _free_port_pair()
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect",
                            f"udpin:127.0.0.1:{port}", "--arm", "--on-time", "--wait", "120", "--out", str(fly_out),
                            *extra],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    vehicles = subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--count", str(count), "--connect",
                                 f"udpout:127.0.0.1:{port}", "--scenario", str(out / "sortie_01" / "result.json"),
                                 "--speedup", str(speedup), "--lockstep",
                                 "--lockstep-patience", str(LOCKSTEP_PATIENCE_S),
                                 "--quiet", "--duration", str(3 * LIVENESS_WALL_S)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        stdout, stderr = fly.communicate(timeout=3 * LIVENESS_WALL_S)
    finally:
        vehicles.terminate()
        vehicles.communicate(timeout=30)
    return fly.returncode, stdout, stderr


@pytest.mark.slow
def test_a_campaign_on_one_link_for_the_whole_fleet_follows_a_ship_that_turns(tmp_path):
    """Two vehicles (two sim-vehicle processes, system ids 1 and 2) both on one UDP port, as a fleet on one radio or
    one QGroundControl port: ``fly campaign.json --shared-link`` routes each vehicle by its system id to the sortie
    that flies it; each recorded flight is its own vehicle's.  And on the live ship, which leaves its forecast mid-
    window (80 s into sortie 1's service it turns 60 deg and slows to 60 %): ``--ais FILE --mmsi N --replan`` — each
    sortie hears the ship (the file replayed on its own flight's clock); sortie 1 re-plans its service in flight,
    sortie 2 (in transit by then) re-plans its own before it begins; every re-planned mission is uploaded, verified,
    flown through, and along both flown paths the ship's rate against its *true* track keeps what the mission in force
    promised (- 0.05 bit/s/Hz) while it serves, the relief on station before the handover."""
    out, doc = plan_campaign(tmp_path, slots=40, start_in_s=420, fleet={"sortie_service_s": "220.0"})
    sc = load_scenario(tmp_path / "fleet.toml")
    lines, truth = turning_ship(sc, start_unix_s=int(sc.start_unix_s), turn_at_s=80.0, turn_deg=60.0, slow_to=0.6,
                                mmsi=366000007, step_s=5.0, before_s=600.0)
    nmea = tmp_path / "ship.nmea"
    nmea.write_text("".join(line + "\n" for _, line in lines), encoding="utf-8")
    port = _free_port_pair(1)
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect",
                            f"udpin:127.0.0.1:{port}", "--shared-link", "--arm", "--on-time", "--wait", "120",
                            "--ais", str(nmea), "--mmsi", "366000007", "--replan", "--out", str(tmp_path / "fly")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    # at most 100x, as tests/sim/test_live_replan.py flies its re-plans: fly answers the vehicle's TIMESYNC while it
    # uploads one, so the upload's wall time is flown at up to the speed-up (at 400x a loaded machine's upload let
    # the vehicle pass the re-plan's last waypoint unseen)
    stdout, stderr = _with_vehicles(fly, out, [(1, port, ()), (2, port, ())], LIVE_SPEEDUP)
    assert fly.returncode == 0, stdout[-4000:] + stderr[-2000:]
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    assert report["verdict"] == "PASS" and report["handovers"][0]["relief_on_station_before"]
    for s in doc["sorties"]:
        flown = json.loads((tmp_path / "fly" / s["dir"] / "fly.json").read_text(encoding="utf-8"))
        assert flown["system_id"] == s["system_id"] and flown["reached"] == flown["timed_waypoints"]
        assert flown["ais"]["mmsi"] == 366000007 and flown["ais"]["reports"] > 10, flown.get("ais")
        assert flown["ais"]["dropped"] == 0
        done = [r for r in flown["replans"] if r["uploaded"]]
        assert done and all(r["verified"] for r in done), (s["sortie"], flown["replans"])
        if s["sortie"] == 2:                    # seen in transit: its service re-planned before it began
            assert done[0]["detected_t_s"] < 0.0 and done[0]["from_slot"] == 1, done[0]
        _keeps_its_promise_on_the_truth(out / s["dir"], tmp_path / "fly" / s["dir"], truth, done[-1])


def _keeps_its_promise_on_the_truth(plan: Path, flown: Path, truth: list, last: dict) -> None:
    """Along a sortie's flown path (fly.csv), from its last re-plan's first slot, wherever it transmits: the ship's
    rate against its true track at least that re-plan's guarantee - 0.05, the interference within the limit + 0.1 dB."""
    from mission_io.schedule import read_schedule
    from sim.comms import comms_at
    from uavplan.model.channel import link_model
    from uavplan.optimise.result import read_result

    sc = read_result(plan / "result.json").scenario
    true_sc = sc.replace(**{"ship.track": truth, "ship.antenna_height_m": 5.0, "ship.extrapolate_max_s": 3600.0})
    with open(flown / "fly.csv", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["t_s"]]
    t = np.array([float(r["t_s"]) for r in rows])
    pos = np.array([[float(r["east_m"]), float(r["north_m"]), float(r["up_m"])] for r in rows])
    sched = read_schedule(flown / "replanned_power_schedule.csv")
    sched_t, sched_w = np.array([r.t_s for r in sched]), np.array([r.power_w for r in sched])
    sel = (t >= last["from_slot"] * sc.time.slot_s) & (t < sc.time.slots * sc.time.slot_s)
    sel &= sched_w[np.clip(np.searchsorted(sched_t, t, side="right") - 1, 0, len(sched_t) - 1)] > 0.0
    assert sel.sum() > 20
    c = comms_at(link_model(true_sc), t[sel], pos[sel], sched_t, sched_w)
    assert c.rate_bps_hz.min() >= last["guarantee_bps_hz"] - 0.05, (plan.name, c.rate_bps_hz.min(), last)
    assert c.interference_dbm.max() <= sc.channel.interference_limit_dbm + 0.1


def _fly_fleet(out: Path, fly_out: Path, faults: tuple[tuple[str, ...], ...], speedup: float, *extra: str):
    """fly campaign.json on a sim-vehicle process per vehicle (a port each, its own fault: sim-vehicle options such as
    ``--battery-drain 2.2``); code, stdout, stderr."""
    port = _free_port_pair(len(faults))
    fly = subprocess.Popen([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect",
                            f"udpin:127.0.0.1:{port}", "--arm", "--on-time", "--wait", "120", "--out", str(fly_out),
                            *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    stdout, stderr = _with_vehicles(fly, out, [(k + 1, port + k, fault) for k, fault in enumerate(faults)], speedup)
    return fly.returncode, stdout, stderr


def _with_vehicles(fly: subprocess.Popen, out: Path, vehicles: list[tuple[int, int, tuple[str, ...]]],
                   speedup: float):
    """One sim-vehicle process per (system id, UDP port it sends to, its fault's options), lock-stepped, until
    ``fly`` ends; fly's stdout and stderr."""
    procs = [subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--system-id", str(sid), "--connect",
                               f"udpout:127.0.0.1:{port}", "--scenario", str(out / "sortie_01" / "result.json"),
                               *fault, "--speedup", str(speedup), "--lockstep",
                               "--lockstep-patience", str(LOCKSTEP_PATIENCE_S), "--quiet",
                               "--duration", str(3 * LIVENESS_WALL_S)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for sid, port, fault in vehicles]
    try:
        return fly.communicate(timeout=3 * LIVENESS_WALL_S)
    finally:
        for v in procs:
            v.terminate()
            v.communicate(timeout=30)


@pytest.mark.slow
def test_the_next_vehicle_is_launched_early_to_close_the_gap(tmp_path):
    """Sorties of up to 7.5 minutes, a vehicle each; vehicle 1's battery drains 2.2 times faster than planned and
    ``--bingo-rtl`` turns it home early.  Vehicle 2, on the ground waiting for sortie 2, is re-planned to come on
    station as soon as it can (the same end: the handover after it unchanged) and launched early; the gap closes that
    much sooner, said live and in campaign_fly.json, and sortie 2 flies its new mission through, on time."""
    out, doc = plan_campaign(tmp_path, slots=86, start_in_s=420, fleet={"sortie_service_s": "450.0"})
    vehicles = [s["vehicle"] for s in doc["sorties"]]
    assert vehicles == list(range(1, len(vehicles) + 1)) and len(vehicles) >= 2, vehicles     # a vehicle each
    faults = (("--battery-drain", "2.2"),) + ((),) * (len(vehicles) - 1)
    code, stdout, stderr = _fly_fleet(out, tmp_path / "fly", faults, 50.0, "--bingo-rtl")
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    early = report["early_reliefs"]
    assert len(early) == 1 and early[0]["outcome"] == "launched early", (early, stdout[-3000:])
    assert early[0]["early_by_s"] > 60.0
    said = [line for line in stdout.splitlines() if line.startswith("EARLY: sortie 02")]
    assert len(said) == 1 and "re-planned" in said[0], said
    told = [line for line in stdout.splitlines() if line.startswith("GAP: sortie 01")]     # said as it happened
    assert len(told) == 1 and "left AUTO for RTL" in told[0] and "until sortie 02 takes over" in told[0], told
    assert report["verdict"] == "FAIL" and code != 0
    assert len(report["gaps"]) == 1 and "sortie 1 " in report["gaps"][0]["why"]
    assert "left AUTO for RTL" in report["gaps"][0]["why"]
    gap = report["gaps"][0]
    assert abs(utc_s(gap["to_utc"]) - utc_s(early[0]["serve_from_utc"])) < 5.0           # the relief on time
    assert early[0]["serve_from_utc"] < early[0]["serve_from_utc_planned"]
    assert (tmp_path / "fly" / "sortie_02_early" / "mission.plan").is_file()             # the re-planned mission
    flown = json.loads((tmp_path / "fly" / "sortie_02" / "fly.json").read_text(encoding="utf-8"))
    assert flown["reached"] == flown["timed_waypoints"] and abs(flown["waypoints"][0]["error_s"]) < 5.0, flown


@pytest.mark.slow
def test_a_vehicle_that_does_not_arm_is_replaced_by_a_spare(tmp_path):
    """Vehicle 1's pre-arm checks never pass (``sim-vehicle --prearm-fail``): its fly gives up ``--arm-timeout`` after
    the launch on the vehicle's clock, and the campaign says the gap at once, with the vehicle's PreArm text, before
    the sortie's service was due.  ``--spares 1``: vehicle 3 (system id 3, the next port) is re-planned to fly the
    rest of sortie 1's window — on station as soon as it can be, to the same end — and launched as sortie 3; sortie 2
    flies as planned, relieving the spare at the planned handover.  The gap measured from the flights runs from
    sortie 1's planned service start to the spare's arrival; the spare flies its mission through, on time."""
    out, doc = plan_campaign(tmp_path, slots=46, start_in_s=420, fleet={"sortie_service_s": "250.0"})
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2], doc["sorties"]
    faults = (("--prearm-fail", "Battery 1 below minimum arming voltage"), (), ())
    code, stdout, stderr = _fly_fleet(out, tmp_path / "fly", faults, 50.0, "--arm-timeout", "30", "--spares", "1")
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    told = [line for line in stdout.splitlines() if line.startswith("GAP: sortie 01")]
    assert len(told) == 1 and "will not serve from" in told[0] and "did not arm in 30 s" in told[0], stdout[-3000:]
    assert "PreArm: Battery 1 below minimum arming voltage" in told[0], told
    relief = report["early_reliefs"]
    assert len(relief) == 1 and relief[0]["outcome"] == "spare launched" and relief[0]["vehicle"] == 3, relief
    assert report["spares"] == [{"vehicle": 3, "system_id": 3, "flew": 3}]
    spare = next(s for s in report["sorties"] if s["sortie"] == 3)
    assert spare["vehicle"] == 3 and spare["system_id"] == 3 and spare["exit_code"] == 0, report["sorties"]
    first = doc["sorties"][0]
    launch_1, serve_1 = utc_s(first["launch_utc"]), utc_s(first["serve_from_utc"])
    gave_up = re.search(r"refused to arm for 30 s, to (\S+Z)", stdout)
    assert gave_up is not None, stdout[-3000:]
    decided = utc_s(gave_up.group(1))
    assert 30.0 <= decided - launch_1 <= 35.0           # 30 s of the vehicle's clock after its launch, retried each s
    # the spare's 60 s set-up and sortie 1's own transit after that, on sortie 1's 10 s grid
    lead_s = utc_s(first["on_station_utc"]) - launch_1
    on = utc_s(relief[0]["serve_from_utc"])
    assert decided + 60.0 + lead_s - 1.0 <= on <= decided + 60.0 + lead_s + 10.0 + 1.0
    assert round(on - utc_s(first["on_station_utc"]), 3) % 10.0 == 0.0
    assert report["verdict"] == "FAIL" and code != 0
    gap = report["gaps"][0]
    assert len(report["gaps"]) == 1 and "sortie 1 served nothing: its vehicle did not arm" in gap["why"], report
    assert abs(utc_s(gap["from_utc"]) - serve_1) < 1.0
    assert abs(utc_s(gap["to_utc"]) - on) < 5.0                                     # the spare on time
    assert report["sorties"][0]["exit_code"] == 4 and not (tmp_path / "fly" / "sortie_01" / "fly.json").exists()
    assert report["handovers"][0]["relief_on_station_before"]                      # sortie 2 relieves the spare
    for d in ("sortie_03", "sortie_02"):
        flown = json.loads((tmp_path / "fly" / d / "fly.json").read_text(encoding="utf-8"))
        assert flown["reached"] == flown["timed_waypoints"] and abs(flown["waypoints"][0]["error_s"]) < 5.0, flown
    assert json.loads((tmp_path / "fly" / "sortie_03" / "fly.json").read_text(encoding="utf-8"))["system_id"] == 3
    assert (tmp_path / "fly" / "sortie_01_spare" / "mission.plan").is_file()        # the spare's mission


@pytest.mark.slow
def test_upload_of_a_campaign_on_one_shared_link(tmp_path):
    """Two vehicles (sim-vehicle processes, system ids 1 and 2) both sending to one UDP port: ``uavplan upload
    campaign.json --shared-link`` puts each vehicle's sortie on it, each verified by read-back through the router
    (only that vehicle's packets: a read-back from the other vehicle would not match); then ``uavplan download
    --target-system N`` on that same port, with no router, reads back each vehicle's own mission, item for item, twice
    in turn (the other vehicle hears every request too, and drops those addressed to another system id)."""
    out, doc = plan_campaign(tmp_path, slots=40, start_in_s=420, fleet={"sortie_service_s": "220.0"})
    port = _free_port_pair(1)
    procs = [subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--system-id", str(sid), "--connect",
                               f"udpout:127.0.0.1:{port}", "--scenario", str(out / "sortie_01" / "result.json"),
                               "--quiet", "--duration", "120"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for sid in (1, 2)]
    try:
        up = subprocess.run([sys.executable, "-m", "uavplan", "upload", str(out / "campaign.json"), "--connect",
                             f"udpin:127.0.0.1:{port}", "--shared-link"], capture_output=True, text=True, timeout=120)
        downs = [(s, tmp_path / f"down_{k}_{s['system_id']}.plan") for k in range(2) for s in doc["sorties"]]
        got = [subprocess.run([sys.executable, "-m", "uavplan", "download", "--connect", f"udpin:127.0.0.1:{port}",
                               "--target-system", str(s["system_id"]), "-o", str(path)],
                              capture_output=True, text=True, timeout=120) for s, path in downs]
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert up.returncode == 0, up.stdout + up.stderr
    for s in doc["sorties"]:
        line = next(ln for ln in up.stdout.splitlines() if ln.startswith(f"sortie {s['sortie']:02d}"))
        assert f"vehicle {s['vehicle']} on udpin:127.0.0.1:{port} (shared)" in line and "verified by read-back" in line
    assert all(g.returncode == 0 for g in got), [g.stdout + g.stderr for g in got]
    missions = {s["system_id"]: read_qgc_plan(out / s["dir"] / "mission.plan").items for s in doc["sorties"]}
    assert compare_missions(*missions.values(), skip_first=True) != []          # two missions told apart
    for s, path in downs:
        assert compare_missions(missions[s["system_id"]], read_qgc_plan(path).items, skip_first=True) == [], path


@pytest.fixture(scope="module")
def four_sorties(tmp_path_factory):
    """Three vehicles for four sorties, each landing at its airfield (vehicle 1 flies sorties 1 and 4), the window
    starting 7 minutes from now: (the campaign's folder, campaign.json)."""
    return plan_campaign(tmp_path_factory.mktemp("four"), slots=70, start_in_s=420,
                         fleet={"sortie_service_s": "220.0", "turnaround_s": "0.0"},
                         extra='\n[launch]\nposition_m = [2500.0, 300.0, 0.0]\nrecovery = "land"\n')


@pytest.mark.slow
def test_a_vehicle_lands_and_flies_its_next_sortie(four_sorties, tmp_path):
    """Three vehicles for four sorties (``sim-vehicle --count 3``, a link each): vehicle 1 lands after sortie 1
    ([launch] recovery = "land"), is given sortie 4's mission on the ground, armed at its launch and flies it on
    time; every sortie's fly succeeds, each handover is said as it happens, and each recorded flight judged by
    ``uavplan check --flown`` keeps the campaign's guarantee (- 0.1 bit/s/Hz), every timed waypoint from the 4th on
    within 2 s, each relief at its first service waypoint before its handover (both vehicles' clocks are UTC, as GPS
    gives real ones)."""
    out, doc = four_sorties
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2, 3, 1]
    code, stdout, stderr = _fly_on_sim_vehicles(out, tmp_path / "fly", count=3, speedup=SPEEDUP)
    assert code == 0, stdout[-5000:] + stderr[-2000:]
    report = json.loads((tmp_path / "fly" / "campaign_fly.json").read_text(encoding="utf-8"))
    assert report["verdict"] == "PASS" and all(h["relief_on_station_before"] for h in report["handovers"])
    for h in doc["handovers"]:
        told = [line for line in stdout.splitlines() if line.startswith(f"handover to sortie {h['to_sortie']:02d}")]
        assert len(told) == 1 and "the relief is on station" in told[0], stdout[-3000:]   # said as it happened
    arrivals = {}
    for s in doc["sorties"]:
        d, k = out / s["dir"], s["sortie"]
        assert main(["check", str(d / "mission.plan"), "--scenario", str(d / "result.json"), "--flown",
                     str(tmp_path / "fly" / s["dir"] / "fly.csv"), "--out", str(tmp_path / f"check_{k}")]) in (0, 3)
        chk = json.loads((tmp_path / f"check_{k}" / "check.json").read_text(encoding="utf-8"))
        assert chk["min_rate_flown_bps_hz"] >= doc["min_rate_bps_hz"] - 0.1, (k, chk["reasons"])
        timed = [w for w in chk["waypoints"] if w["planned_t_s"] is not None and w["planned_t_s"] >= 0]
        late = [(w["seq"], w["error_s"]) for w in timed[3:] if w["error_s"] is None or abs(w["error_s"]) > 2.0]
        assert not late, (k, late)
        arrivals[k] = utc_s(timed[0]["arrival_utc"])
    for h in doc["handovers"]:
        assert arrivals[h["to_sortie"]] < utc_s(h["at_utc"])     # the relief on station before the other leaves
    last = report["sorties"][3]
    assert last["system_id"] == 1 and last["reached"] == last["timed_waypoints"]
    assert last["max_abs_error_from_4th_s"] < 2.0
    with open(tmp_path / "fly" / "sortie_04" / "fly.json", encoding="utf-8") as fh:
        battery = json.load(fh)["battery"]
    assert battery["consumed_mah"] < 0.8 * 3300.0, battery              # a fresh battery after the landing
    assert "the vehicle disarmed" in stdout.split("[sortie 04]")[0]       # sortie 1 followed to its landing


@pytest.mark.slow
def test_upload_of_a_campaign_puts_each_vehicles_first_sortie_on_it(four_sorties, tmp_path):
    """``uavplan upload campaign.json`` to the campaign's vehicles (``sim-vehicle --scenario campaign.json``: each
    at its site with its system id, a link each): each vehicle holds its first sortie's mission — downloaded back by
    ``uavplan download`` and compared, waypoint by waypoint, with that sortie's mission.plan read as JSON — and
    ``--sortie N`` puts sortie N on its vehicle."""
    out, doc = four_sorties
    port = _free_port_pair()
    assert doc["vehicles_used"] == 3
    vehicles = subprocess.Popen([sys.executable, "-m", "uavplan", "sim-vehicle", "--scenario",
                                 str(out / "campaign.json"), "--connect", f"udpout:127.0.0.1:{port}",
                                 "--quiet", "--duration", "120"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        urls = ",".join(f"udpin:127.0.0.1:{port + k}" for k in range(doc["vehicles_used"]))
        up = subprocess.run([sys.executable, "-m", "uavplan", "upload", str(out / "campaign.json"), "--connect", urls],
                            capture_output=True, text=True, timeout=120)
        assert up.returncode == 0, up.stdout + up.stderr
        firsts = {}
        for s in doc["sorties"]:
            firsts.setdefault(s["vehicle"], s)
        assert up.stdout.count("verified by read-back") == len(firsts)
        last = doc["sorties"][-1]
        up4 = subprocess.run([sys.executable, "-m", "uavplan", "upload", str(out / "campaign.json"), "--connect", urls,
                              "--sortie", str(last["sortie"])], capture_output=True, text=True, timeout=120)
        assert up4.returncode == 0 and f"sortie {last['sortie']:02d} -> vehicle {last['vehicle']}" in up4.stdout
        expected = {**{v: s for v, s in firsts.items()}, last["vehicle"]: last}
        for v, s in expected.items():
            got = tmp_path / f"vehicle_{v}.plan"
            down = subprocess.run([sys.executable, "-m", "uavplan", "download", "--connect",
                                   f"udpin:127.0.0.1:{port + v - 1}", "--target-system", str(s["system_id"]),
                                   "-o", str(got)], capture_output=True, text=True, timeout=120)
            assert down.returncode == 0, down.stderr
            want = json.loads((out / s["dir"] / "mission.plan").read_text(encoding="utf-8"))["mission"]["items"]
            have = json.loads(got.read_text(encoding="utf-8"))["mission"]["items"]
            assert [it["command"] for it in have] == [it["command"] for it in want]
            for a, b in zip(have, want):
                assert a["params"][4:6] == pytest.approx(b["params"][4:6], abs=1e-6)
    finally:
        vehicles.kill()
        vehicles.wait()
