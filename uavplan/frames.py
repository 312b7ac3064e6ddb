"""Local frame <-> geodetic (WGS84) with pyproj: one conversion pair, everything else derived.

The local frame is PROJ's azimuthal-equidistant projection ``+proj=aeqd`` centred at the
scenario origin on the WGS84 ellipsoid (PROJ evaluates the ellipsoidal aeqd with Karney's
geodesics, so a point at local (x, y) lies at geodesic distance hypot(x, y) from the origin
with azimuth atan2(x, y)).  Heights are not projected: ``alt_amsl_m = origin_alt_amsl_m + z_m``
— z is height above the origin's datum, i.e. above mean sea level for a sea-level origin,
following the curved sea surface.  This is the paper's flat-earth model; see
:func:`flat_earth_report` for what it costs.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import numpy.typing as npt
from pyproj import Geod, Transformer

__all__ = ["LocalFrame", "WGS84", "EARTH_RADIUS_M", "flat_earth_report"]

WGS84 = Geod(ellps="WGS84")
EARTH_RADIUS_M = 6_371_008.8
"""Mean Earth radius (IUGG) used for the curvature estimates."""


@lru_cache(maxsize=64)
def _transformer(source: str, target: str) -> Transformer:
    """One transformer per pair of CRSs for the process (making one reads PROJ's database: ~30 ms; every
    ``Scenario.frame`` is a new LocalFrame of the same origin).  pyproj's Transformer is thread-safe (>= 3.1)."""
    return Transformer.from_crs(source, target, always_xy=True)


@dataclass(frozen=True)
class LocalFrame:
    """The scenario's local frame.

    Parameters
    ----------
    lat_deg, lon_deg : float — origin, WGS84 [deg]
    alt_amsl_m : float — altitude of the origin above mean sea level [m]
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0

    @cached_property
    def _proj(self) -> str:
        return (f"+proj=aeqd +lat_0={self.lat_deg!r} +lon_0={self.lon_deg!r} +x_0=0 +y_0=0 "
                "+ellps=WGS84 +units=m +no_defs")

    @property
    def _to_geodetic(self) -> Transformer:
        return _transformer(self._proj, "EPSG:4326")

    @property
    def _to_local(self) -> Transformer:
        return _transformer("EPSG:4326", self._proj)

    def local_to_geodetic(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike,
                          z_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local (east, north, up) [m] -> (lat_deg, lon_deg, alt_amsl_m); arrays broadcast."""
        lon, lat = self._to_geodetic.transform(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return np.asarray(lat), np.asarray(lon), self.alt_amsl_m + np.asarray(z_m, dtype=float)

    def geodetic_to_local(self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike,
                          alt_amsl_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lat_deg, lon_deg, alt_amsl_m) -> local (x_m, y_m, z_m); arrays broadcast."""
        x, y = self._to_local.transform(np.asarray(lon_deg, dtype=float), np.asarray(lat_deg, dtype=float))
        return np.asarray(x), np.asarray(y), np.asarray(alt_amsl_m, dtype=float) - self.alt_amsl_m

    def pos_local_to_geodetic(self, pos_local_m: np.ndarray) -> np.ndarray:
        """(N, 3) local positions [m] -> (N, 3) [lat_deg, lon_deg, alt_amsl_m]."""
        p = np.asarray(pos_local_m, dtype=float).reshape(-1, 3)
        return np.column_stack(self.local_to_geodetic(p[:, 0], p[:, 1], p[:, 2]))


def _ecef_m(lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, h_m: npt.ArrayLike) -> np.ndarray:
    """Geodetic -> ECEF on a sphere of the mean radius (for curvature estimates only)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    r = EARTH_RADIUS_M + np.asarray(h_m, dtype=float)
    return np.stack([r * np.cos(lat) * np.cos(lon), r * np.cos(lat) * np.sin(lon), r * np.sin(lat)], axis=-1)


def flat_earth_report(frame: LocalFrame, a_local_m: np.ndarray, b_local_m: np.ndarray) -> dict[str, float]:
    """What the flat-earth model misses on the links between point sets a and b (N, 3) [m].

    Returns the largest difference between the curved-earth slant distance (spherical
    earth, heights above the sphere) and the flat distance [m], the matching path-loss
    error for exponent 1.5 expressed as a distance ratio, the largest Earth bulge under a
    link [m], and the smallest clearance of the straight line above the sphere [m]
    (negative = no geometric line of sight).
    """
    a = frame.pos_local_to_geodetic(a_local_m)
    b = frame.pos_local_to_geodetic(b_local_m)
    ea = _ecef_m(a[:, 0], a[:, 1], a[:, 2])
    eb = _ecef_m(b[:, 0], b[:, 1], b[:, 2])
    curved = np.linalg.norm(ea - eb, axis=1)
    flat = np.linalg.norm(np.asarray(a_local_m, dtype=float) - np.asarray(b_local_m, dtype=float), axis=1)
    # Clearance of the chord above the sphere: minimum over the segment of |p| - R.
    s = np.linspace(0.0, 1.0, 201)[None, :, None]
    pts = ea[:, None, :] + s * (eb - ea)[:, None, :]
    clearance = np.min(np.linalg.norm(pts, axis=2) - EARTH_RADIUS_M, axis=1)
    ground = np.hypot(*(np.asarray(a_local_m, dtype=float) - np.asarray(b_local_m, dtype=float))[:, :2].T)
    bulge = ground ** 2 / (8.0 * EARTH_RADIUS_M)
    return {
        "max_distance_error_m": float(np.max(np.abs(curved - flat))),
        "max_distance_error_rel": float(np.max(np.abs(curved / flat - 1.0))),
        "max_bulge_m": float(np.max(bulge)),
        "min_line_of_sight_clearance_m": float(np.min(clearance)),
    }
