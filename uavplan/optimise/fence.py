"""The airspace as the planner sees it: zones to keep the flown representation's points inside or outside of.

The flown path stays within ``eps`` ([flight] position_margin_m) of the flown representation (the plan's straight
legs at every instant, arrivals up to tau off plan, the lead-in and lead-out included: window points joined by
segments); every segment must therefore clear every boundary by ``eps + [airspace] margin_m`` — on the inside of
the operating area, the outside of each keep-out area and of the stand-off circle around each protected vessel
(moving between the segment's instants).

For the SCA step (:class:`uavplan.optimise.legstep.LegJointStep`) each zone gives linear rows: a convex inclusion
polygon its edges' half planes at every point (exact: the segments between inside points stay inside); an inclusion
circle a second-order cone (exact); an exclusion — a polygon by its convex hull, a circle, a vessel's stand-off —
both ends of every segment behind the line that separates the segment from the zone at the reference
(:func:`segment_supporting_rows`: a convex restriction of "outside", exact at the reference, where it holds with
the segment's own clearance).  :meth:`Fence.violation_m` on :meth:`Fence.densified` segments is the exact test
every start and every accepted step passes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uavplan.errors import ScenarioError
from uavplan.model import airspace as air

__all__ = ["Fence", "fence_of", "segment_supporting_rows", "zone_scale_m"]


@dataclass(frozen=True)
class Fence:
    zones: tuple                           # static Zones (local frame), exclusion polygons by their convex hulls
    standoff_m: float = 0.0                # around every protected vessel (moving)
    clearance_m: float = 0.0               # eps + margin: what every representation point keeps from a boundary
    checked: tuple = field(default=())     # the zones as given (exact polygons), for reports

    def point_clearance_m(self, pts_m: np.ndarray, users_m: np.ndarray | None) -> tuple[np.ndarray, list[str]]:
        """(Z, N) clearance of every point from every zone (planning shapes), and the zones' names."""
        rows, names = [], []
        for z in self.zones:
            rows.append(air.clearance_m(z, pts_m))
            names.append(z.name)
        if self.standoff_m > 0 and users_m is not None:
            for j in range(users_m.shape[1]):
                rows.append(np.linalg.norm(pts_m[:, :2] - users_m[:, j, :2], axis=1) - self.standoff_m)
                names.append(f"stand-off of protected vessel {j + 1}")
        return (np.array(rows) if rows else np.zeros((0, len(pts_m)))), names

    def violation_m(self, pts_m: np.ndarray, users_m: np.ndarray | None) -> float:
        """How far [m] the worst point is inside its clearance (0: every point clears every zone)."""
        c, _ = self.point_clearance_m(pts_m, users_m)
        return float(max(0.0, np.max(self.clearance_m - c))) if c.size else 0.0

    def densified(self, pts_m: np.ndarray, users_m: np.ndarray | None, segments: np.ndarray, step_m: float = 5.0):
        """The points of every segment (index pairs into ``pts_m``) every ``step_m`` or closer, and the users at
        them (linear between the segment's ends): the flown representation between its points."""
        a, b = pts_m[segments[:, 0]], pts_m[segments[:, 1]]
        n = int(max(np.ceil(np.max(np.linalg.norm((b - a)[:, :2], axis=1)) / step_m), 1)) if len(a) else 1
        f = np.linspace(0.0, 1.0, n + 1)[None, :, None]
        pts = (a[:, None, :] + f * (b - a)[:, None, :]).reshape(-1, pts_m.shape[1])
        if users_m is None:
            return pts, None
        ua, ub = users_m[segments[:, 0]], users_m[segments[:, 1]]
        users = (ua[:, None] + f[..., None] * (ub - ua)[:, None]).reshape(-1, *users_m.shape[1:])
        return pts, users

    def least(self, pts_m: np.ndarray, users_m: np.ndarray | None) -> tuple[float, str]:
        """(the least clearance [m], the zone's name) of the points."""
        c, names = self.point_clearance_m(pts_m, users_m)
        if not c.size:
            return float("inf"), ""
        z = int(np.argmin(np.min(c, axis=1)))
        return float(np.min(c[z])), names[z]


