"""A campaign flown by two real ArduPlane SITL instances (``-I0``/``-I1``, ``--sysid`` 1 and 2, a working directory
and a link each) through a handover: ``uavplan fly campaign.json --arm --on-time`` flies each sortie on its vehicle
from the launch campaign.json gives it (the vehicles' own GPS clocks, UTC), and each recorded telemetry log is judged
by ``uavplan check --flown``: the ship's rate along both recorded tracks at least the guarantee - 0.1 bit/s/Hz, every
timed waypoint from the 4th on within 2 s, the relief at its first service waypoint before the handover."""

from __future__ import annotations

import json
import subprocess
import sys

from uavplan.app.cli import main
from uavplan.model.scenario import load_scenario

from ..campaigns import plan_campaign, utc_s
from .conftest import Sitl


def test_two_sitl_vehicles_fly_a_campaign_through_its_handover(tmp_path):
    out, doc = plan_campaign(tmp_path, slots=40, start_in_s=480, fleet={"sortie_service_s": "220.0"})
    assert [s["vehicle"] for s in doc["sorties"]] == [1, 2]
    sc = load_scenario(tmp_path / "fleet.toml")
    home = tuple(float(v) for v in sc.frame.local_to_geodetic(*sc.launch_site_m))
    battery = {"BATT_CAPACITY": float(sc.battery.capacity_mah)}     # the example's 2000 mAh pack, on each SITL
    vehicles = [Sitl(tmp_path / f"sitl{k}", home, battery, instance=k, sysid=s["system_id"])   # --sysid: MAV_SYSID
                for k, s in enumerate(doc["sorties"])]
    urls = ",".join(v.url for v in vehicles)
    try:
        fly = subprocess.run([sys.executable, "-m", "uavplan", "fly", str(out / "campaign.json"), "--connect", urls,
                              "--arm", "--on-time", "--arm-timeout", "300", "--max-time", "900", "--out",
                              str(tmp_path / "fly")], capture_output=True, text=True, timeout=1500)
    finally:
        for v in vehicles:
            v.stop()
    assert fly.returncode == 0, fly.stdout[-4000:] + fly.stderr[-2000:]
    print("\n".join(line for line in fly.stdout.splitlines() if line.startswith("handover")))
    arrivals = []
    for k, s in enumerate(doc["sorties"]):
        d = out / s["dir"]
        flown = json.loads((tmp_path / "fly" / s["dir"] / "fly.json").read_text(encoding="utf-8"))
        assert flown["system_id"] == s["system_id"]          # each SITL flew as its own vehicle
        assert main(["check", str(d / "mission.plan"), "--scenario", str(d / "result.json"), "--flown",
                     str(tmp_path / "fly" / s["dir"] / "fly.tlog"), "--launch-utc", flown["planned_launch_utc"],
                     "--out", str(tmp_path / f"check_{k + 1}")]) in (0, 3)
        chk = json.loads((tmp_path / f"check_{k + 1}" / "check.json").read_text(encoding="utf-8"))
        timed = [w for w in chk["waypoints"] if w["planned_t_s"] is not None and w["planned_t_s"] >= 0]
        late = [(w["seq"], w["error_s"]) for w in timed[3:] if w["error_s"] is None or abs(w["error_s"]) > 2.0]
        print(f"\nsortie {k + 1} (SITL sysid {s['system_id']}): rate flown {chk['min_rate_flown_bps_hz']:.3f} vs "
              f"guarantee {doc['min_rate_bps_hz']:.3f}; worst timed waypoint from the 4th "
              f"{max(abs(w['error_s']) for w in timed[3:] if w['error_s'] is not None):.2f} s")
        assert chk["min_rate_flown_bps_hz"] >= doc["min_rate_bps_hz"] - 0.1, chk["reasons"]
        assert not late, late
        arrivals.append(utc_s(timed[0]["arrival_utc"]))
    assert arrivals[1] < utc_s(doc["handovers"][0]["at_utc"])
