"""File formats: real fixtures round-trip, our exports pass the real third-party parsers."""

import json
import math
import xml.etree.ElementTree as ET

import pytest
from pymavlink import mavwp

from mission_io.build import build_mission
from mission_io.export import render
from mission_io.qgc_plan import parse_qgc_plan, read_qgc_plan, write_qgc_plan
from mission_io.schedule import read_schedule, write_schedule
from mission_io.wpl import parse_wpl, read_wpl, write_wpl
from uavplan.arduplane.mission import MissionItem
from uavplan.errors import MissionFormatError

from ..conftest import FIXTURES

TOL_DEG = 1e-7
TOL_ALT_M = 1e-3  # MAVLink's z is a float32
PLAN_FIXTURES = sorted((FIXTURES / "qgc-plan").glob("*.plan"))
WPL_FIXTURES = sorted((FIXTURES / "wpl").iterdir())


def _assert_same(a: list[MissionItem], b: list[MissionItem]):
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        diff = x.same_as(y)
        assert diff is None, f"item {k}: {diff}"


@pytest.mark.parametrize("path", PLAN_FIXTURES, ids=lambda p: p.name)
def test_plan_fixtures_round_trip(path, tmp_path):
    m = read_qgc_plan(path)
    raw = json.loads(path.read_text())
    assert len(m.items) == len(raw["mission"]["items"])
    out = tmp_path / "out.plan"
    write_qgc_plan(m, out)
    back = read_qgc_plan(out)
    _assert_same(list(m.items), list(back.items))
    assert back.home.same_as(m.home) is None
    assert back.flavour == m.flavour
    doc = json.loads(out.read_text())
    assert doc["geoFence"] == raw["geoFence"] and doc["rallyPoints"] == raw["rallyPoints"]


def test_plan_fixture_details():
    m = read_qgc_plan(FIXTURES / "qgc-plan" / "ArduPilotSITL-ArduPlane.plan")
    assert m.flavour == "ardupilot"
    cmds = [it.command for it in m.items]
    assert cmds[:2] == [22, 16] and 178 in cmds and cmds[-1] == 21
    speed = m.items[cmds.index(178)]
    assert speed.params[:3] == [1.0, 18.0, -1.0]
    loiter = m.items[cmds.index(18)]
    assert loiter.altitude_m is None and loiter.extras["AltitudeMode"] == 3  # null param kept as unset
    legacy = read_qgc_plan(FIXTURES / "qgc-plan" / "SectionTest.plan")
    assert legacy.items[0].latitude_deg == pytest.approx(47.63311996) and legacy.items[0].altitude_m == 20.0


@pytest.mark.parametrize("path", WPL_FIXTURES, ids=lambda p: p.name)
def test_wpl_fixtures_round_trip(path, tmp_path):
    m = read_wpl(path)
    lines = [ln for ln in path.read_text().splitlines()[1:] if ln.strip() and not ln.startswith("#")]
    assert len(m.items) + 1 == len(lines)
    out = tmp_path / "out.waypoints"
    write_wpl(m, out)
    back = read_wpl(out)
    _assert_same([m.home] + list(m.items), [back.home] + list(back.items))
    assert b"\r" not in out.read_bytes()
    # pymavlink reads our copy with the same values.
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(out)) == len(lines)
    for k, it in enumerate([m.home] + list(m.items)):
        w = loader.wp(k)
        assert (w.command, w.frame) == (it.command, it.frame)
        assert abs(w.x - (it.latitude_deg or 0.0)) <= TOL_DEG and abs(w.y - (it.longitude_deg or 0.0)) <= TOL_DEG


def test_crlf_and_comments_are_read():
    text = ("QGC WPL 110\r\n# a comment\r\n\r\n0\t1\t0\t16\t0\t0\t0\t0\t1.5\t2.5\t3\t1\r\n"
            "1 0 3 16 0 0 0 0 1.6 2.6 100 1\r\n")
    m = parse_wpl(text, source="x.txt")
    assert m.home.latitude_deg == 1.5 and m.items[0].longitude_deg == 2.6 and m.items[0].altitude_m == 100.0


