"""``uavplan campaign`` end to end on examples/fleet_small_uav.toml (SITL's plane, 3300 mAh, a 20-minute window):
the schedule read back from campaign.json and judged on its own terms — every second of the window served by
exactly one sortie, each relief on station before its handover, no vehicle asked for two sorties closer than the
turnaround, the fleet as small as the busiest instant allows — and each sortie's own files (its check, its battery,
its ship where the whole scenario has the ship).  One vehicle fewer (on the example's first 400 s, two sorties) is
refused, exit 3, naming the gap, with nothing written; the rerun reuses the staged sorties."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from uavplan.app.cli import main
from uavplan.fleet.schedule import SortieWindow
from uavplan.fleet.sortie import sortie_scenario
from uavplan.model.scenario import load_scenario

from ...campaigns import with_fleet

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "fleet_small_uav.toml"


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "out"
    assert main(["campaign", str(EXAMPLE), "--out", str(out)]) == 0
    return out, json.loads((out / "campaign.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    """The example's first 400 s (two sorties of 220 s and 180 s) planned here on two workers: (its folder, with
    short.toml and the parameter file; campaign.json's document)."""
    from uavplan.app.campaign import run_campaign

    d = tmp_path_factory.mktemp("short")
    text = with_fleet(EXAMPLE.read_text(encoding="utf-8").replace("slots = 120\n", "slots = 40\n"),
                      {"sortie_service_s": "220.0"})
    (d / "arduplane_sitl_plane.parm").write_bytes((EXAMPLE.parent / "arduplane_sitl_plane.parm").read_bytes())
    (d / "short.toml").write_text(text, encoding="utf-8")
    doc = run_campaign(load_scenario(d / "short.toml"), d / "local", workers=2, say=lambda _: None, plots="wait")
    assert len(doc["sorties"]) == 2 and doc["verdict"] == "PASS"
    return d, doc


def test_only_the_sorties_kept_are_drawn_once_the_campaign_is_written(short):
    """Each sortie's figures are put off while it is planned (in a worker, into its staging and the sortie cache) and
    drawn into the campaign's own folders at the end: the kept sorties have both, read by Pillow as whole PNGs, and
    no put-off file is left; nothing of the staging remains beside the campaign."""
    from PIL import Image

    from uavplan.app.drawing import FAILED_DRAWINGS, PUT_OFF

    d, doc = short
    for s in doc["sorties"]:
        folder = d / "local" / s["dir"]
        for name in ("plan.png", "check.png"):
            with Image.open(folder / name) as im:
                im.verify()
                assert im.format == "PNG" and im.size[0] > 300
        assert not (folder / PUT_OFF).exists() and not (folder / FAILED_DRAWINGS).exists()
    assert sorted(p.name for p in d.iterdir() if p.name.startswith(".local")) == []


@pytest.mark.slow
def test_every_second_is_served_by_exactly_one_sortie(campaign):
    out, doc = campaign
    assert doc["verdict"] == "PASS" and doc["coverage_gaps_s"] == []
    window_s = doc["window"]["duration_s"]
    for t in np.arange(0.0, window_s, 1.0):
        serving = [s for s in doc["sorties"] if s["serve_from_s"] <= t < s["off_station_s"]]
        assert len(serving) == 1, (t, [s["sortie"] for s in serving])
    for prev, relief in zip(doc["sorties"], doc["sorties"][1:]):
        assert relief["serve_from_s"] == prev["off_station_s"]                 # the handover instant
        assert relief["on_station_s"] <= relief["serve_from_s"] - doc["fleet"]["handover_s"] + 1e-6


