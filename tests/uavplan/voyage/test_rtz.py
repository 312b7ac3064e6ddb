"""RTZ routes read as the standard and a third-party checker say: the working group's sample files, each valid one
read to the same waypoints and times as an independent parse (lxml with libxml2's XSD validation of the same
published schemas), each invalid one refused with one line — and, through ``uavplan plan``, exit 2."""

from __future__ import annotations

import re
import shutil
import zipfile
from datetime import datetime
from pathlib import Path

import pytest
from lxml import etree

from uavplan.app.cli import main
from uavplan.errors import ScenarioError
from uavplan.units import M_S_PER_KNOT
from uavplan.voyage.rtz import M_PER_NM, read_rtz

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "rtz"
SCHEMAS = Path(__file__).resolve().parents[3] / "uavplan" / "voyage" / "rtz_schemas"


def _verdicts() -> dict[str, bool]:
    """The third-party checker's verdict per sample file (its report: path, then SUCCESS/FAILURE; the report was
    written on Windows, whose file names ignore case)."""
    files = {p.relative_to(FIXTURES).as_posix().casefold(): p.relative_to(FIXTURES).as_posix()
             for p in FIXTURES.rglob("*.rtz*")}
    out, current = {}, None
    for line in (FIXTURES / "checker_report.txt").read_text().splitlines():
        if line.startswith("C:\\"):
            current = files[line.split("SampleFiles\\", 1)[1].replace("\\", "/").casefold()]
        elif current and (line.startswith("SUCCESS") or line.startswith("FAILURE")):
            out[current] = line.startswith("SUCCESS")
            current = None
    return out


VERDICTS = _verdicts()
VALID = sorted(k for k, ok in VERDICTS.items() if ok)
INVALID = sorted(k for k, ok in VERDICTS.items() if not ok)


def test_the_report_covers_every_sample():
    files = {p.relative_to(FIXTURES).as_posix() for p in FIXTURES.rglob("*.rtz*")}
    assert files == set(VERDICTS)
    assert len(VALID) >= 12 and len(INVALID) >= 12


def _independent(path: Path):
    """lxml: validate against the version's XSD, then waypoints (id, lat, lon, radius) and every schedule's
    elements (id, eta, etd) by XPath."""
    if path.suffix == ".rtzp":
        with zipfile.ZipFile(path) as zf:
            name = next(n for n in zf.namelist() if n.lower() == f"{path.stem.lower()}.rtz")
            doc = etree.fromstring(zf.read(name))
    else:
        doc = etree.parse(str(path)).getroot()
    version = doc.get("version")
    schema = etree.XMLSchema(etree.parse(str(SCHEMAS / f"rtz_{version.replace('.', '_')}.xsd")))
    assert schema.validate(doc), schema.error_log.last_error
    ns = {"r": doc.nsmap[None]}
    wps = [(int(w.get("id")), float(w.xpath("r:position/@lat", namespaces=ns)[0]),
            float(w.xpath("r:position/@lon", namespaces=ns)[0])) for w in doc.xpath("//r:waypoints/r:waypoint",
                                                                                   namespaces=ns)]
    default_r = doc.xpath("//r:defaultWaypoint/@radius", namespaces=ns)
    radii = [float(w.get("radius", default_r[0] if default_r else 0.0)) for w in
             doc.xpath("//r:waypoints/r:waypoint", namespaces=ns)]

    def t(text):
        return None if text is None else datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()

    schedules = {}
    for sch in doc.xpath("//r:schedules/r:schedule", namespaces=ns):
        for kind in ("calculated", "manual"):
            els = sch.xpath(f"r:{kind}/r:scheduleElement", namespaces=ns)
            if els:
                schedules[(int(sch.get("id")), kind)] = [(int(e.get("waypointId")), t(e.get("eta")), t(e.get("etd")),
                                                          float(e.get("speed")) if e.get("speed") else None)
                                                         for e in els]
    return wps, radii, schedules


@pytest.mark.parametrize("name", VALID)
def test_valid_samples_read_as_an_independent_parse(name):
    path = FIXTURES / name
    route = read_rtz(path)
    wps, radii, schedules = _independent(path)
    assert [(w.id, w.lat_deg, w.lon_deg) for w in route.waypoints] == wps
    assert [w.turn_radius_m for w in route.waypoints] == pytest.approx([r * M_PER_NM for r in radii])
    ours = {(s.id, s.kind): [(e.waypoint_id, e.eta_unix_s, e.etd_unix_s,
                              None if e.speed_m_s is None else e.speed_m_s / M_S_PER_KNOT) for e in s.elements]
            for s in route.schedules}
    assert ours.keys() == schedules.keys()
    for key, elements in schedules.items():
        assert [e[:3] for e in ours[key]] == [e[:3] for e in elements]
        assert [e[3] for e in ours[key]] == pytest.approx([e[3] for e in elements])