@pytest.mark.parametrize("text, needle", [
    ("", "x.txt:1: empty file"),
    ("QGC WPL 100\n", "x.txt:1: expected the header"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "x.txt:2: expected 12"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tabc\t2\t3\t1\n", "x.txt:2: field 9 (latitude) = 'abc'"),
    ("QGC WPL 110\n0\t1\t0\tX\t0\t0\t0\t0\t1\t2\t3\t1\n", "x.txt:2: field 4 (command)"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n2\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n",
     "x.txt:3: field 1 (index)"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t2\t3\t1\n", "x.txt:2: latitude_deg"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\t7\n", "x.txt:2: field 12 (autocontinue)"),
])
def test_malformed_wpl_names_file_line_field(text, needle):
    with pytest.raises(MissionFormatError) as exc:
        parse_wpl(text, source="x.txt")
    assert needle in str(exc.value)


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d.pop("geoFence"), "geoFence: missing section"),
    (lambda d: d.update(fileType="Mission"), "fileType"),
    (lambda d: d["mission"]["items"][1]["params"].pop(), "mission.items[1].params: expected 7 params"),
    (lambda d: d["mission"]["items"][2].update(command="16"), "mission.items[2].command: expected an integer"),
    (lambda d: d["mission"]["items"][0].update(type="ComplexItem", complexItemType="survey"),
     "mission.items[0]: ComplexItem"),
    (lambda d: d["mission"]["items"][3]["params"].__setitem__(4, "north"), "mission.items[3].params[4]"),
    (lambda d: d["mission"].update(version=9), "mission.version"),
])
def test_malformed_plan_names_the_key(mutate, needle):
    doc = json.loads((FIXTURES / "qgc-plan" / "ArduPilotSITL-ArduPlane.plan").read_text())
    mutate(doc)
    with pytest.raises(MissionFormatError) as exc:
        parse_qgc_plan(json.dumps(doc), source="m.plan")
    assert needle in str(exc.value) and str(exc.value).startswith("m.plan")


def test_invalid_json_gives_line():
    with pytest.raises(MissionFormatError, match=r"^m.plan:2:\d+: not valid JSON"):
        parse_qgc_plan('{"fileType": "Plan",\n "mission": ]', source="m.plan")


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def exported(request, default_result):
    _, doc, plan = default_result
    return build_mission(plan, flavour=request.param), plan, doc


def _check_imported(imported, expected: list[MissionItem]):
    assert len(imported) == len(expected)
    for got, it in zip(imported, expected):
        assert (got.command, got.frame, bool(got.autocontinue)) == (it.command, it.frame, it.autocontinue)
        if it.positional:
            assert abs(got.x / 1e7 - it.latitude_deg) <= TOL_DEG
            assert abs(got.y / 1e7 - it.longitude_deg) <= TOL_DEG
            if it.altitude_m is None:
                assert math.isnan(got.z)  # unset stays unset
            else:
                assert abs(got.z - it.altitude_m) <= TOL_ALT_M
        for k, p in enumerate((got.param1, got.param2, got.param3, got.param4)):
            if it.params[k] is None:
                assert math.isnan(p)
            else:
                assert p == pytest.approx(it.params[k], rel=1e-6, abs=1e-6)


