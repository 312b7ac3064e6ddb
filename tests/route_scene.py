"""A ship that keeps to its voyage plan: its RTZ route, its AIS history before the service, its true track.

The ship sails north, turns to port through ``turn_deg`` at a waypoint with ``radius_nm`` and slows from
``speed1_m_s`` to ``speed2_m_s`` there, ``late_s`` behind its schedule.  The true track is integrated here in a
local azimuthal-equidistant plane (pyproj ``aeqd``: straight lines and a circle, a ship's kinematics), not by
uavplan's route code; the RTZ file states the same voyage as an ECDIS would: three waypoints, the turn's radius,
loxodrome legs and a calculated schedule with ETD and ETAs.  ``write_scene`` writes the route, ``history.csv``
(the AIS reports up to the service's start), ``truth.csv`` (the reports through the service) and the scenarios
``route.toml`` (route + AIS), ``ais.toml`` (AIS only: dead reckoning) and ``truth.toml`` (the true track).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from pyproj import Proj

ORIGIN = (36.0, 120.9)
MMSI = 413000111
T0 = datetime(2026, 6, 1, 11, 50, tzinfo=timezone.utc).timestamp()      # the route's ETD at its first waypoint
START = T0 + 600.0                                                        # the service's first slot


@dataclass(frozen=True)
class Voyage:
    turn_deg: float = 80.0           # to port
    radius_nm: float = 0.25
    speed1_m_s: float = 6.0
    speed2_m_s: float = 3.0
    late_s: float = 90.0
    turn_after_start_s: float = 240.0   # the wheel-over, counted from the service's start (the true ship's)
    start_xy_m: tuple = (3000.0, -5200.0)

    def legs(self):
        """(wp1, wp2, wp3) local [m], tangent length [m]."""
        r = self.radius_nm * 1852.0
        tangent = r * math.tan(math.radians(self.turn_deg) / 2)
        wheel_over = (START - T0 - self.late_s + self.turn_after_start_s) * self.speed1_m_s
        x0, y0 = self.start_xy_m
        wp2 = (x0, y0 + wheel_over + tangent)
        course2 = math.radians(-self.turn_deg)                      # from north, clockwise
        leg2 = 6000.0
        wp3 = (wp2[0] + leg2 * math.sin(course2), wp2[1] + leg2 * math.cos(course2))
        return (x0, y0), wp2, wp3, tangent

    def true_xy(self, t_unix_s):
        """The ship's local position at the given times (before its late departure: at the first waypoint)."""
        (x0, y0), wp2, _, tangent = self.legs()
        r = self.radius_nm * 1852.0
        arc = r * math.radians(self.turn_deg)
        s1 = wp2[1] - tangent - y0                                  # the straight of leg 1
        out = []
        for t in np.atleast_1d(t_unix_s):
            tau = max(t - T0 - self.late_s, 0.0)
            s = tau * self.speed1_m_s
            if s > s1 + arc / 2:                                    # slowed at the turn's middle (the waypoint)
                s = s1 + arc / 2 + (tau - (s1 + arc / 2) / self.speed1_m_s) * self.speed2_m_s
            if s <= s1:
                out.append((x0, y0 + s))
            elif s <= s1 + arc:
                th = (s - s1) / r                                   # port turn about the centre left of leg 1
                cx, cy = x0 - r, y0 + s1
                out.append((cx + r * math.cos(th), cy + r * math.sin(th)))
            else:
                c2 = math.radians(-self.turn_deg)
                ex, ey = wp2[0] + tangent * math.sin(c2), wp2[1] + tangent * math.cos(c2)
                d = s - s1 - arc
                out.append((ex + d * math.sin(c2), ey + d * math.cos(c2)))
        return np.array(out)

    def schedule(self):
        """(ETD wp1, ETA wp2, ETA wp3) of the plan (the ship on time), UNIX s."""
        _, wp2, wp3, tangent = self.legs()
        (x0, y0) = self.start_xy_m
        r = self.radius_nm * 1852.0
        s1 = wp2[1] - tangent - y0
        half_arc = r * math.radians(self.turn_deg) / 2
        eta2 = T0 + (s1 + half_arc) / self.speed1_m_s
        leg2 = math.hypot(wp3[0] - wp2[0], wp3[1] - wp2[1])
        eta3 = eta2 + (half_arc + leg2 - tangent) / self.speed2_m_s
        return T0, eta2, eta3


def _proj():
    return Proj(proj="aeqd", lat_0=ORIGIN[0], lon_0=ORIGIN[1], ellps="WGS84")