@pytest.mark.slow
def test_one_radio_transmits_at_a_time_through_every_handover(campaign):
    """Read from the power schedules the vehicles are given (the csv module, campaign time = the sortie's first slot
    + t_s): at every second of the window exactly one sortie's radio is on — the relief silent on station through
    its handover — so what the protected users receive is one radio's, which that sortie's check bounds by I0."""
    out, doc = campaign
    whole = load_scenario(EXAMPLE)
    dt = whole.time.slot_s
    schedules = []
    for s in doc["sorties"]:
        rows = list(csv.DictReader((out / s["dir"] / "power_schedule.csv").read_text(encoding="utf-8").splitlines()))
        schedules.append((s["first_slot"] * dt, [(float(r["t_s"]), float(r["power_w"])) for r in rows]))

    def power_at(start_s, rows, t):
        p = 0.0
        for t_s, p_w in rows:
            if start_s + t_s <= t + 1e-9:
                p = p_w
        return p if t < start_s + rows[-1][0] else 0.0

    for t in np.arange(0.5, doc["window"]["duration_s"], 1.0):
        on = [k for k, (start, rows) in enumerate(schedules) if power_at(start, rows, t) > 0]
        assert len(on) == 1, (t, on)
        serving = doc["sorties"][on[0]]
        assert serving["serve_from_s"] <= t < serving["off_station_s"]
    for k, s in enumerate(doc["sorties"][1:], start=1):
        assert s["serve_from_slot"] > s["first_slot"]               # a relief: on station before it takes over
        start, rows = schedules[k]
        assert all(p_w == 0.0 for t_s, p_w in rows if start + t_s < s["serve_from_s"] - 1e-9)


@pytest.mark.slow
def test_the_fleet_is_the_smallest_the_busiest_instant_allows(campaign):
    _, doc = campaign
    turnaround_s = doc["fleet"]["turnaround_s"]
    sorties = doc["sorties"]
    instants = [s["launch_s"] for s in sorties]
    busiest = max(sum(s["launch_s"] <= t < s["home_s"] + turnaround_s for s in sorties) for t in instants)
    assert doc["vehicles_used"] == doc["vehicles_min"] == busiest >= 2
    for v in {s["vehicle"] for s in sorties}:
        mine = sorted((s for s in sorties if s["vehicle"] == v), key=lambda s: s["launch_s"])
        assert all(b["launch_s"] >= a["home_s"] + turnaround_s - 1e-6 for a, b in zip(mine, mine[1:]))
        assert {s["system_id"] for s in mine} == {doc["fleet"]["system_id_first"] + v - 1}


