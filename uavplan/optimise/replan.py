"""Re-planning the rest of a service from a flying vehicle, for the ship where it really goes (pure: no I/O).

A plan is made for the ship's forecast track.  In flight, the live AIS reports (:mod:`uavplan.voyage.live`) give a
new forecast: the reports so far, dead-reckoned from the last one on its course and speed (the plan's forecast
before the first live report) — or, when the plan's track is the ship's voyage plan (``[ship] route``) and the last
report is on it, the route re-timed by the ship's lateness there (the turns and slow-downs ahead kept).
:func:`live_scenario` is the flight's scenario with that track.

When the ship has left what the plan tolerates (``fly`` tests it: :func:`sim.live_ship.forecast_holds`),
:func:`replan_remainder` plans slots k..T-1 — from the waypoint the vehicle is committed to (it is on the leg
into it, so that waypoint is pinned and the first new leg keeps the turn and speed-change limits against the leg
flown into it: :class:`uavplan.optimise.legstep.Entry`), with the energy left of ``[uav] energy_budget_j`` and the
live forecast — by the same solver as the plan (``autopilot`` model, the envelope cached), started from the rest
of the old plan and from it shifted onto the ship's new track.  Its link model is the live scenario's, sliced at
slot k (the same shadowing draws and protected-user placement as the whole service).  The guarantee it reports
is the new plan's, on the flown representation, as every plan's.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavplan.arduplane.envelope import flight_envelope
from uavplan.errors import InfeasibleError
from uavplan.model.channel import LinkModel, link_model
from uavplan.model.rate import ergodic_rate
from uavplan.model.scenario import Scenario
from uavplan.optimise.flyable import evaluate_flown_power, solve_flyable
from uavplan.optimise.legstep import Entry
from uavplan.optimise.result import result_dict
from uavplan.voyage.tracks import datetime_text, track_rows

__all__ = ["live_scenario", "remainder_model", "Replan", "replan_remainder", "REPLAN_MIN_SLOTS"]

REPLAN_MIN_SLOTS = 2
"""Fewer slots left than this: nothing to re-plan (a scenario has at least two)."""


def _rows_of_positions(scenario: Scenario, pos_m: np.ndarray, times_unix_s: np.ndarray) -> list[tuple]:
    """Track rows [t, lat, lon, sog, cog] of local positions at times (course and speed from the next one)."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    lat, lon, _ = scenario.frame.local_to_geodetic(pos_m[:, 0], pos_m[:, 1], np.zeros(len(pos_m)))
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    rows = []
    for k in range(len(pos_m)):
        a, b = (k, k + 1) if k + 1 < len(pos_m) else (k - 1, k)
        az, _, dist = geod.inv(lon[a], lat[a], lon[b], lat[b])
        dt = float(times_unix_s[b] - times_unix_s[a])
        rows.append((float(times_unix_s[k]), float(lat[k]), float(lon[k]), dist / dt if dt > 0 else 0.0, az % 360.0))
    return rows


def _merged(forecast_rows: list[tuple], reports, *, route_rows: list[tuple] | None = None) -> tuple:
    """The forecast's rows before the first live report, then the live reports (their SOG/COG, or from the last
    two when a report lacks them); past the last one dead reckoning (by the track's reader) — or, with the ship's
    route (``route_rows``, on the flight's clock) and the last report on it, the route re-timed by the ship's
    lateness there (:func:`along_route`)."""
    live = list(track_rows(list(reports)))
    first = live[0][0]
    merged = [r for r in forecast_rows if r[0] < first - 1e-3] + live
    if route_rows:
        merged += along_route(route_rows, live[-1])
    return tuple(merged)


ROUTE_FOLLOW_M = 250.0
"""A live report this far off the route or nearer follows it (a ship on its voyage plan keeps within its
cross-track limits, typically 0.1-0.2 NM); farther, it has left it and is dead-reckoned."""

ROUTE_COURSE_DEG = 45.0
"""...and its course over ground within this of the route's there (a moving ship; below 0.5 m/s any)."""


