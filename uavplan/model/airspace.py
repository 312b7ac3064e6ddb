"""Where the UAV may fly: the scenario's ``[airspace]`` as zones in the local frame (pure geometry, numpy).

A zone is a polygon or a circle, an inclusion (the operating area: stay inside) or an exclusion (a restricted area,
the stand-off around a protected vessel: stay outside).  :func:`clearance_m` is the signed distance of points to
a zone's boundary, positive on the allowed side — inside an inclusion, outside an exclusion — and :func:`worst`
the least over every zone.  Geodetic vertices (``[lat, lon]``, as users and ground stations have them) are put in the
scenario's local frame (azimuthal equidistant about ``[origin]``) once; edges are straight there, as ArduPilot's
fence (AC_PolyFence_loader: polygon edges in a local NE frame about the EKF origin) and QGroundControl draw them.

The planner (:mod:`uavplan.optimise.legstep`) keeps the flown path inside a convex inclusion by its edges' half
planes (exact) and outside an exclusion by one half plane per point, chosen at the SCA reference (the exclusion's
supporting line nearest the point: a convex restriction of "outside", exact at the reference); an exclusion
polygon that is not convex is planned around by its convex hull (conservative), and checked exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

__all__ = ["Zone", "zones_of", "segment_points", "clearance_m", "worst", "self_intersection", "is_convex",
           "convex_hull", "half_planes", "detour"]


@dataclass(frozen=True)
class Zone:
    """One fence zone in the local frame (east, north [m])."""

    name: str                       # "inclusion", "exclusion 2", "circle 1", "stand-off of protected vessel 1"
    inclusion: bool
    vertices_m: np.ndarray | None = None   # (N, 2), counter-clockwise, for a polygon
    center_m: np.ndarray | None = None     # (2,) for a circle
    radius_m: float = 0.0

    @property
    def is_circle(self) -> bool:
        return self.vertices_m is None


def _ccw(vertices: np.ndarray) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
    return v if area2 > 0 else v[::-1].copy()


def polygon(name: str, vertices_m, inclusion: bool) -> Zone:
    return Zone(name=name, inclusion=inclusion, vertices_m=_ccw(vertices_m))


def circle(name: str, center_m, radius_m: float, inclusion: bool) -> Zone:
    return Zone(name=name, inclusion=inclusion, center_m=np.asarray(center_m, dtype=float)[:2],
                radius_m=float(radius_m))


def zones_of(frame, polygons, circles) -> list[Zone]:
    """Zones in ``frame`` (a :class:`uavplan.frames.LocalFrame`) of geodetic shapes: ``polygons`` as (name,
    [(lat, lon), ...], inclusion), ``circles`` as (name, lat, lon, radius_m, inclusion)."""
    def local(pts) -> np.ndarray:
        lat = np.array([float(p[0]) for p in pts])
        lon = np.array([float(p[1]) for p in pts])
        x, y, _ = frame.geodetic_to_local(lat, lon, np.zeros(len(pts)))
        return np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])

    return ([polygon(name, local(pts), inclusion) for name, pts, inclusion in polygons]
            + [circle(name, local([(lat, lon)])[0], radius, inclusion)
               for name, lat, lon, radius, inclusion in circles])


def _segments_cross(p1, p2, q1, q2) -> bool:
    """Proper or touching intersection of segments p1p2 and q1q2."""
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2, d3, d4 = orient(q1, q2, p1), orient(q1, q2, p2), orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 != 0 and d3 * d4 != 0:
        return True

    def on(a, b, c):
        return min(a[0], b[0]) - 1e-9 <= c[0] <= max(a[0], b[0]) + 1e-9 and \
            min(a[1], b[1]) - 1e-9 <= c[1] <= max(a[1], b[1]) + 1e-9

    return (d1 == 0 and on(q1, q2, p1)) or (d2 == 0 and on(q1, q2, p2)) or \
        (d3 == 0 and on(p1, p2, q1)) or (d4 == 0 and on(p1, p2, q2))


def self_intersection(vertices) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges (i, j) that cross (edge i from vertex i to i+1), or None."""
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue                                   # adjacent through the closing edge
            if _segments_cross(v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]):
                return i, j
    return None


def is_convex(vertices) -> bool:
    v = _ccw(vertices)
    d = np.roll(v, -1, axis=0) - v
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross >= -1e-9 * np.max(np.abs(v)) ** 2))