@pytest.mark.slow
def test_each_sortie_passes_its_check_home_with_its_reserve_at_its_rate(campaign):
    out, doc = campaign
    for s in doc["sorties"]:
        chk = json.loads((out / s["dir"] / "check.json").read_text(encoding="utf-8"))
        assert chk["verdict"] == "PASS", chk["reasons"]
        assert chk["intervals"]["interference_above_limit_s"] == [] and chk["intervals"]["rate_below_planned_s"] == []
        end = chk["endurance"]
        assert end["capacity_mah"] - end["consumed_mah"] >= end["reserve_mah"]
        assert chk["min_rate_flown_bps_hz"] >= chk["guarantee"]["min_rate_bps_hz"] - 1e-6
        assert (out / s["dir"] / "mission.plan").is_file() and (out / s["dir"] / "power_schedule.csv").is_file()
    assert doc["min_rate_flown_bps_hz"] >= doc["min_rate_bps_hz"]
    rows = list(csv.DictReader((out / "campaign.csv").read_text(encoding="utf-8").splitlines()))
    assert [int(r["sortie"]) for r in rows] == [s["sortie"] for s in doc["sorties"]]
    assert (out / "campaign.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_each_sortie_serves_the_ship_where_the_whole_scenario_has_it(campaign):
    out, doc = campaign
    whole = load_scenario(EXAMPLE)
    ship = whole.ship_positions_m()
    users = whole.satellite_positions_m()
    for s in doc["sorties"]:
        res = json.loads((out / s["dir"] / "result.json").read_text(encoding="utf-8"))
        for sl in res["slots"]:
            k = s["first_slot"] + sl["index"]
            assert sl["ship_m"] == pytest.approx(list(ship[k]), abs=1e-3)
            assert sl["satellite_users_m"][0] == pytest.approx(list(users[k, 0]), abs=1e-3)


def test_a_sortie_scenario_keeps_the_whole_scenarios_ship_and_protected_users():
    """The same, with no plan: odd and even windows of the example, and of the AIS voyage (a track in UTC)."""
    for path, windows in ((EXAMPLE, [SortieWindow(0, 9, 0), SortieWindow(6, 40, 9)]),
                          (EXAMPLE.with_name("ais_voyage.toml"), [SortieWindow(2, 5, 3)])):
        whole = load_scenario(path)
        for w in windows:
            part = sortie_scenario(whole, w)
            assert part.time.slots == w.slots
            assert part.ship_positions_m() == pytest.approx(whole.ship_positions_m()[w.first:w.last + 1], abs=1e-6)
            if whole.satellite_users.pattern != "alternating" or w.first % 2 == 0:
                assert part.satellite_positions_m() == pytest.approx(
                    whole.satellite_positions_m()[w.first:w.last + 1], abs=1e-6)


@pytest.mark.slow
def test_one_vehicle_fewer_is_a_gap_exit_3_and_nothing_written(short, tmp_path, capsys):
    folder, doc = short
    fewer = doc["vehicles_min"] - 1
    scenario = folder / "fewer.toml"
    scenario.write_text((folder / "short.toml").read_text(encoding="utf-8").replace('vehicles = "auto"',
                                                                                    f"vehicles = {fewer}"),
                        encoding="utf-8")
    out = tmp_path / "out"
    assert main(["campaign", str(scenario), "--out", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gap" in err[0] and f"needs {doc['vehicles_min']} vehicles" in err[0]
    assert not out.exists()
    staged = {p: p.stat().st_mtime_ns for p in tmp_path.glob(".out.campaign-*/*/result.json")}
    assert staged
    assert main(["campaign", str(scenario), "--out", str(out)]) == 3
    # asked again: the staged sorties are reused, not planned again (not one result.json written anew)
    assert {p: p.stat().st_mtime_ns for p in tmp_path.glob(".out.campaign-*/*/result.json")} == staged


@pytest.mark.slow
def test_check_of_a_campaign_flies_every_sortie_and_judges_the_handovers(campaign, tmp_path, capsys):
    out, doc = campaign
    assert main(["check", str(out / "campaign.json"), "--out", str(tmp_path / "calm")]) == 0
    report = json.loads((tmp_path / "calm" / "campaign_check.json").read_text(encoding="utf-8"))
    assert report["verdict"] == "PASS" and len(report["sorties"]) == len(doc["sorties"])
    assert all(h["relief_on_station_before"] for h in report["handovers"])
    assert report["min_rate_flown_bps_hz"] >= doc["min_rate_bps_hz"]
    assert all((tmp_path / "calm" / s["dir"] / "check.json").is_file() for s in doc["sorties"])
    # a 6 m/s wind off the forecast: the sorties fly off plan, the campaign FAILs, exit 3, saying which
    assert main(["check", str(out / "campaign.json"), "--wind", "6,0", "--out", str(tmp_path / "windy")]) == 3
    windy = json.loads((tmp_path / "windy" / "campaign_check.json").read_text(encoding="utf-8"))
    assert windy["verdict"] == "FAIL" and windy["reasons"][0].startswith("sortie 1:")


def test_a_newer_forecast_under_the_same_name_is_not_resumed(tmp_path):
    """The staging key of a resumable campaign hashes a GRIB2 forecast's contents, not only its name: a file
    replaced by a newer run of the model plans every sortie again (the same bytes resume)."""
    from uavplan.app.campaign import campaign_key
    from uavplan.model.scenario import PRESETS

    grib = tmp_path / "gfs.grib2"
    grib.write_bytes(b"GRIB forecast of 00Z")
    sc = PRESETS["paper"].replace(**{"weather.grib2": str(grib)})
    first = campaign_key(sc, None, True)
    assert campaign_key(sc, None, True) == first
    grib.write_bytes(b"GRIB forecast of 06Z")
    assert campaign_key(sc, None, True) != first
    assert campaign_key(sc.replace(**{"fleet.vehicles": 3}), None, True) == campaign_key(sc, None, True)


@pytest.mark.slow
def test_a_dask_cluster_plans_the_same_campaign(short, tmp_path, monkeypatch):
    """The sorties planned on a Dask cluster (a local one: worker processes with their own scratch folders, the
    files sent back, the figures' drawings among them): the same schedule, the same numbers, the same files in every
    sortie folder as planned here with as many workers.  The example's first 400 s, two sorties (a third of the
    whole window's planning)."""
    distributed = pytest.importorskip("distributed")
    from uavplan.app.campaign import run_campaign

    monkeypatch.setenv("UAVPLAN_CACHE_DIR", "off")      # planned there, not copied from the sorties kept here
    folder, local = short
    local_out = folder / "local"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cl:
        with distributed.Client(cl) as client:
            doc = run_campaign(load_scenario(folder / "short.toml"), tmp_path / "out", scheduler=client,
                               say=lambda _: None, plots="wait")    # the figures put off there, drawn here

    def schedule(d):
        return [{k: v for k, v in s.items() if k not in ("reasons", "reused")} for s in d["sorties"]]

    assert schedule(doc) == schedule(local) and doc["verdict"] == local["verdict"] == "PASS"
    for s in doc["sorties"]:
        names = sorted(p.name for p in (tmp_path / "out" / s["dir"]).iterdir())
        assert names == sorted(p.name for p in (local_out / s["dir"]).iterdir())
        for name in ("mission.plan", "power_schedule.csv"):
            assert (tmp_path / "out" / s["dir"] / name).read_bytes() == (local_out / s["dir"] / name).read_bytes()


@pytest.mark.slow
def test_a_second_launch_site_flies_the_sorties_it_is_nearer_for(tmp_path):
    """[fleet] sites_geo: the example with a second airfield beyond the ship's end.  Each sortie flies from the site
    nearer the ship out and back (computed here from the ship's positions at its first and last slots), its mission
    takes off from there (the .plan's planned home, read as JSON), a vehicle stays at its site, and sim-vehicle
    given the campaign puts each vehicle at its own site."""
    import subprocess
    import sys

    whole = load_scenario(EXAMPLE)
    lat, lon, _ = whole.frame.local_to_geodetic(7000.0, 3000.0, 0.0)
    text = EXAMPLE.read_text(encoding="utf-8").replace(
        "handover_s = 30.0", f"handover_s = 30.0\nsortie_service_s = 300.0\n"
                             f"sites_geo = [[{float(lat):.7f}, {float(lon):.7f}, 0.0]]")
    scenario = tmp_path / "two_sites.toml"
    scenario.write_text(text, encoding="utf-8")
    (tmp_path / "arduplane_sitl_plane.parm").write_bytes((EXAMPLE.parent / "arduplane_sitl_plane.parm").read_bytes())
    out = tmp_path / "out"
    assert main(["campaign", str(scenario), "--out", str(out)]) == 0
    doc = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert doc["verdict"] == "PASS" and len(doc["fleet"]["sites"]) == 2
    ship = whole.ship_positions_m()
    sites_m = [(0.0, 0.0), (7000.0, 3000.0)]
    for s in doc["sorties"]:
        trip = [float(np.hypot(*(ship[s["first_slot"], :2] - xy)) + np.hypot(*(ship[s["last_slot"], :2] - xy)))
                for xy in map(np.array, sites_m)]
        assert s["site"] == 1 + int(np.argmin(trip)), (s["sortie"], trip)
        site = doc["fleet"]["sites"][s["site"] - 1]
        plan = json.loads((out / s["dir"] / "mission.plan").read_text(encoding="utf-8"))
        home = plan["mission"]["plannedHomePosition"]
        assert home[:2] == pytest.approx([site["lat_deg"], site["lon_deg"]], abs=1e-6)
    assert {s["site"] for s in doc["sorties"]} == {1, 2}
    for v in {s["vehicle"] for s in doc["sorties"]}:
        assert len({s["site"] for s in doc["sorties"] if s["vehicle"] == v}) == 1
    proc = subprocess.run([sys.executable, "-m", "uavplan", "sim-vehicle", "--scenario", str(out / "campaign.json"),
                           "--connect", "udpout:127.0.0.1:14990", "--duration", "0.5"],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    import re

    homes = {int(m.group(1)): (float(m.group(2)), float(m.group(3)))
             for m in re.finditer(r"vehicle (\d+) on \S+, home (-?[\d.]+),(-?[\d.]+)", proc.stdout)}
    assert len(homes) == doc["vehicles_used"]
    for s in doc["sorties"]:
        site = doc["fleet"]["sites"][s["site"] - 1]
        assert homes[s["system_id"]] == pytest.approx((site["lat_deg"], site["lon_deg"]), abs=2e-6)


@pytest.mark.slow
def test_a_fleet_of_two_vehicle_types_flies_each_sortie_with_its_types_battery(tmp_path, capsys):
    """[fleet] vehicle_types: one long-endurance vehicle (4 800 mAh) and as many small ones (the example's 3 300 mAh)
    as needed.  Each sortie's own plan is made for its type (its result.json's battery) and checked PASS with its
    reserve; a vehicle flies one type; the long-endurance one (count 1) flies no two sorties closer than the
    turnaround; campaign.json counts each type's vehicles and sorties."""
    text = EXAMPLE.read_text(encoding="utf-8").replace("handover_s = 30.0", """handover_s = 30.0
vehicle_types = [
  { name = "long", params_file = "arduplane_sitl_plane.parm", capacity_mah = 4800, count = 1 },
  { name = "small", params_file = "arduplane_sitl_plane.parm" },
]""")
    scenario = tmp_path / "types.toml"
    scenario.write_text(text.replace("[time]\nslots = 120", "[time]\nslots = 240"), encoding="utf-8")
    (tmp_path / "arduplane_sitl_plane.parm").write_bytes((EXAMPLE.parent / "arduplane_sitl_plane.parm").read_bytes())
    out = tmp_path / "out"
    assert main(["campaign", str(scenario), "--out", str(out)]) == 0, capsys.readouterr().err
    doc = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    assert doc["verdict"] == "PASS"
    capacity = {"long": 4800.0, "small": 3300.0}
    for s in doc["sorties"]:
        res = json.loads((out / s["dir"] / "result.json").read_text(encoding="utf-8"))
        chk = json.loads((out / s["dir"] / "check.json").read_text(encoding="utf-8"))
        assert res["endurance"]["capacity_mah"] == capacity[s["vehicle_type"]]
        assert chk["verdict"] == "PASS" and chk["endurance"]["consumed_mah"] <= 0.8 * capacity[s["vehicle_type"]]
    for v in {s["vehicle"] for s in doc["sorties"]}:
        mine = sorted((s for s in doc["sorties"] if s["vehicle"] == v), key=lambda s: s["launch_s"])
        assert len({s["vehicle_type"] for s in mine}) == 1
        assert all(b["launch_s"] >= a["home_s"] + doc["fleet"]["turnaround_s"] - 1e-6 for a, b in zip(mine, mine[1:]))
    types = {t["name"]: t for t in doc["fleet"]["vehicle_types"]}
    assert types["long"]["vehicles_used"] == 1 and types["long"]["sorties"] >= 1
    assert sum(t["sorties"] for t in types.values()) == len(doc["sorties"])
    longest = max(doc["sorties"], key=lambda s: s["off_station_s"] - s["serve_from_s"])
    assert longest["vehicle_type"] == "long"


@pytest.mark.slow
def test_every_sortie_flies_there_and_back_economically_and_uses_its_charge(campaign):
    """Each sortie's transit and flight home at their best-range airspeeds (result.json endurance.fit, which `uavplan
    export` of it reads: the same mission); every sortie but the last home with at most 8 % of its usable charge
    beyond the reserve; the fleet beside the fewest vehicles any schedule could use."""
    from mission_io.export import make_export
    from mission_io.vehicle_io import read_mission_file
    from uavplan.fleet.sortie import LENGTHEN_FRACTION, unused_fraction
    from uavplan.optimise.result import read_result

    out, doc = campaign
    for s in doc["sorties"]:
        result = json.loads((out / s["dir"] / "result.json").read_text(encoding="utf-8"))
        fit = result["endurance"]["fit"]
        assert fit["transit_speed_m_s"] is not None and fit["transit_speed_m_s"] < 20.0, fit
        again = make_export(read_result(result), speed_policy="clamp")
        assert again.mission.wire_items() == read_mission_file(out / s["dir"] / "mission.plan").wire_items()
    for s in doc["sorties"][:-1]:
        check = json.loads((out / s["dir"] / "check.json").read_text(encoding="utf-8"))
        assert unused_fraction(check["endurance"]) <= LENGTHEN_FRACTION, (s["sortie"], check["endurance"])
    assert doc["unused_charge"] == []
    assert 1 <= doc["vehicles_lower_bound"] <= doc["vehicles_used"]


@pytest.mark.slow
def test_a_rate_floor_flies_the_service_for_fewer_vehicles(tmp_path, capsys):
    """``[fleet] min_rate_bps_hz`` below the rate-optimal guarantee: the example's 20 minutes, which the service
    flown for the rate needs two vehicles for (the battery's 1 120 s on station), is flown by one, its service held
    nearer the launch site and slower; the floor held by the sortie's flown rate; the flown track (distances on the
    WGS 84 ellipsoid, pyproj's Geod, not the planner's frame) within the planned reach but for the turns'
    overshoot; the table carries both fleets, the rate-optimal one's rate higher.  A floor above what the campaign
    can guarantee is refused, exit 3, naming the key, nothing written."""
    from pyproj import Geod

    d = tmp_path
    (d / "arduplane_sitl_plane.parm").write_bytes((EXAMPLE.parent / "arduplane_sitl_plane.parm").read_bytes())
    text = EXAMPLE.read_text(encoding="utf-8")
    (d / "floor.toml").write_text(with_fleet(text, {"min_rate_bps_hz": "7.5"}), encoding="utf-8")
    assert main(["campaign", str(d / "floor.toml"), "--out", str(d / "out")]) == 0
    doc = json.loads((d / "out" / "campaign.json").read_text(encoding="utf-8"))
    assert doc["verdict"] == "PASS" and doc["vehicles_used"] == 1
    table = {r["vehicles"]: r for r in doc["trade"]["table"]}
    assert table[1]["chosen"] and table[2]["service_speed_cap_m_s"] is None and table[2]["reach_m"] is None
    assert table[2]["min_rate_bps_hz"] > table[1]["min_rate_bps_hz"] >= 7.5
    for s in doc["sorties"]:
        assert s["min_rate_flown_bps_hz"] >= 7.5 and s["margin_mah"] >= 0.0
    reach_m = doc["trade"]["reach_m"]
    lat0, lon0 = doc["fleet"]["sites"][0]["lat_deg"], doc["fleet"]["sites"][0]["lon_deg"]
    with open(d / "out" / "sortie_01" / "track.csv", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    _, _, dist_m = Geod(ellps="WGS84").inv(np.full_like(lon, lon0), np.full_like(lat, lat0), lon, lat)
    assert np.max(dist_m) <= reach_m + 150.0
    out = capsys.readouterr().out
    assert "<- chosen" in out and "the service flown for the fleet" in out

    (d / "high.toml").write_text(with_fleet(text, {"min_rate_bps_hz": "50.0"}), encoding="utf-8")
    assert main(["campaign", str(d / "high.toml"), "--out", str(d / "high")]) == 3
    err = capsys.readouterr().err
    assert "min_rate_bps_hz = 50" in err and "Traceback" not in err
    assert not (d / "high").exists()