def _iso(t):
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def rtz_text(v: Voyage, name: str) -> str:
    p = _proj()
    wps = v.legs()[:3]
    lonlat = [p(x, y, inverse=True) for x, y in wps]
    etd, eta2, eta3 = v.schedule()
    rows = []
    for k, ((lon, lat), radius) in enumerate(zip(lonlat, (0.1, v.radius_nm, 0.1))):
        leg = '' if k == 0 else '\n      <leg geometryType="Loxodrome" speedMin="4" speedMax="14"/>'
        rows.append(f'    <waypoint id="{k + 1}" revision="0" name="WP{k + 1}" radius="{radius}">\n'
                    f'      <position lat="{lat:.7f}" lon="{lon:.7f}"/>{leg}\n    </waypoint>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<route xmlns="http://www.cirm.org/RTZ/1/2" version="1.2">\n'
            f'  <routeInfo routeName="{name}" vesselName="TEST VESSEL" vesselMMSI="{MMSI}"/>\n  <waypoints>\n'
            + "\n".join(rows) + '\n  </waypoints>\n  <schedules>\n    <schedule id="1" name="Plan">\n'
            f'      <calculated>\n        <scheduleElement waypointId="1" etd="{_iso(etd)}"/>\n'
            f'        <scheduleElement waypointId="2" eta="{_iso_ms(eta2)}"/>\n'
            f'        <scheduleElement waypointId="3" eta="{_iso_ms(eta3)}"/>\n      </calculated>\n'
            '    </schedule>\n  </schedules>\n</route>\n')


def _iso_ms(t: float) -> str:
    """ISO time to the millisecond (RTZ's xsd:dateTime takes fractions)."""
    text = datetime.fromtimestamp(round(t, 3), tz=timezone.utc).isoformat(timespec="milliseconds")
    return text.replace("+00:00", "Z")


def ais_csv(v: Voyage, t_end: float) -> str:
    p = _proj()
    t = np.arange(T0 + v.late_s, t_end + 1e-6, 10.0)
    xy = v.true_xy(t)
    lon, lat = p(xy[:, 0], xy[:, 1], inverse=True)
    lines = ["MMSI,BaseDateTime,LAT,LON,SOG,COG,Heading,VesselName,Status"]
    for k, tk in enumerate(t):
        a, b = xy[max(k - 1, 0)], xy[min(k + 1, len(t) - 1)]
        dt = t[min(k + 1, len(t) - 1)] - t[max(k - 1, 0)]
        sog_kn = math.hypot(*(b - a)) / dt * 3600 / 1852
        cog = math.degrees(math.atan2(b[0] - a[0], b[1] - a[1])) % 360
        lines.append(f"{MMSI},{_iso(tk)[:-1]},{lat[k]:.6f},{lon[k]:.6f},{sog_kn:.1f},{cog:.1f},{round(cog)},,0")
    return "\n".join(lines) + "\n"


SCENE = """# A ship that keeps to its voyage plan ({what}): it turns {turn:g} deg to port and slows
# from {v1:g} to {v2:g} m/s {turn_at:g} s into the service, {late:g} s behind its schedule.
[origin]
lat_deg = {lat0}
lon_deg = {lon0}
alt_amsl_m = 0.0

[tbs]
position_m = [0.0, 0.0, 30.0]
tx_power_dbm = 30.0
antenna_gain_dbi = 12.0

[uav]
antenna_gain_dbi = 8.0
max_tx_power_dbm = 27.0
energy_budget_j = 200.0
speed_min_m_s = 14.0
speed_max_m_s = 26.0
accel_max_m_s2 = 1.0
altitude_min_m = 120.0
altitude_max_m = 400.0

[ship]
antenna_gain_dbi = 8.0
antenna_height_m = 5.0
mmsi = {mmsi}
extrapolate_max_s = 900.0
{ship}

[satellite_users]
antenna_gain_dbi = 30.0
pattern = "alternating"
offset_m = 1500.0

[channel]
pathloss_db_at_ref = 116.7
ref_distance_m = 2600.0
pathloss_exponent = 1.5
shadowing_std_db = 0.0
noise_dbm = -107.0
rician_k = 10.0
interference_limit_dbm = -60.0
carrier_hz = 5.0e9
bandwidth_hz = 5.0e6

[time]
start_utc = "{start}"
slots = {slots}
slot_s = 15.0

[flight]
model = "autopilot"
params_file = "{params}"
launch_heading_deg = 0.0
"""


def write_scene(out: Path, v: Voyage, *, params_file: str, slots: int = 40, name: str = "turn_and_slow") -> dict:
    """The route, the AIS files and the three scenarios in ``out``; their paths by name."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.rtz").write_text(rtz_text(v, name))
    (out / "history.csv").write_text(ais_csv(v, START))
    (out / "truth.csv").write_text(ais_csv(v, START + slots * 15.0 + 120.0))
    common = dict(turn=v.turn_deg, v1=v.speed1_m_s, v2=v.speed2_m_s, turn_at=v.turn_after_start_s, late=v.late_s,
                  lat0=ORIGIN[0], lon0=ORIGIN[1], mmsi=MMSI, start=_iso(START), slots=slots, params=params_file)
    paths = {}
    for key, what, ship in (("route", "planned from its RTZ route and its AIS",
                             f'ais = "history.csv"\nroute = "{name}.rtz"'),
                            ("ais", "planned from its AIS history alone", 'ais = "history.csv"'),
                            ("truth", "its true track", 'ais = "truth.csv"')):
        paths[key] = out / f"{key}.toml"
        paths[key].write_text(SCENE.format(what=what, ship=ship, **common))
    return paths
