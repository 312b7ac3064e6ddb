"""The simulator against a recorded ArduPlane flight: waypoint arrivals, track, altitude, takeoff.

A recording is the rows of a ``flight_log.csv`` (one row per telemetry sample: ``t_s`` on the
vehicle's clock, ``lat``/``lon`` [deg], ``rel_alt`` [m above home], ``airspeed``/``groundspeed``
[m/s], ``wp_dist`` [m], ``mission_seq``; the first row is the arming), as the SITL flights in
``tests/fixtures/sitl/`` hold them.  The same mission is flown by :func:`fly_mission` from the
arming, and the two are compared on one clock.

Arrival has one definition for both: the time the autopilot switches to the next item plus the
distance still left to the waypoint at the switch over the ground speed (NAV_CONTROLLER_OUTPUT's
``wp_dist``).  The track is compared at the same instant (not to the nearest point): a simulator
that is early or late is off the track by that much.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavplan.arduplane.flight import FlownTrack, fly_mission
from uavplan.arduplane.mission import Mission
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams

__all__ = ["FlightComparison", "read_flight_log_csv", "log_arrivals_s", "compare_with_log"]


@dataclass(frozen=True)
class FlightComparison:
    """The simulated flight of a mission against its recording (times in s after arming).

    arrival_error_s : {seq: simulated - recorded arrival [s]} for the waypoints both reached
    track_mean_m, track_max_m : horizontal distance at the same instant while the mission flies
    alt_mean_m : mean absolute altitude difference at the same instant [m]
    takeoff_error_s : simulated - recorded completion of the takeoff [s]
    samples : rows compared on the track
    drift_s_per_100_s : slope of the arrival error over the recorded arrival time: a speed bias
    """

    arrival_error_s: dict[int, float]
    track_mean_m: float
    track_max_m: float
    alt_mean_m: float
    takeoff_error_s: float
    samples: int
    drift_s_per_100_s: float

    @property
    def worst_arrival_s(self) -> float:
        """The largest |arrival error| [s]."""
        return max(abs(e) for e in self.arrival_error_s.values())


def read_flight_log_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a recorded ``flight_log.csv`` (strings, as written)."""
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


def log_arrivals_s(rows: list[dict[str, str]]) -> dict[int, float]:
    """{seq: arrival [s after the first row]} from the mission_seq changes and the distance left then."""
    t0 = float(rows[0]["t_s"])
    out = {}
    for i in range(1, len(rows)):
        a, b = rows[i - 1]["mission_seq"], rows[i]["mission_seq"]
        if a and b and a != b:
            # the last few rows of the item: NAV_CONTROLLER_OUTPUT may already show the next target
            cand = [(float(rows[j]["wp_dist"]), j) for j in range(max(0, i - 4), i)
                    if rows[j]["mission_seq"] == a and rows[j]["wp_dist"]]
            if not cand:
                continue
            dist, j = min(cand)
            out[int(a)] = float(rows[j]["t_s"]) - t0 + dist / max(float(rows[j]["groundspeed"]), 1.0)
    return out


def _track_errors(rows: list[dict[str, str]], track: FlownTrack, frame: LocalFrame) -> tuple[float, float, float, int]:
    t0 = float(rows[0]["t_s"])
    last_wp = max(w.seq for w in track.waypoints)
    t = np.array([float(r["t_s"]) - t0 for r in rows])
    seq = np.array([int(r["mission_seq"]) if r["mission_seq"] else 0 for r in rows])
    lat = np.array([float(r["lat"]) for r in rows])
    lon = np.array([float(r["lon"]) for r in rows])
    alt = np.array([float(r["rel_alt"]) for r in rows])
    x, y, _ = frame.geodetic_to_local(lat, lon, np.zeros_like(lat))
    flying = (seq >= 1) & (seq <= last_wp) & (t <= track.t_s[-1])
    sx = np.interp(t[flying], track.t_s, track.pos_local_m[:, 0])
    sy = np.interp(t[flying], track.t_s, track.pos_local_m[:, 1])
    sz = np.interp(t[flying], track.t_s, track.pos_local_m[:, 2])
    distance_m = np.hypot(sx - x[flying], sy - y[flying])
    return (float(np.mean(distance_m)), float(np.max(distance_m)), float(np.mean(np.abs(sz - alt[flying]))),
            int(flying.sum()))


def compare_with_log(mission: Mission, rows: list[dict[str, str]], frame: LocalFrame,
                     params: AutopilotParams, **fly_kw) -> tuple[FlightComparison, FlownTrack]:
    """Fly ``mission`` from the arming and compare it with the recorded ``rows``."""
    track = fly_mission(mission, frame, params, record_every=1, **fly_kw)
    recorded = log_arrivals_s(rows)
    ours = {w.seq: w.arrival_t_s for w in track.waypoints}
    errors = {}
    for s in sorted(set(recorded) & set(ours)):
        arrival = ours[s]
        assert arrival is not None, f"seq {s}: reached on SITL's flight, never by the model"
        errors[s] = arrival - recorded[s]
    t0 = float(rows[0]["t_s"])
    t_takeoff = next(float(r["t_s"]) - t0 for r in rows if r["mission_seq"] and int(r["mission_seq"]) > 1)
    ours_takeoff = min(t for seq, t in track.nav_started_t_s.items() if seq > 1)
    mean_m, max_m, alt_m, n = _track_errors(rows, track, frame)
    drift = 0.0
    if len(errors) >= 3:
        ts = np.array([recorded[s] for s in errors])
        drift = float(np.polyfit(ts, np.array(list(errors.values())), 1)[0] * 100.0)
    cmp = FlightComparison(errors, mean_m, max_m, alt_m, ours_takeoff - t_takeoff, n, drift)
    return cmp, track
