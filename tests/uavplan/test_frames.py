"""Local <-> geodetic against an independent geodesic implementation (geographiclib)."""

import math

import numpy as np
import pytest
from geographiclib.geodesic import Geodesic

from uavplan.frames import EARTH_RADIUS_M, LocalFrame, flat_earth_report

TOL_POS_M = 0.01
ORIGINS = [(35.2505, -75.5288, 0.0), (-35.3632, 149.1652, 584.0), (64.1, -21.9, 12.0), (0.0, 179.9, 0.0)]


@pytest.mark.parametrize("origin", ORIGINS)
def test_local_to_geodetic_matches_geodesic_direct(origin):
    frame = LocalFrame(*origin)
    rng = np.random.default_rng(1)
    r = rng.uniform(0, 100e3, 300)
    r[:3] = [0.0, 100e3, 70e3]
    az = rng.uniform(0, 360, 300)
    x, y = r * np.sin(np.radians(az)), r * np.cos(np.radians(az))
    lat, lon, alt = frame.local_to_geodetic(x, y, np.full(300, 2600.0))
    for k in range(300):
        g = Geodesic.WGS84.Direct(origin[0], origin[1], az[k], r[k])
        miss = Geodesic.WGS84.Inverse(g["lat2"], g["lon2"], float(lat[k]), float(lon[k]))["s12"]
        assert miss < TOL_POS_M
    np.testing.assert_allclose(alt, origin[2] + 2600.0)


@pytest.mark.parametrize("origin", ORIGINS)
def test_geodetic_to_local_matches_geodesic_inverse(origin):
    frame = LocalFrame(*origin)
    rng = np.random.default_rng(2)
    for _ in range(100):
        az, dist = rng.uniform(0, 360), rng.uniform(1, 100e3)
        g = Geodesic.WGS84.Direct(origin[0], origin[1], az, dist)
        x, y, z = frame.geodetic_to_local(g["lat2"], g["lon2"], origin[2] + 10.0)
        assert math.hypot(float(x) - dist * math.sin(math.radians(az)),
                          float(y) - dist * math.cos(math.radians(az))) < TOL_POS_M
        assert float(z) == pytest.approx(10.0)


def test_round_trip():
    frame = LocalFrame(35.2505, -75.5288, 3.0)
    pos = np.array([[50e3, -8e3, 2600.0], [0.0, 0.0, 100.0], [-99e3, 99e3, 5000.0]])
    geo = frame.pos_local_to_geodetic(pos)
    back = np.column_stack(frame.geodetic_to_local(geo[:, 0], geo[:, 1], geo[:, 2]))
    np.testing.assert_allclose(back, pos, atol=1e-6)


def test_flat_earth_report_against_spherical_closed_form():
    frame = LocalFrame(0.0, 0.0, 0.0)
    d, h1, h2 = 60e3, 100.0, 2600.0
    a = np.array([[0.0, 0.0, h1]])
    b = np.array([[d, 0.0, h2]])
    rep = flat_earth_report(frame, a, b)
    # Chord between points at heights h1, h2 over a central angle theta on a sphere (law of cosines);
    # the aeqd x on the equator is the ellipsoidal geodesic, so use the sphere's arc for theta.
    lat, lon, _ = frame.local_to_geodetic(d, 0.0, 0.0)
    theta = math.radians(float(lon))  # on the equator the central angle is the longitude difference
    r1, r2 = EARTH_RADIUS_M + h1, EARTH_RADIUS_M + h2
    curved = math.sqrt(r1 * r1 + r2 * r2 - 2 * r1 * r2 * math.cos(theta))
    flat = math.hypot(d, h2 - h1)
    assert rep["max_distance_error_m"] == pytest.approx(abs(curved - flat), rel=1e-6)
    assert rep["max_bulge_m"] == pytest.approx(d * d / (8 * EARTH_RADIUS_M))
    assert rep["min_line_of_sight_clearance_m"] == pytest.approx(h1, abs=1e-3)
