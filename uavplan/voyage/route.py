"""A ship's voyage plan flown forward in time: the route's path (legs and turns) and its schedule -> positions.

The path (:class:`RoutePath`) is what an ECDIS draws for an RTZ route (:mod:`uavplan.voyage.rtz`):

* each leg as its ``geometryType`` says — a *loxodrome* (rhumb line: constant course, a straight line on a
  Mercator chart; solved on the WGS84 ellipsoid through the meridian arc and the isometric latitude) or an
  *orthodrome* (the WGS84 geodesic, pyproj ``Geod``);
* at an interior waypoint with a turn radius R, the arc of radius R tangent to both legs: the ship leaves the
  leg in at the wheel-over point R·tan(Δ/2) before the waypoint (Δ: the change of course) and joins the next
  leg as far beyond it; the waypoint is "passed" at the arc's middle.  A radius too large for its legs (the
  tangent points of two turns would cross) is reduced to the largest that fits, and said.

The timing (:class:`RouteTrack`) takes a schedule's times at the waypoints — ETA, ETD (a stay: the ship waits
at the waypoint), or the speed of the leg ending there — and moves at constant speed along the path between
two known times; before the first known time and after the last it moves at the nearest leg's speed (the
schedule's, else the user's ``speed_m_s``, else the leg's ``speedMax``).  Where a live position is known
(AIS), :meth:`RouteTrack.lateness_s` measures how far behind (or ahead of) its schedule the ship is, and the
forecast is the route at its schedule shifted by that lateness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pyproj import Geod

from uavplan.errors import ScenarioError
from uavplan.voyage.ais import MAX_SPEED_M_S, parse_utc
from uavplan.voyage.rtz import Route, Schedule

__all__ = ["RoutePath", "RouteTrack", "rhumb_direct", "rhumb_inverse", "route_track"]

_A_M = 6378137.0                      # WGS84
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_E = math.sqrt(_E2)
_N = _F / (2.0 - _F)                  # third flattening
_GEOD = Geod(ellps="WGS84")


def _meridian_m(phi):
    """Meridian arc from the equator to latitude ``phi`` [rad] -> [m] (Helmert's series in n, to n^4)."""
    n = _N
    return _A_M / (1 + n) * ((1 + n * n / 4 + n ** 4 / 64) * phi - 1.5 * n * (1 - n * n / 8) * np.sin(2 * phi)
                             + 15 / 16 * n * n * (1 - n * n / 4) * np.sin(4 * phi) - 35 / 48 * n ** 3 * np.sin(6 * phi)
                             + 315 / 512 * n ** 4 * np.sin(8 * phi))


def _meridian_radius_m(phi):
    return _A_M * (1 - _E2) / (1 - _E2 * np.sin(phi) ** 2) ** 1.5


def _latitude_of(m):
    """Inverse of :func:`_meridian_m` by Newton's method (to well under a millimetre)."""
    phi = np.asarray(m, dtype=float) / (_A_M * (1 - _E2 / 4))
    for _ in range(6):
        phi = phi - (_meridian_m(phi) - m) / _meridian_radius_m(phi)
    return np.clip(phi, -math.pi / 2, math.pi / 2)


def _isometric(phi):
    s = np.sin(phi)
    return np.arctanh(s) - _E * np.arctanh(_E * s)


def _psi_per_m(phi1, phi2, m1, m2):
    """d(isometric latitude) / d(meridian arc) between two latitudes: the chord, or its limit 1/(N cos phi)."""
    dm = m2 - m1
    mid = 0.5 * (phi1 + phi2)
    limit = np.sqrt(1 - _E2 * np.sin(mid) ** 2) / (_A_M * np.cos(mid))
    with np.errstate(divide="ignore", invalid="ignore"):
        chord = (_isometric(phi2) - _isometric(phi1)) / dm
    return np.where(np.abs(dm) > 1e-3, chord, limit)


def rhumb_direct(lat_deg: float, lon_deg: float, course_deg: float, dist_m):
    """Points ``dist_m`` along the rhumb line from (lat, lon) at constant course -> (lat_deg, lon_deg) arrays."""
    s = np.asarray(dist_m, dtype=float)
    a = math.radians(course_deg)
    phi1 = math.radians(lat_deg)
    m1 = float(_meridian_m(phi1))
    m2 = m1 + s * math.cos(a)
    phi2 = _latitude_of(m2)
    dlam = s * math.sin(a) * _psi_per_m(phi1, phi2, m1, m2)
    lon = (lon_deg + np.degrees(dlam) + 180.0) % 360.0 - 180.0
    return np.degrees(phi2), lon


def rhumb_inverse(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> tuple[float, float]:
    """(course [deg, from north, clockwise], length [m]) of the rhumb line between two points (the short way
    round in longitude: across the date line where that is shorter)."""
    phi1, phi2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dlam = math.radians((lon2_deg - lon1_deg + 180.0) % 360.0 - 180.0)
    m1, m2 = float(_meridian_m(phi1)), float(_meridian_m(phi2))
    rate = float(_psi_per_m(phi1, phi2, m1, m2))
    east_m = dlam / rate                     # the along-course distance's east component
    course = math.atan2(east_m, m2 - m1)
    return math.degrees(course) % 360.0, math.hypot(east_m, m2 - m1)


@dataclass
class _Piece:
    """One piece of the path: a rhumb or geodesic stretch of a leg, or a turn's arc; ``at(ds)`` -> lat, lon, course."""

    s0_m: float
    length_m: float
    kind: str                         # "rhumb", "geodesic", "arc"
    lat_deg: float                    # start (rhumb, geodesic) or centre (arc)
    lon_deg: float
    course_deg: float                 # start course (rhumb: constant); arc: azimuth from the centre to its start
    radius_m: float = 0.0
    turn_sign: float = 0.0            # arc: +1 starboard (clockwise), -1 port
    radius_change_m: float = 0.0      # arc: its end's distance from the centre less its start's (the legs' rhumb
                                      # or geodesic curvature over the tangent length: centimetres, so the arc
                                      # meets the next leg exactly)

    def at(self, ds):
        ds = np.asarray(ds, dtype=float)
        if self.kind == "rhumb":
            lat, lon = rhumb_direct(self.lat_deg, self.lon_deg, self.course_deg, ds)
            return lat, lon, np.full(ds.shape, self.course_deg)
        if self.kind == "geodesic":
            lon, lat, back = _GEOD.fwd(np.full(ds.shape, self.lon_deg), np.full(ds.shape, self.lat_deg),
                                       np.full(ds.shape, self.course_deg), ds)
            return np.asarray(lat), np.asarray(lon), (np.asarray(back) + 180.0) % 360.0
        az = self.course_deg + self.turn_sign * np.degrees(ds / self.radius_m)
        radius = self.radius_m + self.radius_change_m * ds / max(self.length_m, 1e-9)
        lon, lat, _ = _GEOD.fwd(np.full(ds.shape, self.lon_deg), np.full(ds.shape, self.lat_deg), az, radius)
        return np.asarray(lat), np.asarray(lon), (az + self.turn_sign * 90.0) % 360.0


def _leg_point(kind: str, lat, lon, course, dist):
    if kind == "rhumb":
        la, lo = rhumb_direct(lat, lon, course, dist)
        return float(la), float(lo), course
    lo, la, back = _GEOD.fwd(lon, lat, course, dist)
    return float(la), float(lo), (float(back) + 180.0) % 360.0


@dataclass
class _Leg:
    kind: str
    lat1: float
    lon1: float
    lat2: float
    lon2: float
    course_out_deg: float = 0.0       # at its start
    course_in_deg: float = 0.0        # at its end
    length_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind == "rhumb":
            self.course_out_deg, self.length_m = rhumb_inverse(self.lat1, self.lon1, self.lat2, self.lon2)
            self.course_in_deg = self.course_out_deg
        else:
            az, back, self.length_m = _GEOD.inv(self.lon1, self.lat1, self.lon2, self.lat2)
            self.course_out_deg, self.course_in_deg = az % 360.0, (back + 180.0) % 360.0


@dataclass
class RoutePath:
    """The route's path: pieces end to end, and the station [m along the path] where each waypoint is passed."""

    pieces: list[_Piece]
    passing_m: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def length_m(self) -> float:
        return self.pieces[-1].s0_m + self.pieces[-1].length_m

    @classmethod
    def of(cls, route: Route) -> RoutePath:
        wps = route.waypoints
        legs = [_Leg("rhumb" if b.geometry == "Loxodrome" else "geodesic", a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg)
                for a, b in zip(wps[:-1], wps[1:])]
        turns, notes = _turns(route, legs)
        pieces: list[_Piece] = []
        passing = [0.0]
        s = 0.0
        for k, leg in enumerate(legs):
            d_start = turns[k][1] if k > 0 else 0.0          # the tangent length of the turn at its start
            d_end = turns[k + 1][1] if k + 1 < len(legs) else 0.0
            lat, lon, course = _leg_point(leg.kind, leg.lat1, leg.lon1, leg.course_out_deg, d_start)
            straight = max(leg.length_m - d_start - d_end, 0.0)
            pieces.append(_Piece(s, straight, leg.kind, lat, lon, course))
            s += straight
            if k + 1 < len(legs):
                radius, tangent, delta = turns[k + 1]
                if tangent > 0:
                    elat, elon, ecourse = pieces[-1].at(np.array([straight]))
                    sign = 1.0 if delta > 0 else -1.0
                    clon, clat, az_start = _GEOD.fwd(float(elon[0]), float(elat[0]), float(ecourse[0]) + 90.0 * sign,
                                                     radius)         # the centre, and its azimuth back to the entry
                    nxt = legs[k + 1]                   # the arc ends where the next leg's straight starts
                    xlat, xlon, _ = _leg_point(nxt.kind, nxt.lat1, nxt.lon1, nxt.course_out_deg, tangent)
                    az_exit, _, r_exit = _GEOD.inv(float(clon), float(clat), xlon, xlat)
                    span = ((az_exit - az_start) * sign) % 360.0
                    arc = radius * math.radians(span)
                    pieces.append(_Piece(s, arc, "arc", float(clat), float(clon), az_start, radius, sign,
                                         float(r_exit) - radius))
                    passing.append(s + arc / 2)
                    s += arc
                else:
                    passing.append(s)
        passing.append(s)
        return cls(pieces=pieces, passing_m=np.array(passing), notes=notes)

    def at(self, s_m):
        """(lat_deg, lon_deg, course_deg) arrays at stations ``s_m`` (clipped to the path)."""
        s = np.clip(np.atleast_1d(np.asarray(s_m, dtype=float)), 0.0, self.length_m)
        starts = np.array([p.s0_m for p in self.pieces])
        idx = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(self.pieces) - 1)
        lat, lon, course = np.empty(s.size), np.empty(s.size), np.empty(s.size)
        for k in np.unique(idx):
            sel = idx == k
            p = self.pieces[k]
            lat[sel], lon[sel], course[sel] = p.at(np.minimum(s[sel] - p.s0_m, p.length_m))
        return lat, lon, course


def _turns(route: Route, legs: list[_Leg]) -> tuple[list[tuple[float, float, float]], list[str]]:
    """Per waypoint: (radius [m], tangent length [m], change of course [deg, + starboard]); radii too large for
    their legs reduced."""
    wps = route.waypoints
    out = [(0.0, 0.0, 0.0)] * len(wps)
    for k in range(1, len(wps) - 1):
        delta = (legs[k].course_out_deg - legs[k - 1].course_in_deg + 180.0) % 360.0 - 180.0
        radius = wps[k].turn_radius_m
        if radius <= 0 or abs(delta) < 0.01:
            continue
        out[k] = (radius, radius * math.tan(math.radians(min(abs(delta), 179.0)) / 2), delta)
    notes = []
    for k in range(1, len(wps) - 1):
        radius, tangent, delta = out[k]
        room = min(legs[k - 1].length_m * (0.5 if k > 1 else 1.0),
                   legs[k].length_m * (0.5 if k + 1 < len(legs) else 1.0))
        if tangent > room:
            scale = room / tangent
            out[k] = (radius * scale, room, delta)
            notes.append(f"waypoint {wps[k].id}: turn radius {radius:.0f} m reduced to {radius * scale:.0f} m "
                         "(the larger one does not fit between the legs)")
    return out, notes


@dataclass
class RouteTrack:
    """The route's path at its schedule: station (m along the path) against time, shifted by ``lateness_s``."""

    path: RoutePath
    t_anchor_s: np.ndarray             # non-decreasing UNIX times
    s_anchor_m: np.ndarray             # non-decreasing stations
    lateness_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    def station_m(self, t_unix_s):
        return np.interp(np.asarray(t_unix_s, dtype=float) - self.lateness_s, self.t_anchor_s, self.s_anchor_m)

    def at(self, t_unix_s):
        """(lat_deg, lon_deg, course_deg, speed_m_s) at the given times."""
        t = np.atleast_1d(np.asarray(t_unix_s, dtype=float))
        lat, lon, course = self.path.at(self.station_m(t))
        speed = (self.station_m(t + 0.5) - self.station_m(t - 0.5))
        return lat, lon, course, speed

    def rows(self, t0_unix_s: float, t1_unix_s: float, step_s: float = 5.0):
        """Track rows ``(t, lat, lon, sog, cog)`` from ``t0`` to ``t1`` every ``step_s`` (and at both ends)."""
        t = np.arange(t0_unix_s, t1_unix_s, step_s)
        t = np.append(t, t1_unix_s) if t.size == 0 or t[-1] < t1_unix_s - 1e-6 else t
        lat, lon, course, speed = self.at(t)
        return tuple((float(a), float(b), float(c), float(d), float(e))
                     for a, b, c, d, e in zip(t, lat, lon, speed, course))

    def schedule_time_s(self, s_m: float, near_unix_s: float) -> float:
        """The scheduled time at which the route is at station ``s_m`` (of several, where the ship stays, the one
        nearest ``near_unix_s``)."""
        best = None
        for (ta, sa), (tb, sb) in zip(zip(self.t_anchor_s, self.s_anchor_m),
                                      zip(self.t_anchor_s[1:], self.s_anchor_m[1:])):
            if not sa - 1e-6 <= s_m <= sb + 1e-6:
                continue
            t = ta + (tb - ta) * (s_m - sa) / (sb - sa) if sb > sa else min(max(near_unix_s, ta), tb)
            best = t if best is None or abs(t - near_unix_s) < abs(best - near_unix_s) else best
        if best is None:
            best = float(self.t_anchor_s[0] if s_m <= self.s_anchor_m[0] else self.t_anchor_s[-1])
        return float(best)

    def locate(self, lat_deg: float, lon_deg: float, near_unix_s: float, *, search_m: float = 60_000.0):
        """(station [m], cross-track distance [m]) of a position: the nearest point of the path within
        ``search_m`` of where the schedule has the ship at ``near_unix_s``."""
        s_c = float(np.interp(near_unix_s, self.t_anchor_s, self.s_anchor_m))
        lo, hi = max(s_c - search_m, 0.0), min(s_c + search_m, self.path.length_m)
        step = 50.0
        for _ in range(3):
            s = np.linspace(lo, hi, max(int((hi - lo) / step) + 2, 3))
            lat, lon, _ = self.path.at(s)
            _, _, d = _GEOD.inv(np.full(s.size, lon_deg), np.full(s.size, lat_deg), lon, lat)
            k = int(np.argmin(d))
            lo, hi = s[max(k - 1, 0)], s[min(k + 1, s.size - 1)]
            step = max((hi - lo) / 50.0, 0.01)
        return float(s[k]), float(d[k])


def _known_times(route: Route, path: RoutePath, schedule: Schedule | None, speed_m_s: float | None,
                 departure_unix_s: float | None) -> tuple[list[tuple[float, float]], list[float | None]]:
    """The schedule's (time, station) anchors, and per waypoint the speed of the leg ending there."""
    wps = route.waypoints
    by_id = {e.waypoint_id: e for e in (schedule.elements if schedule else ())}
    speeds: list[float | None] = []
    anchors: list[tuple[float, float]] = []
    for k, w in enumerate(wps):
        e = by_id.get(w.id)
        v = (e.speed_m_s if e and e.speed_m_s else None) or speed_m_s or w.speed_max_m_s
        speeds.append(v if k > 0 else None)
        s = float(path.passing_m[k])
        if k == 0 and departure_unix_s is not None and schedule is None:
            anchors.append((departure_unix_s, s))
        if e is None:
            continue
        if e.eta_unix_s is not None:
            anchors.append((e.eta_unix_s, s))
            if e.stay_s and e.etd_unix_s is None:
                anchors.append((e.eta_unix_s + e.stay_s, s))
        if e.etd_unix_s is not None:
            anchors.append((e.etd_unix_s, s))
    return anchors, speeds


def _forward(anchors, speeds, path: RoutePath, what: str) -> list[tuple[float, float]]:
    """Anchors completed by the legs' speeds: from the first known time forwards, and back to the start."""
    passing = path.passing_m
    known = sorted(anchors, key=lambda a: (a[1], a[0]))
    if not known:
        raise ScenarioError(f"{what}: no time to place the route at: give a schedule in the route, [ship] "
                            "route_departure_utc, or the ship's AIS ([ship] ais) to time it by")
    out = list(known)
    (t, s_cur), last = known[0], known[-1]
    for k in range(len(passing) - 2, -1, -1):            # back from the first known point to the start
        if passing[k] >= s_cur - 1e-6:
            continue
        v = speeds[k + 1]
        if not v:
            raise ScenarioError(f"{what}: no speed for the leg to waypoint {k + 2} before the schedule's first "
                                "time; give [ship] route_speed_m_s")
        t -= (s_cur - passing[k]) / v
        s_cur = float(passing[k])
        out.append((t, s_cur))
    t, s_cur = last
    for k in range(1, len(passing)):                     # on from the last known point to the end
        if passing[k] <= s_cur + 1e-6:
            continue
        v = speeds[k]
        if not v:
            raise ScenarioError(f"{what}: no speed for the leg to waypoint {k + 1} after the schedule's last time; "
                                "give [ship] route_speed_m_s")
        t += (passing[k] - s_cur) / v
        s_cur = float(passing[k])
        out.append((t, s_cur))
    return sorted(out, key=lambda a: (a[0], a[1]))


def _check_speeds(t, s, route: Route, path: RoutePath, what: str) -> None:
    for k in range(1, t.size):
        ds, dt = s[k] - s[k - 1], t[k] - t[k - 1]
        if ds < -1e-6:
            raise ScenarioError(f"{what}: the schedule moves the ship backwards along its route; its times must "
                                "increase from waypoint to waypoint")
        if ds > 1.0 and (dt <= 0 or ds / dt > MAX_SPEED_M_S):
            k_wp = int(np.searchsorted(path.passing_m, s[k] - 1e-6))
            wid = route.waypoints[min(k_wp, len(route.waypoints) - 1)].id
            speed = "an instant" if dt <= 0 else f"{ds / dt * 3600 / 1852:.0f} kn"
            raise ScenarioError(f"{what}: the schedule to waypoint {wid} asks for {speed} over {ds / 1852:.1f} NM; "
                                "correct its ETAs (no ship sails faster than "
                                f"{MAX_SPEED_M_S * 3600 / 1852:.0f} kn)")


def pick_schedule(route: Route, choice: str) -> Schedule | None:
    """The schedule named by ``choice`` (its id or name; "" = the first), calculated preferred to manual."""
    if not route.schedules:
        if choice:
            raise ScenarioError(f"[ship] route_schedule = {choice!r}: {route.source} has no schedule")
        return None
    ids = list(dict.fromkeys((s.id, s.name) for s in route.schedules))
    wanted = ids[0] if not choice else next((i for i in ids if choice in (str(i[0]), i[1])), None)
    if wanted is None:
        names = ", ".join(f"{i} ({n})" if n else str(i) for i, n in ids)
        raise ScenarioError(f"[ship] route_schedule = {choice!r}: not a schedule of {route.source}; it has {names}")
    parts = {s.kind: s for s in route.schedules if (s.id, s.name) == wanted}
    return parts.get("calculated") or parts.get("manual")


def route_track(route: Route, *, schedule_choice: str = "", speed_m_s: float | None = None,
                departure_unix_s: float | None = None) -> RouteTrack:
    """The route's path and its timing (see the module's text)."""
    what = f"[ship] route {route.source}"
    path = RoutePath.of(route)
    schedule = pick_schedule(route, schedule_choice)
    anchors, speeds = _known_times(route, path, schedule, speed_m_s, departure_unix_s)
    full = _forward(anchors, speeds, path, what)
    t = np.array([a[0] for a in full])
    s = np.array([a[1] for a in full])
    _check_speeds(t, s, route, path, what)
    notes = list(path.notes)
    used = (f"schedule {schedule.id}{f' ({schedule.name})' if schedule.name else ''} ({schedule.kind})"
            if schedule else "no schedule")
    notes.insert(0, f"{route.name} (RTZ {route.version}, {len(route.waypoints)} waypoints, "
                    f"{path.length_m / 1852:.1f} NM): {used}")
    return RouteTrack(path=path, t_anchor_s=t, s_anchor_m=s, notes=notes)


def _fix_before(ais_rows, t_unix_s: float):
    """The newest AIS row at or before ``t_unix_s`` (else the first): what is known when the plan is made."""
    before = [r for r in ais_rows if r[0] <= t_unix_s + 1e-6]
    return before[-1] if before else ais_rows[0]


def route_rows(ship: dict, base_dir, times_unix_s, *, ais_rows=None, extrapolate_max_s: float = 600.0):
    """``[ship] route`` read (relative to ``base_dir``) and timed -> (track rows covering the service, notes).

    The rows run from ``extrapolate_max_s`` before the first slot to as long after the last (a ship later or earlier
    in flight than at planning is still on them), every 5 s (a
    geodesic between two rows strays < 0.5 m from a 0.15 NM turn at 6 m/s).  With
    the ship's AIS track (``ais_rows``) the route is shifted by the ship's lateness against its schedule, measured
    at the newest report at or before the first slot."""
    from pathlib import Path

    from uavplan.voyage.rtz import read_rtz

    name = ship.get("route")
    if not isinstance(name, str) or not name.strip():
        raise ScenarioError(f"[ship] route = {name!r}: expected the path of the ship's RTZ (or RTZP) route file")
    path = Path(name) if Path(name).is_absolute() else Path(base_dir) / name
    route = read_rtz(path)
    speed = ship.get("route_speed_m_s") or None
    if speed is not None and (isinstance(speed, bool) or not isinstance(speed, (int, float)) or not
                              0 < speed <= MAX_SPEED_M_S):
        raise ScenarioError(f"[ship] route_speed_m_s = {speed!r}: expected a ship's speed in m/s, above 0 and at "
                            f"most {MAX_SPEED_M_S:g}")
    dep_text = ship.get("route_departure_utc") or ""
    departure = parse_utc(dep_text, "[ship] route_departure_utc") if dep_text else None
    choice = ship.get("route_schedule", "")
    if not isinstance(choice, (str, int)) or isinstance(choice, bool):
        raise ScenarioError(f"[ship] route_schedule = {choice!r}: expected a schedule's id or name")
    times = np.asarray(times_unix_s, dtype=float)
    fix = _fix_before(ais_rows, float(times[0])) if ais_rows else None
    untimed = departure is None and not route.schedules
    track = route_track(route, schedule_choice=str(choice), speed_m_s=speed,
                        departure_unix_s=(fix[0] if untimed and fix else departure))
    notes = list(route.warnings) + track.notes
    if fix is not None:
        s_fix, off_m = track.locate(fix[1], fix[2], fix[0], search_m=math.inf if untimed else 60_000.0)
        track.lateness_s = fix[0] - track.schedule_time_s(s_fix, fix[0])
        ahead = "behind" if track.lateness_s >= 0 else "ahead of"
        notes.append(f"timed by the AIS report at {_iso(fix[0])}: {abs(track.lateness_s) / 60:.1f} min {ahead} "
                     f"{'the route at its speeds' if untimed else 'its schedule'}, {off_m:.0f} m off the route")
        mmsi = ship.get("mmsi")
        if route.vessel_mmsi and mmsi and route.vessel_mmsi != mmsi:
            notes.append(f"the route is for MMSI {route.vessel_mmsi}, the AIS track for {mmsi}")
    span = (track.t_anchor_s[0] + track.lateness_s, track.t_anchor_s[-1] + track.lateness_s)
    if times[0] < span[0] - 1 or times[-1] > span[1] + 1:
        notes.append(f"the service ({_iso(times[0])} to {_iso(times[-1])}) is not all inside the route's schedule "
                     f"({_iso(span[0])} to {_iso(span[1])}): outside it the ship is held at the route's end")
    rows = track.rows(float(times[0]) - extrapolate_max_s, float(times[-1]) + extrapolate_max_s)
    return rows, notes


def _iso(t_unix_s: float) -> str:
    from datetime import datetime, timezone

    return datetime.fromtimestamp(round(t_unix_s), tz=timezone.utc).isoformat().replace("+00:00", "Z")
