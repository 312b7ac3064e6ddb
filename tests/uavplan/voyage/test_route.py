"""A route's path and timing against independent references: rhumb lines are straight on pyproj's Mercator and as
long as geographiclib's geodesic sum of their pieces; turns are circles of their radius tangent to both legs
(closed forms in a local azimuthal plane); the schedule's times put the ship at its waypoints; and the whole
voyage of ``tests/route_scene.py`` (a ship integrated in a plane, not by the route code) is reproduced from its
RTZ file and AIS history, lateness included."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic
from pyproj import Proj

from tests.route_scene import START, Voyage, _iso, write_scene
from uavplan.errors import ScenarioError
from uavplan.model.scenario import load_scenario
from uavplan.voyage.route import rhumb_direct, rhumb_inverse, route_track
from uavplan.voyage.rtz import read_rtz

GEO = Geodesic.WGS84
MERC = Proj(proj="merc", ellps="WGS84")
PARAMS = str(Path(__file__).resolve().parents[3] / "examples" / "arduplane_sitl_plane.parm")


def _geodesic_length(lat, lon):
    return sum(GEO.Inverse(lat[k], lon[k], lat[k + 1], lon[k + 1])["s12"] for k in range(len(lat) - 1))


@pytest.mark.parametrize("lat1, lon1, course, dist_km", [
    (36.0, 120.9, 30.0, 50.0), (-45.1, 150.4, 240.0, 2000.0), (60.0, -5.0, 89.9, 300.0), (10.0, 179.5, 95.0, 400.0),
    (0.0, 0.0, 0.0, 1000.0), (-70.0, -60.0, 135.0, 800.0), (51.6, -5.2, 270.0, 120.0), (22.2, -158.7, 180.0, 3000.0)])
def test_rhumb_line_is_straight_on_mercator_and_as_long_as_its_geodesic_pieces(lat1, lon1, course, dist_km):
    s = np.linspace(0.0, dist_km * 1000.0, 2001)
    lat, lon = rhumb_direct(lat1, lon1, course, s)
    x, y = MERC(lon, lat)
    x = np.unwrap(x, period=2 * math.pi * 6378137.0)          # across the date line
    heading = np.degrees(np.arctan2(np.diff(x), np.diff(y))) % 360.0
    assert np.max(np.abs((heading - course + 180) % 360 - 180)) < 1e-6
    assert _geodesic_length(lat, lon) == pytest.approx(dist_km * 1000.0, rel=2e-6)
    back_course, back_len = rhumb_inverse(lat1, lon1, float(lat[-1]), float(lon[-1]))
    assert back_course == pytest.approx(course % 360.0, abs=1e-7)
    assert back_len == pytest.approx(dist_km * 1000.0, rel=1e-9)


def _path_checks(route, track):
    """The path is continuous (every piece starts where the one before ends, geographiclib) and, where a turn
    joins two legs, its course too (the arc is tangent to both)."""
    pieces = track.path.pieces
    for a, b in zip(pieces[:-1], pieces[1:]):
        la, lo, ca = a.at(np.array([a.length_m]))
        lb, lob, cb = b.at(np.array([0.0]))
        assert GEO.Inverse(la[0], lo[0], lb[0], lob[0])["s12"] < 0.05
        if "arc" in (a.kind, b.kind):
            assert abs((ca[0] - cb[0] + 180) % 360 - 180) < 0.05


def test_turns_are_circles_of_their_radius_tangent_to_both_legs(tmp_path):
    v = Voyage(turn_deg=70.0, radius_nm=0.4)
    paths = write_scene(tmp_path, v, params_file=PARAMS)
    route = read_rtz(tmp_path / "turn_and_slow.rtz")
    track = route_track(route)
    _path_checks(route, track)
    arc = next(p for p in track.path.pieces if p.kind == "arc")
    r = 0.4 * 1852.0
    assert arc.radius_m == pytest.approx(r)
    assert arc.length_m == pytest.approx(r * math.radians(70.0), rel=1e-3)
    wp = route.waypoints[1]
    local = Proj(proj="aeqd", lat_0=wp.lat_deg, lon_0=wp.lon_deg, ellps="WGS84")
    ss = np.linspace(arc.s0_m, arc.s0_m + arc.length_m, 41)
    la, lo, _ = track.path.at(ss)
    x, y = local(lo, la)
    cx, cy = local(arc.lon_deg, arc.lat_deg)
    assert np.hypot(x - cx, y - cy) == pytest.approx(np.full(41, r), abs=0.05)
    # the waypoint is passed at R (sec(D/2) - 1) from it, the arc's middle (closed form)
    la, lo, _ = track.path.at(track.path.passing_m[1])
    assert GEO.Inverse(wp.lat_deg, wp.lon_deg, la[0], lo[0])["s12"] == pytest.approx(
        r * (1 / math.cos(math.radians(35.0)) - 1), abs=0.2)
    assert paths["route"].exists()


@pytest.mark.parametrize("name", ["MikhailTestFilesConvertedTo12/JPNGO_STLAW_MANUFACTURER_RTZ.rtz",
                                  "AllOptionalElements/RTZ1.2AllOptionalElementsAndAttributes.rtz"])
def test_ocean_routes_keep_their_schedule(name):
    """Real routes across oceans and the date line: at every calculated ETA the ship is where the waypoint is
    passed; the legs stay continuous."""
    from tests.uavplan.voyage.test_rtz import FIXTURES

    route = read_rtz(FIXTURES / name)
    track = route_track(route)
    _path_checks(route, track)
    sched = next(s for s in route.schedules if s.kind == "calculated")
    for e in sched.elements:
        k = [w.id for w in route.waypoints].index(e.waypoint_id)
        t = e.eta_unix_s if e.eta_unix_s is not None else e.etd_unix_s
        assert track.station_m(t) == pytest.approx(track.path.passing_m[k], abs=1.0)
    lon = track.path.at(np.linspace(0, track.path.length_m, 5000))[1]
    assert np.all(np.abs(lon) <= 180.0)


def test_stay_and_speeds_without_etas(tmp_path):
    src = (tmp_path / "turn_and_slow.rtz")
    write_scene(tmp_path, Voyage(), params_file=PARAMS)
    body = src.read_text()
    manual = body.replace("<calculated>", "<manual>").replace("</calculated>", "</manual>")
    manual = manual.replace(manual[manual.index('<scheduleElement waypointId="2"'):].split("/>")[0] + "/>",
                            '<scheduleElement waypointId="2" eta="2026-06-01T12:03:00Z" etd="2026-06-01T12:05:00Z"/>')
    src.write_text(manual)
    track = route_track(read_rtz(src))
    t_eta = START + 180.0
    assert track.station_m(t_eta) == pytest.approx(track.station_m(t_eta + 120.0))           # the stay
    assert track.station_m(t_eta + 60.0) == pytest.approx(track.path.passing_m[1])
    assert track.station_m(t_eta + 150.0) > track.path.passing_m[1] + 10.0
    # no schedule: the departure and the speed the user gives
    plain = body[: body.index("<schedules>")] + "</route>\n"
    src.write_text(plain)
    track = route_track(read_rtz(src), speed_m_s=5.0, departure_unix_s=START)
    assert track.station_m(START + 100.0) == pytest.approx(500.0, abs=1e-6)
    track = route_track(read_rtz(src), departure_unix_s=START)                                 # the legs' speedMax
    assert track.station_m(START + 100.0) == pytest.approx(100.0 * 14 * 1852 / 3600, abs=1e-6)
    with pytest.raises(ScenarioError, match="no time"):
        route_track(read_rtz(src))


@pytest.mark.parametrize("v", [Voyage(), Voyage(late_s=-75.0, turn_deg=45.0, radius_nm=0.15),
                               Voyage(late_s=300.0, turn_deg=110.0, speed1_m_s=7.5, speed2_m_s=2.0),
                               Voyage(late_s=0.0, turn_deg=20.0, radius_nm=0.6, speed2_m_s=5.0)])
def test_the_voyage_from_its_route_and_ais_is_the_true_track(tmp_path, v):
    """The forecast made at the service's start from the RTZ and the AIS history (which shows the lateness) is the
    true track of the service to within a few metres; dead reckoning alone is kilometres off by the end."""
    paths = write_scene(tmp_path, v, params_file=PARAMS)
    truth = load_scenario(paths["truth"]).ship_positions_m()
    planned = load_scenario(paths["route"])
    assert np.max(np.linalg.norm(planned.ship_positions_m() - truth, axis=1)) < 3.0
    m = re.search(r"([0-9.]+) min (behind|ahead of) its schedule", planned.ship.track_note)
    assert m is not None
    late_s = float(m.group(1)) * 60 * (1 if m.group(2) == "behind" else -1)
    assert late_s == pytest.approx(v.late_s, abs=6.0)        # the note's 0.1 min
    if v.turn_deg >= 45:
        reckoned = load_scenario(paths["ais"]).ship_positions_m()
        assert np.linalg.norm(reckoned[-1] - truth[-1]) > 1000.0



def test_protected_vessels_on_their_routes(tmp_path):
    """``[satellite_users] routes``: a protected vessel on its own RTZ route (a straight rhumb leg at 4 m/s from its
    ETD) is at its waypoints at its ETAs and between them on the line (geographiclib), timed by its AIS reports."""
    paths = write_scene(tmp_path, Voyage(), params_file=PARAMS)
    t_dep, t_arr = START - 300.0, START + 1500.0
    a, b = (35.99, 120.93), None
    g = GEO.Direct(a[0], a[1], 45.0, 4.0 * (t_arr - t_dep))
    b = (g["lat2"], g["lon2"])
    (tmp_path / "tanker.rtz").write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<route xmlns="http://www.cirm.org/RTZ/1/1" version="1.1">\n'
        '<routeInfo routeName="tanker" vesselMMSI="412000999"/>\n<waypoints>\n'
        f'<waypoint id="1"><position lat="{a[0]}" lon="{a[1]}"/></waypoint>\n'
        f'<waypoint id="2"><position lat="{b[0]:.8f}" lon="{b[1]:.8f}"/><leg geometryType="Orthodrome"/></waypoint>\n'
        '</waypoints>\n<schedules><schedule id="1"><calculated>\n'
        f'<scheduleElement waypointId="1" etd="{_iso(t_dep)}"/>\n'
        f'<scheduleElement waypointId="2" eta="{_iso(t_arr)}"/>\n'
        '</calculated></schedule></schedules>\n</route>\n')
    text = paths["route"].read_text().replace('pattern = "alternating"\noffset_m = 1500.0', 'routes = ["tanker.rtz"]')
    paths["route"].write_text(text)
    sc = load_scenario(paths["route"])
    assert sc.satellite_users.pattern == "ais" and list(sc.satellite_users.mmsi) == [412000999]
    sat = sc.satellite_positions_m()[:, 0, :]
    for t, (x, y) in zip(sc.slot_times_unix_s(), sat[:, :2]):
        want = GEO.Direct(a[0], a[1], 45.0, 4.0 * (t - t_dep))
        wx, wy, _ = sc.frame.geodetic_to_local(want["lat2"], want["lon2"], 0.0)
        assert math.hypot(x - wx, y - wy) < 1.0
    assert "routes[0]: tanker (RTZ 1.1" in sc.ship.track_note