def fence_of(scenario, eps_m: float, reach_m: float | None = None) -> Fence | None:
    """The scenario's ``[airspace]`` for the planner (None without one).  An inclusion polygon must be convex (the
    planner keeps the path inside by its edges); say so otherwise.  ``reach_m``: the path also kept within this
    horizontal distance of the launch site (a campaign's service flown for the fleet: a shorter flight there and
    back) — a planning zone only, not the vehicle's fence, not reported."""
    a = scenario.airspace
    if not a.fenced and reach_m is None:
        return None
    zones, given = [], (scenario.zones() if a.fenced else [])
    if reach_m is not None:
        zones.append(air.circle("reach from the launch site", scenario.launch_site_m[:2], float(reach_m), True))
    for z in given:
        if z.is_circle:
            zones.append(z)
        elif z.inclusion:
            if not air.is_convex(z.vertices_m):
                raise ScenarioError("[airspace] inclusion_geo: the operating area is not convex; the planner keeps "
                                    "the path inside a convex one — give its convex part and the rest as "
                                    "exclusions_geo")
            zones.append(z)
        else:
            zones.append(air.polygon(z.name, air.convex_hull(z.vertices_m), False))
    return Fence(zones=tuple(zones), standoff_m=float(a.standoff_m), clearance_m=float(eps_m + a.margin_m),
                 checked=tuple(given))


def zone_scale_m(fence: Fence) -> float:
    """The size of the largest keep-out zone (a diameter, the stand-off's included) [m]: how far a start is moved."""
    sizes = [2.0 * fence.standoff_m]
    for z in fence.zones:
        if not z.inclusion:
            sizes.append(2.0 * z.radius_m if z.is_circle else
                         float(np.max(np.linalg.norm(z.vertices_m[:, None] - z.vertices_m[None], axis=2))))
    return max(sizes) + 2.0 * fence.clearance_m


def _closest_on_segments(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(..., 2) the point of each segment [a, b] nearest ``p`` (broadcast)."""
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    return a + t[..., None] * ab


def segment_supporting_rows(zone, a_m: np.ndarray, b_m: np.ndarray):
    """For an exclusion ``zone`` and reference segments [a, b] (S, 2): unit normals (S, 2) and offsets (S,) of the
    lines ``n . p = offset`` that separate each segment from the (convex) zone — through the zone's point nearest
    the segment, facing it.  A segment whose two ends keep ``n . q >= offset + c`` keeps ``c`` from the zone along
    its whole length (a half plane is convex); at the reference both ends do, by the segment's own clearance."""
    a, b = np.asarray(a_m, dtype=float)[:, :2], np.asarray(b_m, dtype=float)[:, :2]
    if zone.is_circle:
        p = _closest_on_segments(a, b, zone.center_m[None])
        d = p - zone.center_m
        n = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
        return n, np.sum(n * zone.center_m, axis=1) + zone.radius_m
    v = zone.vertices_m
    ea, eb = v, np.roll(v, -1, axis=0)                             # (E, 2) the zone's edges
    # the closest pair of two segments that do not cross is an end of one against the other
    cands = []
    for p_on_seg, q_on_edge in (
            (a[:, None], _closest_on_segments(ea[None], eb[None], a[:, None])),
            (b[:, None], _closest_on_segments(ea[None], eb[None], b[:, None])),
            (_closest_on_segments(a[:, None], b[:, None], ea[None]), np.broadcast_to(ea[None], (len(a), len(v), 2))),
            (_closest_on_segments(a[:, None], b[:, None], eb[None]), np.broadcast_to(eb[None], (len(a), len(v), 2)))):
        p_on_seg = np.broadcast_to(p_on_seg, q_on_edge.shape)
        cands.append((np.linalg.norm(p_on_seg - q_on_edge, axis=2), p_on_seg, q_on_edge))
    dist = np.concatenate([c[0] for c in cands], axis=1)             # (S, 4E)
    ps = np.concatenate([c[1] for c in cands], axis=1)
    zs = np.concatenate([c[2] for c in cands], axis=1)
    k = np.argmin(dist, axis=1)
    idx = np.arange(len(a))
    p, z = ps[idx, k], zs[idx, k]
    d = p - z
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    centroid = np.mean(v, axis=0)
    away = (p - centroid) / np.maximum(np.linalg.norm(p - centroid, axis=1, keepdims=True), 1e-9)
    n = np.where(norm > 1e-6, d / np.maximum(norm, 1e-9), away)
    return n, np.sum(n * z, axis=1)