def test_exported_plan_is_read_by_mavsdk(exported, tmp_path, mavsdk_mission_raw):
    exp, plan, doc = exported
    path = tmp_path / "mission.plan"
    path.write_text(render("plan", exp, plan, doc))
    data = mavsdk_mission_raw.import_qgroundcontrol_mission(str(path))
    _check_imported(data.mission_items, list(exp.mission.items))
    # The plan carries exactly QGC's top-level keys and empty v2 fence/rally sections.
    d = json.loads(path.read_text())
    assert set(d) == {"fileType", "geoFence", "groundStation", "mission", "rallyPoints", "version"}
    assert d["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert d["rallyPoints"] == {"points": [], "version": 2}
    assert set(d["mission"]) == {"cruiseSpeed", "firmwareType", "globalPlanAltitudeMode", "hoverSpeed", "items",
                                 "plannedHomePosition", "vehicleType", "version"}
    assert d["mission"]["firmwareType"] == {"ardupilot": 3, "px4": 12}[exp.mission.flavour]


def test_exported_wpl_is_read_by_mavsdk_and_pymavlink(exported, tmp_path, mavsdk_mission_raw):
    exp, plan, doc = exported
    path = tmp_path / "mission.waypoints"
    path.write_text(render("wpl", exp, plan, doc))
    expected = [exp.mission.home] + list(exp.mission.items)
    data = mavsdk_mission_raw.import_mission_planner_mission(str(path))
    _check_imported(data.mission_items, expected)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(expected)
    for k, it in enumerate(expected):
        w = loader.wp(k)
        assert (w.seq, w.command, w.frame) == (k, it.command, it.frame)
        if it.positional:
            assert abs(w.x - it.latitude_deg) <= TOL_DEG and abs(w.y - it.longitude_deg) <= TOL_DEG
    # >= 7 decimals for degrees, 12 tab-separated fields.
    row = path.read_text().splitlines()[4]
    fields = row.split("\t")
    assert len(fields) == 12 and len(fields[8].split(".")[1]) >= 7


def test_geojson_and_kml(exported):
    exp, plan, doc = exported
    gj = json.loads(render("geojson", exp, plan, doc))
    assert gj["type"] == "FeatureCollection"
    track = gj["features"][0]
    assert track["geometry"]["type"] == "LineString"
    points = [f for f in gj["features"] if f["geometry"]["type"] == "Point"]
    assert len(points) == len(plan.times_s)
    lon, lat, alt = points[0]["geometry"]["coordinates"]  # RFC 7946 order: lon, lat
    assert (lat, lon) == (pytest.approx(exp.waypoints_geo[0, 0], abs=1e-8),
                          pytest.approx(exp.waypoints_geo[0, 1], abs=1e-8))
    assert points[3]["properties"]["t_s"] == plan.times_s[3]
    assert points[3]["properties"]["power_w"] == pytest.approx(plan.power_w[3])
    root = ET.fromstring(render("kml", exp, plan, doc))
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    assert len(root.findall(".//k:Placemark", ns)) == len(plan.times_s) + 3
    coords = root.find(".//k:LineString/k:coordinates", ns).text.split()
    assert len(coords) == len(plan.times_s) + 1


def test_schedule_round_trip(exported, tmp_path):
    exp, plan, doc = exported
    path = tmp_path / "power_schedule.csv"
    path.write_text(write_schedule(exp.schedule))
    assert path.read_text().splitlines()[0] == "t_s,seq,power_w,power_dbm"
    rows = read_schedule(path)
    assert [r.t_s for r in rows] == list(plan.times_s)
    assert [r.power_w for r in rows] == pytest.approx(list(plan.power_w), rel=1e-8)
    assert [r.seq for r in rows] == list(exp.waypoint_seqs)


def test_mission_item_rejects_nonsense():
    with pytest.raises(ValueError):
        MissionItem(command=16, frame=3, latitude_deg=123.0, longitude_deg=0.0)
    assert MissionItem(command=16, frame=3, param4=float("nan")).param4 is None


def _v2_sections(path) -> bool:
    doc = json.loads(path.read_text())
    return doc["geoFence"]["version"] == 2 and doc["rallyPoints"]["version"] == 2


@pytest.mark.parametrize("path", [p for p in PLAN_FIXTURES if _v2_sections(p)], ids=lambda p: p.name)
def test_our_plan_reader_agrees_with_mavsdk(path, mavsdk_mission_raw):
    # MAVSDK 4.1 refuses geoFence/rallyPoints version 1 (SectionTest.plan, ce_geofence_rd_134.plan),
    # which QGC and our reader accept.
    ours = read_qgc_plan(path)
    theirs = mavsdk_mission_raw.import_qgroundcontrol_mission(str(path)).mission_items
    _check_imported(theirs, list(ours.items))


@pytest.mark.parametrize("path", [p for p in WPL_FIXTURES if b"\r" not in p.read_bytes()], ids=lambda p: p.name)
def test_our_wpl_reader_agrees_with_mavsdk(path, mavsdk_mission_raw):
    # MAVSDK 4.1's Mission Planner importer rejects CRLF files ("Invalid autocontinue field"), so
    # the comparison runs on the LF fixtures; our reader accepts both.
    ours = read_wpl(path)
    theirs = mavsdk_mission_raw.import_mission_planner_mission(str(path)).mission_items
    _check_imported(theirs, [ours.home] + list(ours.items))