@pytest.mark.parametrize("name", INVALID)
def test_invalid_samples_refused_in_one_line(name):
    with pytest.raises(ScenarioError) as info:
        read_rtz(FIXTURES / name)
    text = str(info.value)
    assert "\n" not in text and str(FIXTURES / name) in text
    assert "Traceback" not in text


def test_rtzp_holds_the_same_route_as_its_rtz():
    a = read_rtz(FIXTURES / "Rtzp/WithAttachments/rtzp_with_attachments.rtzp")
    b = read_rtz(FIXTURES / "Rtzp/WithAttachments/source/rtzp_with_attachments.rtz")
    assert a.waypoints == b.waypoints and a.schedules == b.schedules
    assert read_rtz(FIXTURES / "Rtzp/Basic/defaultwaypoint.rtzp").waypoints == \
        read_rtz(FIXTURES / "Rtzp/Basic/DefaultWaypoint.rtz").waypoints


def test_default_waypoint_supplies_radius_and_leg():
    route = read_rtz(FIXTURES / "AllOptionalElements/RTZ1.2AllOptionalElementsAndAttributes.rtz")
    by_id = {w.id: w for w in route.waypoints}
    assert by_id[2].turn_radius_m == pytest.approx(0.3 * M_PER_NM)     # its own
    assert by_id[43].turn_radius_m == pytest.approx(0.6 * M_PER_NM)    # the default's
    assert by_id[2].geometry == "Loxodrome" and by_id[43].geometry == "Orthodrome"   # own, default
    assert by_id[43].speed_max_m_s == pytest.approx(18 * M_S_PER_KNOT)


def _copy(tmp_path: Path, name: str, text_edit=None, new_name: str | None = None) -> Path:
    src = FIXTURES / name
    dst = tmp_path / (new_name or src.name)
    if text_edit is None:
        shutil.copy(src, dst)
    else:
        dst.write_text(text_edit(src.read_text()))
    return dst


@pytest.mark.parametrize("edit, words", [
    (lambda s: s.replace('<position lat="36.4846"', '<position lat="96.4846"', 1), "lat"),
    (lambda s: s.replace('version="1.2"', 'version="1.3"', 1), "version"),
    (lambda s: s.replace('xmlns="http://www.cirm.org/RTZ/1/2"', 'xmlns="http://example.com/route"', 1), "namespace"),
    (lambda s: s.replace('<position lat="36.4667" lon="140.6500833333" />', '', 1), "position"),
    (lambda s: s.replace('eta="2020-02-18T00:04:22Z"', 'eta="2020-02-17T23:04:22Z"', 1), "backwards"),
    (lambda s: s[: len(s) // 2], "well-formed"),
])
def test_broken_routes_name_the_element(tmp_path, edit, words):
    path = _copy(tmp_path, "AllOptionalElements/RTZ1.2AllOptionalElementsAndAttributes.rtz", edit)
    with pytest.raises(ScenarioError, match=words):
        read_rtz(path)


def test_not_rtz_is_refused(tmp_path):
    gpx = tmp_path / "voyage.gpx"
    gpx.write_text('<?xml version="1.0"?><gpx version="1.1"><rte><rtept lat="1" lon="2"/></rte></gpx>')
    with pytest.raises(ScenarioError, match="RTZ file"):
        read_rtz(gpx)
    fake = tmp_path / "voyage.rtz"
    fake.write_text('<?xml version="1.0"?><gpx version="1.1"><rte><rtept lat="1" lon="2"/></rte></gpx>')
    with pytest.raises(ScenarioError, match="not an RTZ route"):
        read_rtz(fake)


SCENE = """
[time]
start_utc = "2020-02-18T00:00:00Z"
slots = 4
slot_s = 30.0
[ship]
route = "{route}"
"""


@pytest.mark.parametrize("name", INVALID)
def test_plan_refuses_an_invalid_route_with_exit_2(tmp_path, capsys, name):
    route = _copy(tmp_path, name)
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.format(route=route.name))
    assert main(["plan", str(scene), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and route.name in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_validation_errors_carry_the_path_without_namespaces():
    with pytest.raises(ScenarioError) as info:
        read_rtz(FIXTURES / "Errors/MainlineErrors/GeometryTypeError.rtz")
    assert re.search(r"/route/waypoints/waypoint\[6\]/leg: .*GreatCircle", str(info.value))
    assert "{http" not in str(info.value).split(": not valid")[1].split("(the RTZ")[0]
