"""Vessel tracks over time: from AIS reports to positions at the plan's slot times.

A track is a tuple of rows ``(t_unix_s, lat_deg, lon_deg, sog_m_s, cog_deg)`` in time order
(what the scenario keys ``[ship] track`` and ``[satellite_users] tracks`` hold). Between two
reports a position is interpolated along the WGS84 geodesic joining them (pyproj ``Geod``);
after the last report it is dead-reckoned along the geodesic from the last position with the
last speed and course over ground, for at most ``extrapolate_max_s``; before the first report
there is no position. Each report's missing SOG/COG is derived from its neighbours.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pyproj import Geod

from uavplan.errors import ScenarioError
from uavplan.frames import LocalFrame
from uavplan.voyage.ais import AisReadout, AisReport, clean_track, parse_utc, read_ais
from uavplan.voyage.route import route_rows

__all__ = ["TrackSample", "track_rows", "sample_track", "track_local_m", "GAP_WARN_S"]

ROUTE_KEYS = ("route", "route_schedule", "route_speed_m_s", "route_departure_utc")
"""``[ship]`` keys of a voyage plan (RTZ), read at load into ``track``."""

GAP_WARN_S = 600.0   # a slot time between reports further apart than this is reported


@dataclass
class TrackSample:
    """Positions of one vessel at the requested times, and what had to be assumed for them."""

    lat_deg: np.ndarray
    lon_deg: np.ndarray
    extrapolated_s: float = 0.0             # the longest dead reckoning used [s]
    longest_gap_s: float = 0.0              # the longest report gap a requested time fell into [s]
    warnings: list[str] = field(default_factory=list)


def _geod():
    from pyproj import Geod

    return Geod(ellps="WGS84")


def track_rows(reports: list[AisReport]) -> tuple[tuple[float, float, float, float, float], ...]:
    """Scenario rows from cleaned reports (time order), SOG/COG filled in where a report lacks them."""
    if not reports:
        return ()
    geod = _geod()
    rows = []
    for k, r in enumerate(reports):
        sog, cog = r.sog_m_s, r.cog_deg
        if (sog is None or cog is None) and len(reports) > 1:
            a, b = (reports[k - 1], r) if k > 0 else (r, reports[k + 1])
            az, _, dist = geod.inv(a.lon_deg, a.lat_deg, b.lon_deg, b.lat_deg)
            dt = b.t_unix_s - a.t_unix_s
            sog = dist / dt if sog is None else sog
            cog = (az % 360.0) if cog is None else cog
        rows.append((float(r.t_unix_s), float(r.lat_deg), float(r.lon_deg), float(sog or 0.0), float(cog or 0.0)))
    return tuple(rows)


def sample_track(rows, times_unix_s, *, extrapolate_max_s: float, what: str = "the ship") -> TrackSample:
    """Positions of a track at ``times_unix_s``; errors name the time that has no position."""
    from datetime import datetime, timezone

    def iso(t):
        return datetime.fromtimestamp(t, tz=timezone.utc).isoformat().replace("+00:00", "Z")

    if not rows:
        raise ScenarioError(f"{what}: the track is empty")
    geod = _geod()
    t_rep = np.array([r[0] for r in rows])
    times = np.atleast_1d(np.asarray(times_unix_s, dtype=float))
    lat = np.empty(times.size)
    lon = np.empty(times.size)
    out = TrackSample(lat_deg=lat, lon_deg=lon)
    for n, t in enumerate(times):
        if t < t_rep[0] - 1e-6:
            raise ScenarioError(f"{what}: no AIS position at {iso(t)}, {t_rep[0] - t:.0f} s before the first report "
                                f"({iso(t_rep[0])}); start the service later or give earlier reports")
        if t > t_rep[-1] + 1e-6:
            last = rows[-1]
            ahead = t - last[0]
            if ahead > extrapolate_max_s:
                raise ScenarioError(
                    f"{what}: the plan needs a position at {iso(t)}, {ahead:.0f} s after the last AIS report "
                    f"({iso(last[0])}), beyond the dead-reckoning horizon [ship] extrapolate_max_s = "
                    f"{extrapolate_max_s:g} s; shorten the service or raise the horizon")
            lo, la, _ = geod.fwd(last[2], last[1], last[4], last[3] * ahead)
            lon[n], lat[n] = lo, la
            out.extrapolated_s = max(out.extrapolated_s, ahead)
            continue
        k = int(np.clip(np.searchsorted(t_rep, t, side="right") - 1, 0, len(rows) - 1))
        a = rows[k]
        if abs(t - a[0]) < 1e-6 or k == len(rows) - 1:
            lat[n], lon[n] = a[1], a[2]
            continue
        b = rows[k + 1]
        gap = b[0] - a[0]
        out.longest_gap_s = max(out.longest_gap_s, gap)
        az, _, dist = geod.inv(a[2], a[1], b[2], b[1])
        lo, la, _ = geod.fwd(a[2], a[1], az, dist * (t - a[0]) / gap)
        lon[n], lat[n] = lo, la
    if out.extrapolated_s > 0:
        out.warnings.append(f"{what}: dead-reckoned up to {out.extrapolated_s:.0f} s past the last AIS report "
                            f"(horizon {extrapolate_max_s:g} s)")
    if out.longest_gap_s > GAP_WARN_S:
        out.warnings.append(f"{what}: interpolated across a {out.longest_gap_s:.0f} s gap between AIS reports")
    return out


def track_local_m(rows, times_unix_s, *, origin, height_m: float, extrapolate_max_s: float,
                  what: str = "the ship") -> tuple[np.ndarray, TrackSample]:
    """(N, 3) local-frame positions [m] of a track at ``times_unix_s``, z = ``height_m``."""

    sample = sample_track(rows, times_unix_s, extrapolate_max_s=extrapolate_max_s, what=what)
    frame = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    x, y, _ = frame.geodetic_to_local(sample.lat_deg, sample.lon_deg, np.full(sample.lat_deg.size, origin.alt_amsl_m))
    pos = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                           np.full(sample.lat_deg.size, float(height_m))])
    if not np.all(np.isfinite(pos)):
        raise ScenarioError(f"{what}: a track position is not representable in the local frame")
    return pos, sample


def max_speed_m_s(rows) -> float:
    """The largest speed between consecutive reports or reported (for margins)."""
    if len(rows) < 2:
        return float(rows[0][3]) if rows else 0.0
    geod = _geod()
    best = max(float(r[3]) for r in rows)
    for a, b in zip(rows[:-1], rows[1:]):
        _, _, dist = geod.inv(a[2], a[1], b[2], b[1])
        best = max(best, dist / (b[0] - a[0]))
    return best if math.isfinite(best) else 0.0


def _vessels(readout) -> str:
    ids = sorted(readout.reports, key=lambda m: -len(readout.reports[m]))
    shown = ", ".join(f"{m} ({len(readout.reports[m])} reports)" for m in ids[:8])
    return f"{len(ids)} vessel(s): {shown}" + (" ..." if len(ids) > 8 else "") if ids else "no position reports"


def _dropped_text(dropped) -> str:
    counts: dict[str, int] = {}
    for _, reason in dropped:
        key = reason.split(":")[0]
        counts[key] = counts.get(key, 0) + 1
    return ", ".join(f"{n} {k}" for k, n in sorted(counts.items(), key=lambda kv: -kv[1])) or "none"


class _AisFiles:
    """The AIS files a scenario names, each read once (relative to the scenario's directory)."""

    def __init__(self, base_dir) -> None:
        self.base_dir = Path(base_dir)
        self.readouts: dict = {}

    def read(self, name, key: str) -> AisReadout:
        if not isinstance(name, str) or not name.strip():
            raise ScenarioError(f"{key} = {name!r}: expected the path of an AIS file")
        path = Path(name) if Path(name).is_absolute() else self.base_dir / name
        if path not in self.readouts:
            self.readouts[path] = read_ais(path)
        return self.readouts[path]


def _ship_track(files: _AisFiles, ship_file: str, ship_sec, times, notes: list[str], *, sampled: bool = True):
    """The served ship's cleaned track (rows) from ``[ship] ais`` and ``[ship] mmsi``; notes what was used.
    ``sampled``: the track itself gives the positions at ``times`` (else a route does, timed by the track)."""
    ro = files.read(ship_file, "[ship] ais")
    mmsi = ship_sec.mmsi
    if not mmsi:
        raise ScenarioError(f"[ship] ais = {ship_file!r}: give [ship] mmsi, the served ship; the file has "
                            f"{_vessels(ro)}")
    if mmsi not in ro.reports:
        raise ScenarioError(f"[ship] mmsi = {mmsi}: not in {ship_file} ({_vessels(ro)})")
    kept, dropped = clean_track(ro.reports[mmsi])
    if len(kept) < 2:
        raise ScenarioError(f"[ship] mmsi = {mmsi}: {len(kept)} usable position report(s) in {ship_file}; a track "
                            "needs at least 2")
    rows = track_rows(kept)
    sample = sample_track(rows, times if sampled else [rows[-1][0]], extrapolate_max_s=ship_sec.extrapolate_max_s,
                          what=f"[ship] MMSI {mmsi}")
    notes.append(f"{Path(ship_file).name}: MMSI {mmsi}: {len(kept)} reports used "
                 f"({datetime_text(kept[0].t_unix_s)} to {datetime_text(kept[-1].t_unix_s)}), dropped from the "
                 f"track: {_dropped_text(dropped)}; left out of the file: {_dropped_text(list(ro.dropped))}")
    notes += sample.warnings
    return rows


def _vessels_within(ro, radius_m: float, ship_rows, times, horizon_s: float, exclude, notes: list[str]) -> list:
    """MMSIs of the vessels in ``ro`` (other than ``exclude``) that come within ``radius_m`` of the served
    ship during the service, each tracked over the whole service window."""
    geod = Geod(ellps="WGS84")
    ship_pos = sample_track(ship_rows, times, extrapolate_max_s=horizon_s)
    found, skipped = [], 0
    for other, reports in sorted(ro.reports.items()):
        if other in exclude:
            continue
        kept, _ = clean_track(reports)
        if len(kept) < 2:
            continue
        try:
            pos = sample_track(track_rows(kept), times, extrapolate_max_s=horizon_s)
        except ScenarioError:
            skipped += 1
            continue
        _, _, dist = geod.inv(ship_pos.lon_deg, ship_pos.lat_deg, pos.lon_deg, pos.lat_deg)
        if float(np.min(dist)) <= radius_m:
            found.append(other)
    if skipped:
        notes.append(f"{skipped} other vessel(s) not tracked over the whole service window were not "
                     "considered for radius_m")
    return found


def _protected_tracks(files: _AisFiles, sat: dict, ship_file, ship_sec, ship_rows, times,
                      notes: list[str]) -> tuple[list, list]:
    """(MMSIs, track rows) of the protected vessels: ``[satellite_users] mmsi`` and those within ``radius_m``."""
    name = sat.get("ais") or ship_file
    if not name:
        raise ScenarioError("[satellite_users] mmsi / radius_m: give the AIS file, [satellite_users] ais or "
                            "[ship] ais")
    ro = files.read(name, "[satellite_users] ais")
    ids = sat.get("mmsi", [])
    if not isinstance(ids, list) or any(isinstance(v, bool) or not isinstance(v, int) for v in ids):
        raise ScenarioError(f"[satellite_users] mmsi = {ids!r}: expected a list of MMSI numbers")
    missing = [m for m in ids if m not in ro.reports]
    if missing:
        raise ScenarioError(f"[satellite_users] mmsi: {', '.join(map(str, missing))} not in {name} ({_vessels(ro)})")
    chosen = list(dict.fromkeys(ids))
    radius = sat.get("radius_m", 0.0)
    horizon = ship_sec.extrapolate_max_s
    if radius:
        if ship_rows is None:
            raise ScenarioError("[satellite_users] radius_m: needs the served ship's AIS track ([ship] ais)")
        chosen += _vessels_within(ro, radius, ship_rows, times, horizon, set(chosen) | {ship_sec.mmsi}, notes)
    if not chosen:
        raise ScenarioError(f"[satellite_users]: no protected vessel (mmsi = {ids}, radius_m = {radius}) in {name}")
    tracks = []
    for m in chosen:
        kept, _ = clean_track(ro.reports[m])
        if len(kept) < 2:
            raise ScenarioError(f"[satellite_users] MMSI {m}: fewer than 2 usable reports in {name}")
        rows = track_rows(kept)
        notes += sample_track(rows, times, extrapolate_max_s=horizon, what=f"[satellite_users] MMSI {m}").warnings
        tracks.append([list(r) for r in rows])
    notes.append(f"protected vessels: {', '.join(map(str, chosen))}")
    return chosen, tracks


def _protected_routes(files: _AisFiles, sat: dict, ship_file, base_dir, times, horizon_s: float, chosen: list,
                      tracks: list, notes: list[str]) -> None:
    """``[satellite_users] routes``: each vessel's RTZ route at its schedule, timed by its AIS reports where the AIS
    file has its vesselMMSI; a vessel also named by mmsi is then on its route (in place of its AIS track)."""
    from uavplan.voyage.rtz import read_rtz

    routes = sat.get("routes") or []
    if not isinstance(routes, list) or not all(isinstance(r, str) and r.strip() for r in routes):
        raise ScenarioError(f'[satellite_users] routes = {routes!r}: expected a list of RTZ file names, e.g. '
                            '["vessel_a.rtz"]')
    name = sat.get("ais") or ship_file
    readout = files.read(name, "[satellite_users] ais") if name else None
    for k, file in enumerate(routes):
        path = Path(file) if Path(file).is_absolute() else Path(base_dir) / file
        mmsi = read_rtz(path).vessel_mmsi or 0
        kept = clean_track(readout.reports[mmsi])[0] if readout is not None and mmsi in readout.reports else []
        rows, route_notes = route_rows({"route": file, "mmsi": mmsi}, base_dir, times,
                                       ais_rows=track_rows(kept) if len(kept) >= 2 else None,
                                       extrapolate_max_s=horizon_s)
        notes += [f"[satellite_users] routes[{k}]: {n}" for n in route_notes]
        if mmsi and mmsi in chosen:
            tracks[chosen.index(mmsi)] = [list(r) for r in rows]
        else:
            chosen.append(mmsi)
            tracks.append([list(r) for r in rows])


def resolve_ais(data: dict, base_dir, preset) -> dict:
    """Read the AIS files a scenario's raw tables name (``[ship] ais``, ``[satellite_users] ais / mmsi /
    radius_m``), relative to ``base_dir``, and put the cleaned tracks into ``[ship] track`` and
    ``[satellite_users] tracks``; every choice (what was dropped and why, dead reckoning, gaps) is
    written to ``[ship] track_note``. Errors name the key, the file and the fix."""
    raw_ship, raw_sat = data.get("ship"), data.get("satellite_users")
    ship: dict[str, Any] = raw_ship if isinstance(raw_ship, dict) else {}
    sat: dict[str, Any] = raw_sat if isinstance(raw_sat, dict) else {}
    ship_file = ship.get("ais")
    route_file = ship.get("route")
    wants_users = bool(sat.get("mmsi")) or bool(sat.get("radius_m")) or bool(sat.get("routes"))
    window = isinstance(data.get("time"), dict) and any(k in data["time"] for k in WINDOW_KEYS)
    if not ship_file and not route_file and not wants_users and not window:
        return data
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    if window:
        resolve_window(data, _AisFiles(base_dir))
    ship = data.setdefault("ship", {})
    sat = data.setdefault("satellite_users", {}) if wants_users else sat
    try:
        grid = dataclasses.replace(preset.time, **(data.get("time") or {}))
        read_here = ("ais", "track", "track_note", "track_from_route") + ROUTE_KEYS
        ship_sec = dataclasses.replace(preset.ship, **{k: v for k, v in ship.items() if k not in read_here})
    except TypeError as exc:
        raise ScenarioError(str(exc)) from None
    if not grid.start_utc:
        if route_file:
            raise ScenarioError('[time] start_utc: a route ([ship] route) is placed in time; give the service start '
                                'in UTC, e.g. start_utc = "2024-05-01T12:00:00Z"')
        raise ScenarioError('[time] start_utc: AIS tracks need the service start in UTC, e.g. '
                            'start_utc = "2024-05-01T12:00:00Z"')
    times = parse_utc(grid.start_utc, "[time] start_utc") + np.arange(grid.slots) * grid.slot_s
    files = _AisFiles(base_dir)
    notes: list[str] = []
    ship_rows = None
    if ship_file:
        ship_rows = _ship_track(files, ship_file, ship_sec, times, notes, sampled=not route_file)
        ship["track"] = [list(r) for r in ship_rows]
        ship["ais"] = ""
    if route_file:
        ship_rows, route_notes = route_rows(ship, base_dir, times, ais_rows=ship_rows,
                                            extrapolate_max_s=ship_sec.extrapolate_max_s)
        notes += route_notes
        ship["track"] = [list(r) for r in ship_rows]
        ship["track_from_route"] = True
        for key in ROUTE_KEYS:
            ship.pop(key, None)
    if wants_users:
        chosen: list = []
        tracks: list = []
        if sat.get("mmsi") or sat.get("radius_m"):
            chosen, tracks = _protected_tracks(files, sat, ship_file, ship_sec, ship_rows, times, notes)
        _protected_routes(files, sat, ship_file, base_dir, times, ship_sec.extrapolate_max_s, chosen, tracks, notes)
        sat.update(tracks=tracks, pattern="ais", ais="", mmsi=chosen, routes=[])
    ship["track_note"] = "; ".join(notes)
    return data


WINDOW_KEYS = ("end_utc", "window")
"""``[time]`` keys resolved at load into ``start_utc`` and ``slots``."""


def resolve_window(data: dict, files: "_AisFiles") -> None:
    """``[time] end_utc`` (the window's end: ``slots`` = whole slots from ``start_utc`` to it) and ``[time] window =
    "ais"`` (the served ship's whole recorded voyage — inside ``[airspace] inclusion_geo`` when there is one — from
    ``start_utc`` or its first report to ``end_utc`` or its last) into ``start_utc`` and ``slots``, in place."""
    time = data["time"] = dict(data["time"])
    window, end = time.pop("window", None), time.pop("end_utc", None)
    if "slots" in time:
        given = "window" if window is not None else "end_utc"
        raise ScenarioError(f"[time] slots and [time] {given}: give one of them (the window's length follows from "
                            f"{given})")
    slot_s = time.get("slot_s", 60.0)
    if isinstance(slot_s, bool) or not isinstance(slot_s, (int, float)) or not slot_s > 0:
        raise ScenarioError(f"[time] slot_s = {slot_s!r}: expected a positive number of seconds")
    start = parse_utc(time["start_utc"], "[time] start_utc") if isinstance(time.get("start_utc"), str) \
        and time["start_utc"] else None
    stop = parse_utc(end, "[time] end_utc") if isinstance(end, str) else None
    if end is not None and stop is None:
        raise ScenarioError(f"[time] end_utc = {end!r}: expected an ISO 8601 time with its UTC offset, e.g. "
                            '"2024-05-01T18:00:00Z"')
    if window is not None:
        if window != "ais":
            raise ScenarioError(f'[time] window = {window!r}: the only window is "ais" (the served ship\'s recorded '
                                "voyage); or give [time] start_utc with slots or end_utc")
        first, last = _voyage_span(data, files)
        start = first if start is None else max(start, first)       # start_utc / end_utc clip the recording
        stop = last if stop is None else min(stop, last)
    if start is None:
        raise ScenarioError("[time] end_utc: needs [time] start_utc, the window's start (or window = \"ais\")")
    assert stop is not None         # end_utc or window = "ais" gave it (resolve_ais calls this with one of them)
    slots = math.floor((stop - start) / slot_s + 1e-9)
    if slots < 2:
        raise ScenarioError(f"[time]: the window from {datetime_text(start)} to {datetime_text(stop)} holds "
                            f"{max(slots, 0)} slot(s) of {slot_s:g} s; it needs at least 2")
    time.update(start_utc=datetime_text(start), slots=slots)


def _voyage_span(data: dict, files: "_AisFiles") -> tuple[float, float]:
    """First and last whole second of the served ship's cleaned reports (inside the inclusion zone, if any)."""
    ship = data.get("ship") or {}
    if not ship.get("ais") or not ship.get("mmsi"):
        raise ScenarioError('[time] window = "ais": needs the served ship\'s AIS track ([ship] ais and mmsi)')
    ro = files.read(ship["ais"], "[ship] ais")
    if ship["mmsi"] not in ro.reports:
        raise ScenarioError(f"[ship] mmsi = {ship['mmsi']}: not in {ship['ais']} ({_vessels(ro)})")
    kept, _ = clean_track(ro.reports[ship["mmsi"]])
    where = "recorded"
    inclusion = ((data.get("airspace") or {}).get("inclusion_geo") or [])
    try:
        ring = [(float(p[1]), float(p[0])) for p in inclusion]          # [lat, lon] pairs
    except (TypeError, ValueError, IndexError, KeyError):
        raise ScenarioError(f"[airspace] inclusion_geo = {inclusion!r}: expected [[lat, lon], ...]") from None
    if ring:
        kept = [r for r in kept if _inside(r.lon_deg, r.lat_deg, ring)]
        where = "inside [airspace] inclusion_geo"
    if len(kept) < 2:
        raise ScenarioError(f'[time] window = "ais": the served ship (MMSI {ship["mmsi"]}) has {len(kept)} usable '
                            f"report(s) {where}; a window needs two")
    first, last = math.ceil(kept[0].t_unix_s), math.floor(kept[-1].t_unix_s)
    sat = data.get("satellite_users") or {}
    mmsi = sat.get("mmsi")
    ids = mmsi if isinstance(mmsi, list) else []   # a malformed list: refused later, named
    others = files.read(sat.get("ais") or ship["ais"], "[satellite_users] ais") if ids else None
    for m in ids:                             # the protected vessels named are needed over the whole window too
        assert others is not None
        tracked, _ = clean_track(others.reports.get(m, [])) if isinstance(m, int) else ([], [])
        if len(tracked) >= 2:
            first, last = max(first, math.ceil(tracked[0].t_unix_s)), min(last, math.floor(tracked[-1].t_unix_s))
    return first, last


def _inside(x: float, y: float, ring: list[tuple[float, float]]) -> bool:
    """Ray casting: is (x, y) inside the polygon ``ring`` (lon, lat)?"""
    inside = False
    for (x1, y1), (x2, y2) in zip(ring, ring[1:] + ring[:1]):
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def datetime_text(t_unix_s: float, *, millis: bool = False) -> str:
    """ISO 8601 UTC text of a UNIX time, to the second (or the millisecond)."""
    from datetime import datetime, timezone

    if millis:
        t = datetime.fromtimestamp(round(t_unix_s, 3), tz=timezone.utc)
        return t.isoformat(timespec="milliseconds").replace("+00:00", "Z")
    return datetime.fromtimestamp(round(t_unix_s), tz=timezone.utc).isoformat().replace("+00:00", "Z")
