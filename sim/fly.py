"""Fly a mission: execute its items like ArduPlane and integrate a kinematic fixed-wing model.

State: position (north, east, up; local frame, m), airspeed V, heading psi (from north,
clockwise), bank phi, climb rate; constant wind optional.  Each step (default 0.02 s, 50 Hz):
L1 lateral guidance -> bank demand ``atan(a_lat/g)`` limited to ROLL_LIMIT_DEG -> first-order
roll lag RLL2SRV_TCONST (and RLL_RATE_MAX if set) -> coordinated turn ``psi' = g tan(phi)/V``;
TECS-like speed and height control (:mod:`sim.energy`); explicit Euler integration.

Mission execution follows ArduPlane: the simulation starts at home, on the ground, at
AIRSPEED_CRUISE; ``NAV_TAKEOFF`` climbs wings-level towards the first waypoint until its
altitude; ``DO_CHANGE_SPEED`` takes effect when the NAV item before it completes (AP_Mission
runs the DO items between two NAV items when the second one starts) and is *ignored* outside
[AIRSPEED_MIN, AIRSPEED_MAX], as ArduPlane does; ``NAV_WAYPOINT`` is tracked from the previous
waypoint and reached inside the acceptance radius or past its finish line; altitude slopes
along each leg; ``NAV_RETURN_TO_LAUNCH`` flies home at RTL_ALTITUDE and the flight ends within
WP_LOITER_RAD of home (``NAV_LAND`` ends the flight at its point).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mission_io.frames import LocalFrame
from mission_io.items import MAV_CMD, Mission, MissionItem
from uavplan.errors import InputError

from . import aircraft as ac
from .energy import G_M_S2
from .guidance import acceptance_radius_m, l1_lateral_accel, passed_finish_line, turn_angle_deg
from .params import GuidanceParams

__all__ = ["WaypointEvent", "FlownTrack", "fly_mission", "mission_points_local"]

MAX_RANGE_M = 1_000_000.0
"""Mission items farther than this from the scenario origin are refused (a wrong scenario)."""

_SUPPORTED = {MAV_CMD["NAV_TAKEOFF"], MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_RETURN_TO_LAUNCH"],
              MAV_CMD["NAV_LAND"], MAV_CMD["DO_CHANGE_SPEED"]}


@dataclass
class WaypointEvent:
    """One NAV_WAYPOINT as flown: seq, target (local, m), reach time [s from launch], closest
    horizontal approach [m], cross-track max/RMS on the leg into it [m]."""

    seq: int
    target_local_m: tuple[float, float, float]
    reached_t_s: float | None = None
    closest_m: float = math.inf
    xtrack_max_m: float = 0.0
    xtrack_sq_sum: float = 0.0
    samples: int = 0
    how: str = ""
    reach_distance_m: float = 0.0
    reach_groundspeed_m_s: float = 0.0

    @property
    def arrival_t_s(self) -> float | None:
        """When the UAV would be at the waypoint: the switch time plus the distance left at the
        switch over the ground speed (ArduPlane switches up to the acceptance radius early)."""
        if self.reached_t_s is None:
            return None
        return self.reached_t_s + self.reach_distance_m / max(self.reach_groundspeed_m_s, 1.0)

    @property
    def xtrack_rms_m(self) -> float:
        return math.sqrt(self.xtrack_sq_sum / self.samples) if self.samples else 0.0


@dataclass
class FlownTrack:
    """Samples every ``record_every`` steps (arrays) and statistics over every step."""

    t_s: np.ndarray
    pos_local_m: np.ndarray          # (N, 3) east, north, up
    airspeed_m_s: np.ndarray
    bank_deg: np.ndarray
    heading_deg: np.ndarray
    climb_m_s: np.ndarray
    seq: np.ndarray
    waypoints: list[WaypointEvent]
    ignored_speed_commands: list[tuple[int, float]]
    speed_commands: list[tuple[int, float, float]]   # (seq, commanded, t_s)
    stats: dict[str, float]
    ended: str
    dt_s: float
    home_local_m: tuple[float, float, float]
    steps: int = 0
    notes: list[str] = field(default_factory=list)


def _item_local(item: MissionItem, frame: LocalFrame, home_z_m: float, seq: int) -> tuple[float, float, float]:
    if item.latitude_deg is None or item.longitude_deg is None:
        raise InputError(f"mission item {seq}: command {item.command} has no position")
    x, y, _ = frame.geodetic_to_local(item.latitude_deg, item.longitude_deg, 0.0)
    alt = item.altitude_m or 0.0
    if item.frame in (3, 6):
        z = home_z_m + alt
    elif item.frame in (0, 5):
        z = alt - frame.alt_amsl_m
    else:
        raise InputError(f"mission item {seq}: frame {item.frame} is not supported by the check "
                         "(use altitudes relative to home or AMSL)")
    return float(x), float(y), float(z)


def mission_points_local(mission: Mission, frame: LocalFrame) -> tuple[tuple[float, float, float], list]:
    """(home local position, [(seq, item, local position or None), ...]) of a mission's wire items."""
    wire = mission.wire_items()
    start = 1 if mission.autopilot == "ardupilot" else 0
    home = mission.home
    if home is not None and (home.latitude_deg or 0.0) == 0.0 and (home.longitude_deg or 0.0) == 0.0:
        home = None  # ArduPilot's home before a position fix
    if home is None:
        first = next((it for it in wire[start:] if it.positional), None)
        if first is None:
            raise InputError("mission has neither a home position nor a positional item")
        hx, hy, _ = frame.geodetic_to_local(first.latitude_deg, first.longitude_deg, 0.0)
        home_local = (float(hx), float(hy), 0.0)
    else:
        hx, hy, hz = frame.geodetic_to_local(home.latitude_deg, home.longitude_deg, home.altitude_m or 0.0)
        home_local = (float(hx), float(hy), float(hz))
    out = []
    for seq in range(start, len(wire)):
        item = wire[seq]
        if item.command not in _SUPPORTED:
            raise InputError(f"mission item {seq}: command {item.command} is not supported by the check "
                             "(NAV_TAKEOFF, NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, DO_CHANGE_SPEED)")
        pos = None
        if item.command in (MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_LAND"], MAV_CMD["NAV_TAKEOFF"]):
            if item.command == MAV_CMD["NAV_TAKEOFF"] and not item.latitude_deg and not item.longitude_deg:
                item = replace(item, latitude_deg=mission.home.latitude_deg if mission.home else 0.0,
                               longitude_deg=mission.home.longitude_deg if mission.home else 0.0)
            pos = _item_local(item, frame, home_local[2], seq)
            far = math.hypot(pos[0], pos[1])
            if far > MAX_RANGE_M:
                raise InputError(f"mission item {seq} is {far / 1000:.0f} km from the scenario's origin "
                                 f"({frame.lat_deg:.4f}, {frame.lon_deg:.4f}): is this the scenario the mission "
                                 "was planned for?")
        out.append((seq, item, pos))
    return home_local, out


def fly_mission(mission: Mission, frame: LocalFrame, params: GuidanceParams, *, wind_en_m_s=(0.0, 0.0),
                dt_s: float = 0.02, record_every: int = 5, max_time_s: float = 6 * 3600.0) -> FlownTrack:
    """Simulate the mission from launch to the end of RTL (or LAND, or the last item)."""
    home, items = mission_points_local(mission, frame)
    p = params
    wind_e, wind_n = float(wind_en_m_s[0]), float(wind_en_m_s[1])
    roll_lim = math.radians(p.ROLL_LIMIT_DEG)
    roll_rate = math.radians(p.RLL_RATE_MAX) if p.RLL_RATE_MAX > 0 else math.inf

    nav = [(k, it, pos) for k, (seq, it, pos) in enumerate(items) if it.command < 100]
    waypoints: dict[int, WaypointEvent] = {}
    for seq, it, pos in items:
        if it.command == MAV_CMD["NAV_WAYPOINT"]:
            waypoints[seq] = WaypointEvent(seq=seq, target_local_m=pos)

    # State: north, east, up, airspeed, heading, bank, climb
    e, n, h = home
    v = p.AIRSPEED_CRUISE
    v_dem = p.AIRSPEED_CRUISE
    first_target = next((pos for _, it, pos in nav if pos is not None and it.command != MAV_CMD["NAV_TAKEOFF"]), None)
    psi = math.atan2(first_target[0] - e, first_target[1] - n) if first_target else 0.0
    phi = 0.0
    hdot = 0.0
    t = 0.0

    rec_t, rec_pos, rec_v, rec_phi, rec_psi, rec_hdot, rec_seq = [], [], [], [], [], [], []
    stats = {"v_min": math.inf, "v_max": 0.0, "dvdt_max": 0.0, "bank_max_deg": 0.0, "turn_rate_max_deg_s": 0.0,
             "load_factor_max": 1.0, "climb_max": 0.0, "sink_max": 0.0, "bank_saturated_s": 0.0}
    ignored: list[tuple[int, float]] = []
    commands: list[tuple[int, float, float]] = []

    # Leg state
    mode = "start"
    a_n = a_e = a_h = b_n = b_e = b_h = 0.0
    cur_seq = items[0][0] if items else 0
    turn = 90.0
    wp: WaypointEvent | None = None
    ended = "end of mission"
    step = 0
    rtl_alt = home[2] + p.RTL_ALTITUDE

    def next_nav_after(idx: int):
        for j in range(idx + 1, len(items)):
            if items[j][1].command < 100:
                return items[j]
        return None

    def start_next(idx: int):
        """Run DO items from idx, then start the NAV item found; returns its index or None."""
        nonlocal v_dem, mode, a_n, a_e, a_h, b_n, b_e, b_h, cur_seq, turn, wp
        j = idx
        while j < len(items):
            seq, it, pos = items[j]
            if it.command == MAV_CMD["DO_CHANGE_SPEED"]:
                speed = it.param2 or 0.0
                commands.append((seq, speed, t))
                if speed > 0 and (it.param1 or 0.0) in (0.0, 1.0):
                    if p.AIRSPEED_MIN <= speed <= p.AIRSPEED_MAX:
                        v_dem = speed
                    else:
                        ignored.append((seq, speed))
                j += 1
                continue
            cur_seq = seq
            a_n, a_e, a_h = n, e, h
            if wp is not None and wp.reached_t_s is not None:
                a_e, a_n, a_h = wp.target_local_m  # ArduPlane tracks from the previous waypoint
            if it.command == MAV_CMD["NAV_TAKEOFF"]:
                mode = "takeoff"
                b_e, b_n, b_h = pos
            elif it.command in (MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_LAND"]):
                mode = "wp" if it.command == MAV_CMD["NAV_WAYPOINT"] else "land"
                b_e, b_n, b_h = pos
                wp = waypoints.get(seq)
                nxt = next_nav_after(j)
                if nxt is not None and nxt[2] is not None and nxt[1].command != MAV_CMD["NAV_TAKEOFF"]:
                    turn = turn_angle_deg(a_n, a_e, b_n, b_e, nxt[2][1], nxt[2][0])
                elif nxt is not None and nxt[1].command == MAV_CMD["NAV_RETURN_TO_LAUNCH"]:
                    turn = turn_angle_deg(a_n, a_e, b_n, b_e, home[1], home[0])
                else:
                    turn = 90.0
            else:  # RTL
                mode = "rtl"
                b_e, b_n, b_h = home[0], home[1], rtl_alt
            return j
        return None

    k_item = start_next(0)
    if k_item is None:
        ended = "no navigation item"
    s = [n, e, h, v, psi, phi, hdot]
    while k_item is not None and t < max_time_s:
        vn, ve = ac.ground_velocity(s, wind_n, wind_e)
        if mode == "takeoff":
            a_lat = 0.0
            h_dem, ff = b_h, 0.0
            l1 = 1.0
        else:
            a_lat, l1 = l1_lateral_accel(n, e, a_n, a_e, b_n, b_e, vn, ve, p.NAVL1_PERIOD, p.NAVL1_DAMPING)
            abn, abe = b_n - a_n, b_e - a_e
            ab2 = abn * abn + abe * abe
            if ab2 > 1.0:
                frac = ((n - a_n) * abn + (e - a_e) * abe) / ab2
                frac = 0.0 if frac < 0.0 else (1.0 if frac > 1.0 else frac)
                ab = math.sqrt(ab2)
                h_dem = a_h + frac * (b_h - a_h)
                ff = (b_h - a_h) / ab * ((vn * abn + ve * abe) / ab) if 0.0 < frac < 1.0 else 0.0
            else:
                h_dem, ff = b_h, 0.0
        dvdt, psidot = ac.step(s, p, bank_demand_rad=math.atan(a_lat / G_M_S2), v_demand_m_s=v_dem,
                               h_demand_m=h_dem, climb_ff_m_s=ff, max_climb=mode == "takeoff", vn=vn, ve=ve,
                               dt_s=dt_s, roll_limit_rad=roll_lim, roll_rate_rad_s=roll_rate)
        n, e, h, v, phi, hdot = s[0], s[1], s[2], s[3], s[5], s[6]
        t += dt_s
        step += 1

        # Statistics on every step
        if v < stats["v_min"]:
            stats["v_min"] = v
        if v > stats["v_max"]:
            stats["v_max"] = v
        adv = abs(dvdt)
        if adv > stats["dvdt_max"]:
            stats["dvdt_max"] = adv
        aphi = abs(phi)
        if aphi > stats["bank_max_deg"]:
            stats["bank_max_deg"] = aphi
        if aphi >= roll_lim * 0.999:
            stats["bank_saturated_s"] += dt_s
        apsi = abs(psidot)
        if apsi > stats["turn_rate_max_deg_s"]:
            stats["turn_rate_max_deg_s"] = apsi
        if hdot > stats["climb_max"]:
            stats["climb_max"] = hdot
        if -hdot > stats["sink_max"]:
            stats["sink_max"] = -hdot

        if step % record_every == 0:
            rec_t.append(t)
            rec_pos.append((e, n, h))
            rec_v.append(v)
            rec_phi.append(phi)
            rec_psi.append(s[4])
            rec_hdot.append(hdot)
            rec_seq.append(cur_seq)

        # Item completion
        done = False
        if mode == "takeoff":
            done = h >= b_h
        else:
            d = math.hypot(n - b_n, e - b_e)
            if wp is not None:
                if d < wp.closest_m:
                    wp.closest_m = d
                abn, abe = b_n - a_n, b_e - a_e
                ab = math.hypot(abn, abe)
                if ab > 1.0:
                    xt = abs(((n - a_n) * abe - (e - a_e) * abn) / ab)
                    if xt > wp.xtrack_max_m:
                        wp.xtrack_max_m = xt
                    wp.xtrack_sq_sum += xt * xt
                    wp.samples += 1
            if mode == "rtl":
                if d <= max(p.WP_LOITER_RAD, 1.0):
                    ended = "RTL reached home"
                    k_item = None
                    break
            elif d <= acceptance_radius_m(p.WP_RADIUS, l1, turn):
                done = True
                if wp is not None:
                    wp.how = "radius"
            elif passed_finish_line(n, e, a_n, a_e, b_n, b_e):
                done = True
                if wp is not None:
                    wp.how = "finish line"
        if done:
            if wp is not None and mode == "wp":
                wp.reached_t_s = t
                wp.reach_distance_m = math.hypot(n - b_n, e - b_e) if wp.how == "radius" else 0.0
                wp.reach_groundspeed_m_s = math.hypot(vn, ve)
            if mode == "land":
                ended = "landed"
                k_item = None
                break
            k_item = start_next(k_item + 1)
            if k_item is None:
                ended = "end of mission"
    else:
        if t >= max_time_s:
            ended = f"time limit {max_time_s:g} s"

    for key in ("bank_max_deg", "turn_rate_max_deg_s"):
        stats[key] = math.degrees(stats[key])
    stats["load_factor_max"] = 1.0 / math.cos(math.radians(stats["bank_max_deg"]))
    pos = np.array(rec_pos, dtype=float).reshape(-1, 3)
    return FlownTrack(t_s=np.array(rec_t), pos_local_m=pos, airspeed_m_s=np.array(rec_v),
                      bank_deg=np.degrees(np.array(rec_phi)), heading_deg=np.degrees(np.array(rec_psi)) % 360.0,
                      climb_m_s=np.array(rec_hdot), seq=np.array(rec_seq, dtype=int),
                      waypoints=list(waypoints.values()), ignored_speed_commands=ignored, speed_commands=commands,
                      stats=stats, ended=ended, dt_s=dt_s, home_local_m=home, steps=step)
