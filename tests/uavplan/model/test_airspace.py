"""``[airspace]``: the fence geometry against shapely (an independent implementation: GEOS), the scenario keys and
their errors, and plans that keep their flown path out of a keep-out zone across the unconstrained plan's path —
checked by the simulator's flight of the exported mission, and costed against the same solve without the fence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon

from mission_io.export import make_export
from sim.check import run_check
from uavplan.errors import InfeasibleError, ScenarioError
from uavplan.model import airspace as air
from uavplan.model.scenario import load_scenario, parse_scenario
from uavplan.model.vehicle import params_for
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.result import read_result

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "small_uav.toml"


@pytest.mark.parametrize("seed", range(6))
def test_clearance_is_shapelys_signed_distance(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    radius = rng.uniform(300, 1500, n)
    verts = np.column_stack([radius * np.cos(ang), radius * np.sin(ang)])        # star-shaped, may be non-convex
    pts = rng.uniform(-2000, 2000, (400, 2))
    ref = Polygon(verts)
    assert ref.is_valid
    d_ref = np.array([ref.exterior.distance(Point(p)) for p in pts])
    inside = np.array([ref.contains(Point(p)) for p in pts])
    for inclusion in (True, False):
        z = air.polygon("p", verts, inclusion)
        want = np.where(inside, d_ref, -d_ref) if inclusion else np.where(inside, -d_ref, d_ref)
        assert np.allclose(air.clearance_m(z, pts), want, atol=1e-6)
    hull = np.asarray(ref.convex_hull.exterior.coords)[:-1]
    assert Polygon(air.convex_hull(verts)).equals(Polygon(hull))
    assert air.is_convex(verts) == bool(shapely.equals(ref, ref.convex_hull))
    c = air.circle("c", (100.0, -50.0), 400.0, False)
    assert np.allclose(air.clearance_m(c, pts), [Point(100, -50).distance(Point(p)) - 400.0 for p in pts], atol=1e-6)


def test_a_self_intersecting_polygon_is_named():
    bow_tie = [[0, 0], [1, 1], [1, 0], [0, 1]]
    assert air.self_intersection(bow_tie) is not None and not Polygon(bow_tie).is_valid
    assert air.self_intersection([[0, 0], [1, 0], [1, 1], [0, 1]]) is None
    with pytest.raises(ScenarioError, match=r"\[airspace\] exclusions_geo\[0\]: the polygon crosses itself"):
        parse_scenario("[airspace]\nexclusions_geo = [[[35.0, -75.0], [35.1, -74.9], [35.1, -75.0], [35.0, -74.9]]]\n")


@pytest.mark.parametrize("text, needle", [
    ("inclusion_geo = [[35.0, -75.0], [35.1, -75.0]]", "at least 3 distinct vertices"),
    ("inclusion_geo = [[95.0, -75.0], [35.1, -75.0], [35.1, -74.9]]", "latitude within [-90, 90]"),
    ("circles_geo = [{ lat_deg = 35.0, lon_deg = -75.0 }]", "radius_m"),
    ("circles_geo = [{ lat_deg = 35.0, lon_deg = -75.0, radius_m = -5 }]", "must be in (0, 1e6]"),
    ("rally_geo = [[35.0, -75.0]]", "[lat, lon, alt_m]"),
    ("floor_m = 300\nceiling_m = 200", "must be below ceiling_m"),
    # the launch site (the ground below the TBS, the origin) inside a keep-out circle
    ("circles_geo = [{ lat_deg = 35.2505, lon_deg = -75.5288, radius_m = 500 }]", "the launch site"),
])
def test_bad_airspace_keys_are_named(text, needle):
    with pytest.raises(ScenarioError, match=None) as exc:
        parse_scenario(f"[airspace]\n{text}\n")
    assert needle in str(exc.value) and "[airspace]" in str(exc.value)


@pytest.fixture(scope="module")
def free_plan():
    sc = load_scenario(EXAMPLE)
    params = params_for(sc)
    out = plan_scenario(sc, params=params)
    return sc, params, out, read_result(out.doc).waypoints_m


def _keep_out(sc, wp, radius_m: float, **extra):
    c = wp[len(wp) // 2]
    lat, lon, _ = sc.frame.local_to_geodetic(c[0], c[1], 0.0)
    return sc.replace(**{"airspace.circles_geo": [{"lat_deg": float(lat), "lon_deg": float(lon), "radius_m": radius_m}],
                         **extra})


@pytest.mark.parametrize("radius_m, standoff_m", [(250.0, 0.0), (180.0, 1450.0)])
def test_a_keep_out_zone_across_the_path_is_planned_around_and_the_flight_stays_out(free_plan, radius_m, standoff_m):
    sc, params, free, wp = free_plan
    fenced = _keep_out(sc, wp, radius_m, **{"airspace.standoff_m": standoff_m})
    zone = fenced.zones()[0]
    assert float(np.min(air.clearance_m(zone, wp))) < 0.0                 # the unconstrained plan flies through it
    out = plan_scenario(fenced, params=params)
    a = out.doc["airspace"]
    assert a["bound"] and a["least_clearance_m"] >= a["clearance_kept_m"] - 0.01
    assert a["cost_db"] == pytest.approx(free.doc["min_snr_db"] - out.doc["min_snr_db"], abs=1e-3)
    assert a["cost_db"] > 0.0
    # the simulator flies the exported mission: the whole flight (takeoff to landing) clears every zone
    plan = read_result(out.doc)
    exp = make_export(plan, params=params)
    check = run_check(exp.mission, fenced, params, schedule=exp.schedule)
    assert check.doc["verdict"] == "PASS", check.doc["reasons"]
    zones = {z["zone"]: z["least_clearance_m"] for z in check.doc["airspace"]}
    assert zones["circle 1"] > 0.0
    if standoff_m:
        assert zones["stand-off of protected vessel 1"] > 0.0
    # and independently: shapely's distance of the flown track from the circle
    circle = Point(*zone.center_m).buffer(radius_m, quad_segs=256)
    assert min(circle.exterior.distance(Point(p)) for p in check.track.pos_local_m[::10, :2]) > 0.0


def test_an_unconstrained_plan_through_the_zone_fails_the_check(free_plan):
    sc, params, free, wp = free_plan
    fenced = _keep_out(sc, wp, 250.0)
    exp = make_export(read_result(free.doc), params=params)
    check = run_check(exp.mission, fenced, params, schedule=exp.schedule)
    assert check.doc["verdict"] == "FAIL"
    assert any(r.startswith("airspace: the flown path enters circle 1 by") for r in check.doc["reasons"])


def test_a_fence_that_leaves_no_service_is_exit_3_naming_it(free_plan):
    """An operating area of 1.2 km around the airfield, the ship 3-5 km out: nothing that follows it fits."""
    sc, params, _, _ = free_plan
    square = [sc.frame.local_to_geodetic(x, y, 0.0)[:2]
              for x, y in ((-600, -600), (600, -600), (600, 600), (-600, 600))]
    boxed = sc.replace(**{"airspace.inclusion_geo": [[float(a), float(b)] for a, b in square]})
    with pytest.raises(InfeasibleError, match=r"\[airspace\] leaves no flyable start .* inclusion"):
        plan_scenario(boxed, params=params)


@pytest.mark.slow
def test_a_keep_out_polygon_across_the_path_is_cleared_along_the_legs_not_only_at_samples(free_plan):
    """A quadrilateral keep-out zone on the unconstrained path, 40 % of the way through the service: the flown
    representation's points are a few per slot — the zone must be cleared along the segments between them (the
    simulator's flight is judged, and shapely measures it)."""
    sc, params, free, wp = free_plan
    c = wp[int(0.4 * (len(wp) - 1))]
    r = 200.0
    quad = [(c[0] - r, c[1] - r), (c[0] + r, c[1] - 0.5 * r), (c[0] + 0.8 * r, c[1] + r),
            (c[0] - 0.6 * r, c[1] + 0.7 * r)]
    geo = [[float(v) for v in sc.frame.local_to_geodetic(x, y, 0.0)[:2]] for x, y in quad]
    fenced = sc.replace(**{"airspace.exclusions_geo": [geo]})
    out = plan_scenario(fenced, params=params)
    assert out.doc["airspace"]["bound"] and out.doc["airspace"]["cost_db"] > 0.0
    exp = make_export(read_result(out.doc), params=params)
    check = run_check(exp.mission, fenced, params, schedule=exp.schedule)
    assert check.doc["verdict"] == "PASS", check.doc["reasons"]
    zone = Polygon(fenced.zones()[0].vertices_m)
    assert min(zone.exterior.distance(Point(p)) for p in check.track.pos_local_m[::5, :2]) > 0.0
    assert not any(zone.contains(Point(p)) for p in check.track.pos_local_m[::5, :2])