def along_route(route_rows: list[tuple], last) -> list[tuple]:
    """The route's rows after the point nearest the last report, re-timed so that the ship is there at the report's
    time (its lateness against the route's schedule); none when the report is off the route or against its course."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    lat = np.array([r[1] for r in route_rows])
    lon = np.array([r[2] for r in route_rows])
    _, _, dist = geod.inv(np.full(lat.size, last[2]), np.full(lat.size, last[1]), lon, lat)
    k = int(np.argmin(dist))
    t_near = float(route_rows[k][0])
    if k + 1 < len(route_rows):                       # the nearest point of the segment after the nearest row
        az, _, seg = geod.inv(lon[k], lat[k], lon[k + 1], lat[k + 1])
        az_p, _, to_p = geod.inv(lon[k], lat[k], last[2], last[1])
        along = float(np.clip(to_p * np.cos(np.radians(az_p - az)), 0.0, seg))
        if seg > 0:
            t_near += along / seg * (float(route_rows[k + 1][0]) - t_near)
    off_m = float(dist[k])
    course_gap = abs((float(last[4]) - float(route_rows[k][4]) + 180.0) % 360.0 - 180.0)
    if off_m > ROUTE_FOLLOW_M or (float(last[3]) > 0.5 and course_gap > ROUTE_COURSE_DEG):
        return []
    late_s = float(last[0]) - t_near
    return [(float(r[0]) + late_s, *r[1:]) for r in route_rows if float(r[0]) + late_s > float(last[0]) + 1e-3]


def live_scenario(scenario: Scenario, ship_reports, *, start_unix_s: float,
                  protected: dict[int, list] | None = None) -> Scenario:
    """The flight's scenario with the served ship (and the AIS-tracked protected vessels with reports) on their live
    tracks: the plan's forecast before the first live report, the reports, dead reckoning past the last one (as far
    as the service needs).  ``start_unix_s``: the service start on the flight's clock; the plan's own tracks (AIS
    rows stamped on the scenario's ``[time] start_utc`` clock) move with it, so the forecast is where the plan had
    the ship at each slot, and the reports (on the flight's clock) are compared with it."""
    s0 = scenario.start_unix_s
    shift = 0.0 if s0 is None else float(start_unix_s) - s0
    dt, n = scenario.time.slot_s, scenario.time.slots
    times = float(start_unix_s) + np.arange(n) * dt

    def moved(rows) -> list:
        return [[float(r[0]) + shift, *(float(v) for v in r[1:])] for r in rows]

    changes: dict[str, Any] = {"time.start_utc": datetime_text(start_unix_s, millis=True),
                               "ship.extrapolate_max_s": max(scenario.ship.extrapolate_max_s, float(n * dt + 3600.0))}
    if scenario.ship.track:
        changes["ship.track"] = moved(scenario.ship.track)
    if ship_reports:
        ship_m = scenario.ship_positions_m()
        route = [tuple(r) for r in moved(scenario.ship.track)] if scenario.ship.track_from_route else None
        changes["ship.track"] = [list(r) for r in _merged(_rows_of_positions(scenario, ship_m, times), ship_reports,
                                                          route_rows=route)]
        if not scenario.ship.track:
            changes["ship.antenna_height_m"] = float(ship_m[0, 2])
    users = scenario.satellite_users
    if users.tracks:
        tracks = [moved(rows) for rows in users.tracks]
        if protected and users.pattern == "ais" and len(users.tracks) == len(users.mmsi):
            tracks = [[list(r) for r in _merged([tuple(r) for r in rows], protected[int(mmsi)])]
                      if protected.get(int(mmsi)) else rows for mmsi, rows in zip(users.mmsi, tracks)]
        changes["satellite_users.tracks"] = tracks
    return scenario.replace(**changes)


def remainder_model(model: LinkModel, from_slot: int, energy_left_j: float) -> LinkModel:
    """Slots ``from_slot``.. of a link model, with ``energy_left_j`` to spend."""
    k = int(from_slot)
    return dataclasses.replace(model, ship_m=model.ship_m[k:], satellite_m=model.satellite_m[k:],
                               access_coef=model.access_coef[k:], backhaul_coef=model.backhaul_coef[k:],
                               interference_coef=model.interference_coef[k:], energy_budget_j=float(energy_left_j))


@dataclass
class Replan:
    """A re-planned remainder: slots ``from_slot``.. of the service."""

    from_slot: int
    scenario: Scenario              # the remainder's scenario (its slots, start, energy; the live tracks)
    model: LinkModel
    doc: dict                       # its result.json document
    guarantee_bps_hz: float         # the new plan's guaranteed minimum rate over the remainder
    old_guarantee_bps_hz: float     # what the rest of the old plan guarantees against the live forecast
    wall_s: float
    start: str                      # the candidate start the winning run came from
    waypoints_m: np.ndarray         # (T-k+1, 3) its waypoints, the first the pinned one [m, local]


def _shifted_starts(old_m: np.ndarray, shift_m: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The rest of the old plan, and it moved onto the ship's new track (horizontally) over 2, 4, 8 slots or the
    whole remainder (the pinned first waypoint stays)."""
    out = [("rest of the old plan", old_m.copy())]
    n = len(old_m) - 1
    for ramp in sorted({2, 4, 8, n}):
        if ramp > n or ramp < 1:
            continue
        w = np.minimum(np.arange(n + 1) / ramp, 1.0)[:, None]
        cand = old_m + w * shift_m
        cand[0] = old_m[0]
        out.append((f"onto the ship's new track over {ramp} slots", cand))
    return out


def replan_remainder(plan_scenario: Scenario, live: Scenario, params, waypoints_m: np.ndarray, from_slot: int,
                     energy_left_j: float, *, envelope=None, old_model: LinkModel | None = None) -> Replan:
    """Plan slots ``from_slot``.. again for the live forecast (see the module docstring).  ``waypoints_m``: the
    plan's T+1 waypoints (local, m) — the vehicle is on the leg into ``waypoints_m[from_slot]``."""
    t0 = time.perf_counter()
    k = int(from_slot)
    n_slots = plan_scenario.time.slots
    if n_slots - k < REPLAN_MIN_SLOTS:
        raise InfeasibleError(f"re-plan: {n_slots - k} slot(s) left; nothing to re-plan")
    if k < 1:
        raise InfeasibleError("re-plan: the vehicle is not on a service leg yet (before the first service waypoint)")
    env = envelope or flight_envelope(plan_scenario, params)
    full = link_model(live)
    model = remainder_model(full, k, energy_left_j)
    entry = Entry(prev_m=np.asarray(waypoints_m[k - 1], dtype=float), first_m=np.asarray(waypoints_m[k], dtype=float))
    old = np.asarray(waypoints_m[k:], dtype=float)
    planned = old_model if old_model is not None else link_model(plan_scenario)
    shift = np.zeros_like(old)
    shift[:-1, :2] = (full.ship_m[k:] - planned.ship_m[k:])[:, :2]
    shift[-1, :2] = shift[-2, :2]
    sv = plan_scenario.solver
    sol = solve_flyable(model, env, max_iterations=max(sv.max_iterations, 100), tolerance=min(sv.tolerance, 1e-5),
                        starts=2, entry=entry, start_points=_shifted_starts(old, shift))
    assert sol.representation is not None       # (solve_flyable's)
    old_snr = evaluate_flown_power(sol.representation, old).min_snr       # the old plan, unrefined
    assert live.start_unix_s is not None        # (live_scenario's clock)
    start_utc = datetime_text(live.start_unix_s + k * live.time.slot_s, millis=True)
    rem = live.replace(**{"time.slots": n_slots - k, "time.start_utc": start_utc,
                          "uav.energy_budget_j": max(float(energy_left_j), 1e-6),
                          # a relief's silent handover slots are the service's first: those left of them, if any
                          "fleet.relief_slots": max(live.fleet.relief_slots - k, 0)})
    doc = result_dict(rem, model, sol, params=params, envelope=env)
    K = model.rician_k
    return Replan(from_slot=k, scenario=rem, model=model, doc=doc,
                  guarantee_bps_hz=float(ergodic_rate(sol.best.min_snr, K)),
                  old_guarantee_bps_hz=float(ergodic_rate(old_snr, K)) if old_snr > 0 else 0.0,
                  wall_s=time.perf_counter() - t0, start=sol.best.name,
                  waypoints_m=np.asarray(sol.best.trajectory.pos_m, dtype=float))
