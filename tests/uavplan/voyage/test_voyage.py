"""Real voyages from AIS: the track a plan uses is the recorded one (checked with geographiclib,
independently of pyproj), NMEA and CSV give the same plan, and bad AIS input is an error or a
stated warning — never a silent wrong track."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from uavplan.errors import ScenarioError
from uavplan.model.scenario import load_scenario
from uavplan.voyage.ais import clean_track, read_ais

ROOT = Path(__file__).resolve().parents[3]
SHIP = 367123450
GEOD = Geodesic.WGS84


def _voyage_module():
    spec = importlib.util.spec_from_file_location("make_voyage", ROOT / "examples" / "ais" / "make_voyage.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def voyage(tmp_path_factory):
    """A voyage written afresh (the held-out shape: the same generator, another directory)."""
    out = tmp_path_factory.mktemp("voyage")
    nmea, csv = _voyage_module().write(out / "ais")
    return out, nmea, csv


def _scenario(dir_, ais_name, extra=""):
    path = dir_ / f"s_{ais_name.replace('/', '_')}.toml"
    path.write_text(f'[time]\nstart_utc = "2026-06-01T12:00:00Z"\nslots = 10\nslot_s = 60.0\n'
                    f'[ship]\nais = "{ais_name}"\nmmsi = {SHIP}\nantenna_height_m = 20.0\n{extra}')
    return path


def _reference_position(reports, t):
    """Geodesic interpolation between the bracketing reports, with geographiclib."""
    times = [r.t_unix_s for r in reports]
    k = int(np.searchsorted(times, t, side="right") - 1)
    a, b = reports[k], reports[min(k + 1, len(reports) - 1)]
    if b is a or t == a.t_unix_s:
        return a.lat_deg, a.lon_deg
    line = GEOD.InverseLine(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg)
    p = line.Position(line.s13 * (t - a.t_unix_s) / (b.t_unix_s - a.t_unix_s))
    return p["lat2"], p["lon2"]


def _local_to_geodetic(origin, x, y):
    """The azimuthal-equidistant inverse by its definition: the geodesic from the origin with the
    point's azimuth and distance (geographiclib, not pyproj)."""
    p = GEOD.Direct(origin.lat_deg, origin.lon_deg, math.degrees(math.atan2(x, y)), math.hypot(x, y))
    return p["lat2"], p["lon2"]


def test_nmea_reader_assembles_checks_and_reports(voyage):
    _, nmea, csv = voyage
    ro = read_ais(nmea)
    assert ro.kind == "nmea" and set(ro.reports) == {SHIP, 367555001, 367555002, 367999003}
    reasons = ro.reasons()
    assert reasons == {"checksum": 1, "position not available": 1, "multi-part message never completed": 1}
    kept, dropped = clean_track(ro.reports[SHIP])
    assert [r.split(":")[0] for _, r in dropped] == ["duplicate", "impossible jump"]
    assert len(kept) == 181
    ro_csv = read_ais(csv)
    assert ro_csv.kind == "csv" and ro_csv.reasons() == {"position not available": 1}
    kept_csv, _ = clean_track(ro_csv.reports[SHIP])
    # the same reports: NMEA's 1/600000 deg resolution and the CSV's 6 decimals agree within 0.2 m
    for a, b in zip(kept, kept_csv):
        assert a.t_unix_s == b.t_unix_s
        assert GEOD.Inverse(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg)["s12"] < 0.2
        assert a.sog_m_s == pytest.approx(b.sog_m_s, abs=0.06) and a.cog_deg == pytest.approx(b.cog_deg, abs=0.06)


@pytest.fixture(scope="module")
def plans(voyage):
    from uavplan.optimise.planner import plan_scenario

    out, _, _ = voyage
    docs = {}
    for name in ("ais/voyage.nmea", "ais/voyage.csv"):
        scenario = load_scenario(_scenario(out, name, '[satellite_users]\nmmsi = [367555001, 367555002]\n'))
        docs[name] = (scenario, plan_scenario(scenario).doc)
    return docs


def test_ship_positions_lie_on_the_recorded_track(voyage, plans):
    """Bar: the ship in result.json, at the result's own slot times, within 30 m of the recorded
    track (geodesic interpolation between the bracketing reports) — checked with geographiclib."""
    out, nmea, _ = voyage
    kept, _ = clean_track(read_ais(nmea).reports[SHIP])
    for name, (scenario, doc) in plans.items():
        own, _ = clean_track(read_ais(out / name).reports[SHIP])
        t0 = scenario.start_unix_s
        assert doc["start_utc"] == "2026-06-01T12:00:00Z"
        worst = worst_own = 0.0
        for slot in doc["slots"]:
            lat, lon = _local_to_geodetic(scenario.origin, slot["ship_m"][0], slot["ship_m"][1])
            ref = _reference_position(kept, t0 + slot["t_s"])
            worst = max(worst, GEOD.Inverse(lat, lon, *ref)["s12"])
            ref = _reference_position(own, t0 + slot["t_s"])
            worst_own = max(worst_own, GEOD.Inverse(lat, lon, *ref)["s12"])
            assert slot["utc"].startswith("2026-06-01T12:")
        assert worst < 30.0, (name, worst)
        # in fact: the file's own track on the same geodesic, to result.json's rounding (0.1 mm);
        # the CSV's decimal degrees differ from NMEA's 1/10000 minute by a few decimetres
        assert worst_own < 0.01, (name, worst_own)
        assert worst < 1.0, (name, worst)