def convex_hull(vertices) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain)."""
    pts = sorted(map(tuple, np.asarray(vertices, dtype=float)))
    if len(pts) <= 2:
        return np.array(pts)

    def half(points: Iterable[tuple[float, ...]]) -> list[tuple[float, ...]]:
        out: list[tuple[float, ...]] = []
        for p in points:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def half_planes(vertices_ccw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of a convex counter-clockwise polygon: inside <=> A p <= b, A's rows unit outward normals."""
    v = np.asarray(vertices_ccw, dtype=float)
    d = np.roll(v, -1, axis=0) - v
    normal = np.column_stack([d[:, 1], -d[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal, np.sum(normal * v, axis=1)


def _inside(vertices: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd rule."""
    x, y = pts[:, 0][:, None], pts[:, 1][:, None]
    a, b = vertices, np.roll(vertices, -1, axis=0)
    crosses = ((a[:, 1] > y) != (b[:, 1] > y)) & (
        x < (b[:, 0] - a[:, 0]) * (y - a[:, 1]) / np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0) + a[:, 0])
    return np.count_nonzero(crosses, axis=1) % 2 == 1


def _boundary_distance(vertices: np.ndarray, pts: np.ndarray) -> np.ndarray:
    a, b = vertices, np.roll(vertices, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", pts[:, None, :] - a[None], ab) / np.maximum(np.sum(ab * ab, axis=1), 1e-12),
                0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - closest, axis=2), axis=1)


def clearance_m(zone: Zone, pts_m, centers_m=None) -> np.ndarray:
    """Signed distance [m] of points (N, 2+) to the zone's boundary, positive on the allowed side.  ``centers_m``
    (N, 2): a moving circle's centre at each point's instant (a stand-off around a vessel)."""
    p = np.atleast_2d(np.asarray(pts_m, dtype=float))[:, :2]
    vertices = zone.vertices_m
    if vertices is None:                                           # a circle
        c = zone.center_m if centers_m is None else np.asarray(centers_m, dtype=float)[:, :2]
        d = np.linalg.norm(p - c, axis=1) - zone.radius_m          # positive outside
    else:
        d = _boundary_distance(vertices, p)
        d = np.where(_inside(vertices, p), -d, d)                  # positive outside
    return -d if zone.inclusion else d


def worst(zones, pts_m, moving_centers: dict | None = None) -> tuple[float, str]:
    """(the least clearance over every zone [m], the zone's name); (inf, "") without zones."""
    best, name = math.inf, ""
    for z in zones:
        c = clearance_m(z, pts_m, (moving_centers or {}).get(z.name))
        if c.size and float(np.min(c)) < best:
            best, name = float(np.min(c)), z.name
    return best, name


def segment_points(a, b, step_m: float = 5.0) -> np.ndarray:
    """Points along the segment [a, b], both ends included, at most ``step_m`` apart."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = max(int(np.ceil(np.linalg.norm(b - a) / step_m)), 1)
    return a + (b - a) * np.linspace(0.0, 1.0, n + 1)[:, None]


def _path_clear(a: np.ndarray, b: np.ndarray, zones, keep_m: float, step_m: float = 5.0) -> bool:
    pts = segment_points(a, b, step_m)
    return all(float(np.min(clearance_m(z, pts))) >= keep_m - 1e-6 for z in zones)


def _corners(zone: Zone, keep_m: float) -> list[np.ndarray]:
    """Points around a keep-out zone, clear of it by a little more than ``keep_m``: where a path bends round."""
    r = 1.1 * keep_m + 1.0
    if zone.is_circle:
        k = 16
        rad = (zone.radius_m + r) / math.cos(math.pi / k)
        return [zone.center_m + rad * np.array([math.cos(a), math.sin(a)]) for a in np.arange(k) * 2 * math.pi / k]
    v = zone.vertices_m
    assert v is not None                # (a polygon)
    out = []
    for p, a, b in zip(v, np.roll(v, 1, axis=0) - v, np.roll(v, -1, axis=0) - v):
        ua, ub = a / max(np.linalg.norm(a), 1e-9), b / max(np.linalg.norm(b), 1e-9)
        away = -(ua + ub)
        away = away / max(np.linalg.norm(away), 1e-9)
        normals = [np.array([ua[1], -ua[0]]), np.array([-ub[1], ub[0]])]
        out += [p + r * away * 1.5] + [p + r * (nn if np.dot(nn, away) > 0 else -nn) for nn in normals]
    return out


def detour(a_m, b_m, zones, keep_m: float) -> list[np.ndarray] | None:
    """The shortest path from ``a_m`` to ``b_m`` (east, north) that keeps ``keep_m`` from every zone — through points
    just clear of the keep-out zones' corners (a visibility graph, Dijkstra) — as the points to fly through between
    them: [] when the straight line is clear, None when no path is found."""
    a, b = np.asarray(a_m, dtype=float)[:2], np.asarray(b_m, dtype=float)[:2]
    zones = list(zones)
    if _path_clear(a, b, zones, keep_m):
        return []
    nodes = [a, b] + [c for z in zones if not z.inclusion for c in _corners(z, keep_m)
                      if all(float(clearance_m(zz, c[None])[0]) >= keep_m for zz in zones)]
    n = len(nodes)
    dist = np.full(n, np.inf)
    prev = [-1] * n
    dist[0] = 0.0
    done = np.zeros(n, dtype=bool)
    for _ in range(n):
        u = int(np.argmin(np.where(done, np.inf, dist)))
        if not np.isfinite(dist[u]) or u == 1:
            break
        done[u] = True
        for w in range(n):
            if done[w] or w == u:
                continue
            d = dist[u] + float(np.linalg.norm(nodes[w] - nodes[u]))
            if d < dist[w] and _path_clear(nodes[u], nodes[w], zones, keep_m):
                dist[w], prev[w] = d, u
    if not np.isfinite(dist[1]):
        return None
    path, k = [], prev[1]
    while k > 0:
        path.append(nodes[k])
        k = prev[k]
    return path[::-1]