def test_nmea_and_csv_give_the_same_plan(plans):
    (s1, a), (s2, b) = plans.values()
    assert len(s1.ship.track) == len(s2.ship.track) == 181
    assert a["min_rate_bps_hz"] == pytest.approx(b["min_rate_bps_hz"], abs=1e-4)
    for p, q in zip(a["slots"], b["slots"]):
        assert np.allclose(p["ship_m"], q["ship_m"], atol=0.5)
        assert np.allclose(p["uav_m"], q["uav_m"], atol=5.0)
        assert p["power_w"] == pytest.approx(q["power_w"], rel=1e-3)


def test_protected_vessels_move_on_their_own_tracks(voyage, plans):
    out, nmea, _ = voyage
    scenario, doc = plans["ais/voyage.nmea"]
    assert scenario.satellite_users.pattern == "ais" and len(scenario.satellite_users.tracks) == 2
    ro = read_ais(nmea)
    for j, mmsi in enumerate((367555001, 367555002)):
        kept, _ = clean_track(ro.reports[mmsi])
        for slot in doc["slots"][::3]:
            x, y, _ = slot["satellite_users_m"][j]
            lat, lon = _local_to_geodetic(scenario.origin, x, y)
            ref = _reference_position(kept, scenario.start_unix_s + slot["t_s"])
            assert GEOD.Inverse(lat, lon, *ref)["s12"] < 1.0
    # the interference limit holds at every protected vessel
    assert max(s["interference_dbm"] for s in doc["slots"]) <= scenario.channel.interference_limit_dbm + 1e-3


def test_radius_selects_the_vessels_nearby(voyage):
    out, _, _ = voyage
    scenario = load_scenario(_scenario(out, "ais/voyage.nmea", "[satellite_users]\nradius_m = 12000.0\n"))
    assert set(scenario.satellite_users.mmsi) == {367555001, 367555002}   # the inshore tug is 40 km away
    assert "protected vessels" in scenario.ship.track_note


def test_dead_reckoning_is_stated_and_capped(voyage):
    out, _, _ = voyage
    # the recording ends at 12:20: a service 12:15-12:25 needs 5 min of dead reckoning
    path = _scenario(out, "ais/voyage.nmea").read_text().replace("12:00:00Z", "12:15:00Z")
    (out / "late.toml").write_text(path)
    scenario = load_scenario(out / "late.toml")
    assert "dead-reckoned up to" in scenario.ship.track_note
    (out / "later.toml").write_text(path.replace("12:15:00Z", "12:25:00Z"))
    with pytest.raises(ScenarioError, match=r"beyond the dead-reckoning horizon \[ship\] extrapolate_max_s = 600 s"):
        load_scenario(out / "later.toml")
    (out / "early.toml").write_text(path.replace("12:15:00Z", "11:40:00Z"))
    with pytest.raises(ScenarioError, match="before the first report"):
        load_scenario(out / "early.toml")


@pytest.mark.parametrize("mutate, needle", [
    (lambda t: t.replace(f"mmsi = {SHIP}", "mmsi = 123456789"), "[ship] mmsi = 123456789: not in ais/voyage.nmea"),
    (lambda t: t.replace(f"mmsi = {SHIP}\n", ""), "give [ship] mmsi"),
    (lambda t: t.replace('start_utc = "2026-06-01T12:00:00Z"\n', ""), "[time] start_utc: AIS tracks need"),
    (lambda t: t.replace("2026-06-01T12:00:00Z", "2026-06-01T12:00:00"), "give the UTC offset"),
    (lambda t: t.replace("ais/voyage.nmea", "ais/nothere.nmea"), "AIS file not found"),
])
def test_bad_ais_scenarios_are_clear_errors(voyage, mutate, needle):
    out, _, _ = voyage
    path = out / "bad.toml"
    path.write_text(mutate(_scenario(out, "ais/voyage.nmea").read_text()))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_corrupt_and_truncated_nmea_is_reported_not_used(tmp_path):
    """Every sentence of a damaged log is either used or named with its reason."""
    lines = (ROOT / "examples" / "ais" / "voyage.nmea").read_text().splitlines()[:60]
    damaged = [ln[:-1] + ("0" if ln[-1] != "0" else "1") if k % 7 == 3 else ln for k, ln in enumerate(lines)]
    damaged.append(lines[0])                         # a first part with no second part
    damaged.append("garbage")
    damaged.append(lines[2].split("\\")[-1])       # a valid sentence without its tag block: no time
    (tmp_path / "d.nmea").write_text("\n".join(damaged) + "\n")
    ro = read_ais(tmp_path / "d.nmea")
    reasons = ro.reasons()
    assert reasons["checksum"] >= 5 and reasons["multi-part message never completed"] == 1
    assert reasons["not an AIS sentence"] == 1 and reasons["no time"] == 1
    used = sum(len(v) for v in ro.reports.values())
    assert used + len(ro.dropped) == len(damaged) - 2   # the two static parts make one (non-position) message


@pytest.mark.slow
def test_cli_plan_from_ais_prints_the_track_report(voyage, tmp_path):
    import subprocess
    import sys

    out, _, _ = voyage
    path = _scenario(out, "ais/voyage.csv")
    proc = subprocess.run([sys.executable, "-m", "uavplan", "plan", path, "--out", tmp_path / "o", "--no-check"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ship track: voyage.csv: MMSI 367123450: 181 reports used" in proc.stdout
    assert "launch at" in proc.stdout and "UTC" in proc.stdout
    doc = json.loads((tmp_path / "o" / "result.json").read_text())
    assert doc["scenario"]["ship"]["track"] and doc["scenario"]["ship"]["ais"] == ""
    header = (tmp_path / "o" / "power_schedule.csv").read_text().splitlines()[0]
    assert header == "t_s,seq,power_w,power_dbm,utc"
