"""Fly a mission: execute its items as ArduPlane does and integrate the aircraft (:mod:`uavplan.arduplane.aircraft`).

The runner follows ArduPilot's shape (``ArduPlane/commands_logic.cpp``, ``AP_Mission``): one
*start*/*verify* pair per navigation command, a vehicle step, and a loop that only
dispatches.  When a navigation command completes, the DO items between it and the next
navigation command run (so a ``DO_CHANGE_SPEED`` placed before a waypoint sets the speed of
the leg *into* that waypoint), then the next navigation command starts.

Commands:

* ``NAV_TAKEOFF`` — along the launch heading at full throttle until the item's altitude
  (:mod:`uavplan.arduplane.takeoff`); the next waypoint is then flown without cross-tracking,
  straight from where the takeoff ended.
* ``NAV_WAYPOINT`` — ``set_next_WP``: tracked from the previous waypoint (L1,
  :mod:`uavplan.arduplane.l1`), the target altitude sloped along the leg
  (:func:`uavplan.arduplane.tecs.slope_target_m`); reached inside ArduPlane's turn distance
  ``min(WP_RADIUS, L1) * min(turn, 90)/90`` or past the finish line.
* ``NAV_RETURN_TO_LAUNCH`` — RTL mode: to home at RTL_ALTITUDE at AIRSPEED_CRUISE (every mode change
  forgets DO_CHANGE_SPEED, ``Mode::enter``); the flight ends within WP_LOITER_RAD of home.  ``NAV_LAND`` ends the
  flight at its point.
* ``DO_CHANGE_SPEED`` — speed type 0: a new airspeed, *ignored* outside [AIRSPEED_MIN,
  AIRSPEED_MAX], -2 back to AIRSPEED_CRUISE; type 1 is ArduPlane's minimum ground speed, not
  flown by the model (``Plane::do_change_speed``).

The simulation starts at home, on the ground, at rest, heading ``launch_heading_deg``
(ArduPilot SITL's default is north).

:class:`Flight` is that loop one step at a time — :func:`fly_mission` runs it to the end for the
check, and ``uavplan sim-vehicle`` (:mod:`sim.vehicle`) serves it live over MAVLink, where a
ground station may also change the airspeed (``DO_CHANGE_SPEED``) and the mode: RTL flies home at
RTL_ALTITUDE and *loiters* there (WP_LOITER_RAD, clockwise; :func:`uavplan.arduplane.l1.loiter_accel`)
instead of ending the flight, LOITER / GUIDED circle a point, AUTO resumes the current command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from uavplan.arduplane.aircraft import Aircraft, load_factor
from uavplan.arduplane.l1 import (
    acceptance_radius_m,
    heading_hold_accel,
    l1_lateral_accel,
    loiter_accel,
    passed_finish_line,
    turn_angle_deg,
)
from uavplan.arduplane.mission import MAV_CMD, Mission, MissionItem, is_nav_command
from uavplan.arduplane.tecs import G_M_S2, SpeedLoop, slope_target_m
from uavplan.errors import InputError
from uavplan.frames import WGS84, LocalFrame
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import STILL_AIR, Air

__all__ = ["WaypointEvent", "FlownTrack", "Flight", "fly_mission", "mission_points_local", "SUPPORTED_COMMANDS"]

MAX_RANGE_M = 1_000_000.0
"""Mission items farther than this from the scenario origin are refused (a wrong scenario)."""

SUPPORTED_COMMANDS = {MAV_CMD["NAV_TAKEOFF"], MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_RETURN_TO_LAUNCH"],
                      MAV_CMD["NAV_LAND"], MAV_CMD["DO_CHANGE_SPEED"], MAV_CMD["DO_LAND_START"]}

MissionPoint = tuple[int, MissionItem, Optional[tuple[float, float, float]]]
"""A wire item of a mission: (seq, item, its local position (east, north, up) [m], None for an item without one)."""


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
    closest_t_s: float | None = None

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
    nav_started_t_s: dict[int, float] = field(default_factory=dict)
    clock: str = "mission"     # a recorded track's times: "mission" (0 = service start) or "launch" (0 = launch)
    battery_consumed_mah: Optional[np.ndarray] = None   # a recorded flight's own battery record: charge since arming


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


def mission_points_local(mission: Mission,
                         frame: LocalFrame) -> tuple[tuple[float, float, float], list[MissionPoint]]:
    """(home local position, [(seq, item, local position or None), ...]) of a mission's wire items."""
    wire = mission.wire_items()
    start = 1 if mission.flavour == "ardupilot" else 0
    home = mission.home
    if home is not None and (home.latitude_deg or 0.0) == 0.0 and (home.longitude_deg or 0.0) == 0.0:
        home = None  # ArduPilot's home before a position fix
    if home is None:
        first = next((it for it in wire[start:] if it.positional), None)
        if first is None:
            raise InputError("mission has neither a home position nor a positional item")
        # an unset (None) latitude or longitude reaches numpy as NaN, as it always has (the ignores are unused in
        # the compiling build, which has no numpy: any argument goes)
        lat, lon = first.latitude_deg, first.longitude_deg
        hx, hy, _ = frame.geodetic_to_local(lat, lon, 0.0)  # type: ignore[arg-type, unused-ignore]
        home_local = (float(hx), float(hy), 0.0)
    else:
        lat, lon = home.latitude_deg, home.longitude_deg
        hx, hy, hz = frame.geodetic_to_local(lat, lon, home.altitude_m or 0.0)  # type: ignore[arg-type, unused-ignore]
        home_local = (float(hx), float(hy), float(hz))
    out = []
    for seq in range(start, len(wire)):
        item = wire[seq]
        if item.command not in SUPPORTED_COMMANDS:
            raise InputError(f"mission item {seq}: command {item.command} is not supported by the check "
                             "(NAV_TAKEOFF, NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, DO_CHANGE_SPEED, "
                             "DO_LAND_START)")
        pos: tuple[float, float, float] | None = None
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


class _Stats:
    """Extremes over every step."""

    def __init__(self, p: AutopilotParams) -> None:
        self.params = p
        self.v_min = math.inf
        self.v_max = 0.0
        self.dvdt_max = 0.0
        self.bank_max = 0.0
        self.turn_rate_max = 0.0
        self.climb_max = 0.0
        self.sink_max = 0.0
        self.bank_saturated_s = 0.0

    def update(self, ac: Aircraft, dvdt: float, psidot: float, roll_lim: float, dt_s: float, airborne: bool) -> None:
        v = ac.speed.airspeed_m_s
        if airborne:
            self.v_min = min(self.v_min, v)
        self.v_max = max(self.v_max, v)
        self.dvdt_max = max(self.dvdt_max, abs(dvdt))
        aphi = abs(ac.bank_rad)
        self.bank_max = max(self.bank_max, aphi)
        if aphi >= roll_lim * 0.999:
            self.bank_saturated_s += dt_s
        self.turn_rate_max = max(self.turn_rate_max, abs(psidot))
        self.climb_max = max(self.climb_max, ac.climb_m_s)
        self.sink_max = max(self.sink_max, -ac.climb_m_s)

    def as_dict(self) -> dict[str, float]:
        bank_deg = math.degrees(self.bank_max)
        return {"v_min": self.v_min, "v_max": self.v_max, "dvdt_max": self.dvdt_max, "bank_max_deg": bank_deg,
                "turn_rate_max_deg_s": math.degrees(self.turn_rate_max),
                "load_factor_max": load_factor(self.params, self.bank_max),
                "climb_max": self.climb_max, "sink_max": self.sink_max, "bank_saturated_s": self.bank_saturated_s}


class _Runner:
    """ArduPlane's AUTO mode over one mission: navigation state and the start/verify pairs."""

    def __init__(self, items: list[MissionPoint], home: tuple[float, float, float], params: AutopilotParams,
                 waypoints: dict[int, WaypointEvent], frame: LocalFrame | None = None):
        self.items = items
        self.frame = frame
        self.home = home
        self.params = params
        self.waypoints = waypoints
        self.airspeed_target_m_s = params.AIRSPEED_CRUISE
        self.min_groundspeed_m_s = 0.0
        self.ignored: list[tuple[int, float]] = []
        self.commands: list[tuple[int, float, float]] = []
        self.nav_started: dict[int, float] = {}
        self.index: int | None = None          # index into items of the current NAV command
        self.mode = "none"
        self.prev = self.next = (home[1], home[0], home[2])   # (north, east, up)
        self.crosstrack = False
        self.next_wp_crosstrack = True
        self.turn_deg = 90.0
        self.hold_heading_rad = 0.0
        self.takeoff_alt_m = 0.0
        self.wp: WaypointEvent | None = None
        self.ended = ""
        self.live = False                      # a live vehicle loiters at home after RTL instead of ending
        self.loiter_center: tuple[float, float, float] | None = None

    # -- mission advance (AP_Mission) -------------------------------------------------
    def advance(self, ac: Aircraft, t_s: float, start: int) -> bool:
        """Run the DO items from ``start``, then start the next NAV item; False at the end."""
        j = start
        while j < len(self.items):
            seq, it, pos = self.items[j]
            if is_nav_command(it.command):
                self.index = j
                self.nav_started[seq] = t_s
                self._start_nav(ac, seq, it, pos, j)
                return True
            if it.command == MAV_CMD["DO_CHANGE_SPEED"]:
                self._do_change_speed(seq, it, t_s)
            j += 1
        self.index = None
        return False

    def _do_change_speed(self, seq: int, it: MissionItem, t_s: float) -> None:
        self.change_speed(seq, it.param2 or 0.0, it.param1 or 0.0, t_s)

    def change_speed(self, seq: int, speed: float, speed_type: float, t_s: float) -> bool:
        """``Plane::do_change_speed``: type 0 (airspeed) sets the target airspeed when inside
        [AIRSPEED_MIN, AIRSPEED_MAX] (-2 returns to AIRSPEED_CRUISE), else it is ignored; type 1
        (ground speed) sets ArduPlane's minimum ground speed, which this model does not fly (it
        only binds in a wind near the airspeed).  False when ArduPlane would refuse it."""
        self.commands.append((seq, speed, t_s))
        if speed_type == 1.0:
            self.min_groundspeed_m_s = speed
            return True
        if speed_type != 0.0:
            return False
        if speed == -2.0:
            self.airspeed_target_m_s = self.params.AIRSPEED_CRUISE
            return True
        if speed > 0:
            if self.params.AIRSPEED_MIN <= speed <= self.params.AIRSPEED_MAX:
                self.airspeed_target_m_s = speed
                return True
            self.ignored.append((seq, speed))
        return False

    def loiter_at(self, center: tuple[float, float, float]) -> None:
        """Circle ``center`` (north, east, up) at WP_LOITER_RAD (RTL's end, LOITER, GUIDED)."""
        self.mode = "loiter"
        self.loiter_center = center
        self.wp = None

    def enter_mode(self) -> None:
        """A change of flight mode: ``Mode::enter`` forgets the DO_CHANGE_SPEED of AUTO and GUIDED
        (``new_airspeed_cm = -1``), so the new mode flies AIRSPEED_CRUISE until the next one."""
        self.airspeed_target_m_s = self.params.AIRSPEED_CRUISE

    def return_home(self, here: tuple[float, float, float]) -> None:
        """RTL: to home at RTL_ALTITUDE, at AIRSPEED_CRUISE — a mission's NAV_RETURN_TO_LAUNCH is a change
        to RTL mode (``commands_logic.cpp``: ``set_mode(mode_rtl, ModeReason::MISSION_CMD)``), which
        forgets the mission's last DO_CHANGE_SPEED."""
        self.enter_mode()
        self.mode = "rtl"
        self.prev = here
        self.next = (self.home[1], self.home[0], self.home[2] + self.params.RTL_ALTITUDE)
        self.crosstrack = True
        self.wp = None

    def _next_nav(self, j: int) -> MissionPoint | None:
        for k in range(j + 1, len(self.items)):
            if is_nav_command(self.items[k][1].command):
                return self.items[k]
        return None

    # -- start -------------------------------------------------------------------------
    def _start_nav(self, ac: Aircraft, seq: int, it: MissionItem, pos: tuple[float, float, float] | None,
                   j: int) -> None:
        here = (ac.north_m, ac.east_m, ac.up_m)
        if it.command == MAV_CMD["NAV_TAKEOFF"]:
            assert pos is not None       # mission_points_local gives every NAV_TAKEOFF, NAV_WAYPOINT, NAV_LAND one
            self.mode = "takeoff"
            self.prev = here
            self.takeoff_alt_m = pos[2]
            self.hold_heading_rad = ac.heading_rad
            self.wp = None
            ac.start_takeoff()
        elif it.command in (MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_LAND"]):
            assert pos is not None
            self.mode = "wp" if it.command == MAV_CMD["NAV_WAYPOINT"] else "land"
            self._set_next_wp(here, (pos[1], pos[0], pos[2]))
            self.wp = self.waypoints.get(seq)
            self.turn_deg = self._turn_angle_deg(self._next_nav(j))
        else:  # RTL
            self.return_home(here)

    def _turn_angle_deg(self, nxt: MissionPoint | None) -> float:
        """``Plane::setup_turn_angle``: the course change from this leg to the course from this
        waypoint to the next NAV item's location (``AP_Mission::get_next_ground_course_cd``)."""
        if nxt is None:
            return 90.0  # ArduPlane assumes 90 degrees when it cannot tell the next course
        if nxt[2] is not None and nxt[1].command != MAV_CMD["NAV_TAKEOFF"]:
            return turn_angle_deg(self.prev[0], self.prev[1], self.next[0], self.next[1], nxt[2][1], nxt[2][0])
        if self.frame is None:
            return 90.0
        # an item without a position (RTL) is stored with latitude and longitude 0: ArduPlane takes
        # the bearing to (0, 0) for the next course
        lat, lon, _ = self.frame.local_to_geodetic(self.next[1], self.next[0], 0.0)
        lat_a, lon_a, _ = self.frame.local_to_geodetic(self.prev[1], self.prev[0], 0.0)
        leg_deg, _, _ = WGS84.inv(float(lon_a), float(lat_a), float(lon), float(lat))
        next_deg, _, _ = WGS84.inv(float(lon), float(lat), 0.0, 0.0)
        return float(abs((next_deg - leg_deg + 180.0) % 360.0 - 180.0))

    def _set_next_wp(self, here: tuple[float, float, float], target: tuple[float, float, float]) -> None:
        """``Plane::set_next_WP``: cross-track from the previous target unless told not to."""
        if self.next_wp_crosstrack:
            self.prev = self.next
            self.crosstrack = True
        else:
            self.prev = here
            self.next_wp_crosstrack = True
            self.crosstrack = False
        self.next = target

    # -- guidance ---------------------------------------------------------------------
    def guidance(self, ac: Aircraft, vn: float, ve: float) -> tuple[float, float, float]:
        """(lateral acceleration demand [m/s^2], height target [m], L1 distance [m])."""
        p = self.params
        if self.mode == "takeoff":
            return heading_hold_accel(self.hold_heading_rad, ac.heading_rad, vn, ve, p.NAVL1_PERIOD), ac.up_m, 1.0
        if self.mode == "loiter":
            c = self.loiter_center
            assert c is not None
            radius = max(abs(p.WP_LOITER_RAD), 1.0) * ac.eas2tas(p) ** 2
            a_lat = loiter_accel(ac.north_m, ac.east_m, c[0], c[1], vn, ve, radius, 1, p.NAVL1_PERIOD, p.NAVL1_DAMPING)
            return a_lat, c[2], 1.0
        a = self.prev if self.crosstrack else (ac.north_m, ac.east_m, ac.up_m)
        b = self.next
        a_lat, l1 = l1_lateral_accel(ac.north_m, ac.east_m, a[0], a[1], b[0], b[1], vn, ve, p.NAVL1_PERIOD,
                                     p.NAVL1_DAMPING)
        if self.mode == "rtl":
            return a_lat, b[2], l1
        pa, pb = self.prev, self.next
        abn, abe = pb[0] - pa[0], pb[1] - pa[1]
        ab2 = abn * abn + abe * abe
        frac = ((ac.north_m - pa[0]) * abn + (ac.east_m - pa[1]) * abe) / ab2 if ab2 > 1.0 else 1.0
        return a_lat, slope_target_m(p, pa[2], pb[2], frac), l1

    # -- verify -----------------------------------------------------------------------
    def verify(self, ac: Aircraft, t_s: float, l1_m: float, vn: float, ve: float) -> bool:
        """Whether the current NAV command is complete (ends the flight for RTL and LAND)."""
        if self.mode == "takeoff":
            if ac.up_m - self.home[2] > self.takeoff_alt_m - self.home[2]:
                ac.end_takeoff(self.params)
                self.prev = self.next = (ac.north_m, ac.east_m, ac.up_m)
                self.next_wp_crosstrack = False  # "don't cross-track on completion of takeoff"
                return True
            return False
        if self.mode == "loiter":
            return False
        bn, be = self.next[0], self.next[1]
        d = math.hypot(ac.north_m - bn, ac.east_m - be)
        wp = self.wp
        if wp is not None:
            if d < wp.closest_m:
                wp.closest_m, wp.closest_t_s = d, t_s
        if wp is not None and self.crosstrack:  # a leg flown "direct to" (after a takeoff) has no track to keep
            pa = self.prev
            abn, abe = bn - pa[0], be - pa[1]
            ab = math.hypot(abn, abe)
            if ab > 1.0:
                xt = abs(((ac.north_m - pa[0]) * abe - (ac.east_m - pa[1]) * abn) / ab)
                wp.xtrack_max_m = max(wp.xtrack_max_m, xt)
                wp.xtrack_sq_sum += xt * xt
                wp.samples += 1
        if self.mode == "rtl":
            if d <= max(self.params.WP_LOITER_RAD, 1.0):
                if self.live:
                    self.loiter_at(self.next)
                else:
                    self.ended = "RTL reached home"
            return False
        how = ""
        if d <= acceptance_radius_m(self.params.WP_RADIUS, l1_m, self.turn_deg):
            how = "radius"
        elif passed_finish_line(ac.north_m, ac.east_m, self.prev[0], self.prev[1], bn, be):
            how = "finish line"
        if not how:
            return False
        if wp is not None and self.mode == "wp":
            wp.how = how
            wp.reached_t_s = t_s
            wp.reach_distance_m = d if how == "radius" else 0.0
            wp.reach_groundspeed_m_s = math.hypot(vn, ve)
        if self.mode == "land":
            self.ended = "landed"
        return True


class Flight:
    """One flight of a mission, a step of ``dt_s`` at a time (ArduPlane's AUTO from arming on).

    ``step()`` integrates and runs the current command's verify; when it returns True the
    command is complete and ``complete()`` starts the next one (the caller may stop first).
    ``t_s`` counts from the launch (arming).
    """

    def __init__(self, mission: Mission, frame: LocalFrame, params: AutopilotParams, *,
                 wind_en_m_s: Sequence[float] | np.ndarray | None = None, air: Air | None = None, dt_s: float = 0.02,
                 launch_heading_deg: float = 0.0, live: bool = False):
        home, items = mission_points_local(mission, frame)
        p = self.params = params
        self.frame = frame
        self.home = home
        self.items = items
        self.dt_s = dt_s
        self.air = flight_air(air, wind_en_m_s)
        self.roll_lim = math.radians(p.ROLL_LIMIT_DEG)
        self.roll_rate = math.radians(p.RLL2SRV_RMAX) if p.RLL2SRV_RMAX > 0 else math.inf
        self.waypoints = {seq: WaypointEvent(seq=seq, target_local_m=pos) for seq, it, pos in items
                          if it.command == MAV_CMD["NAV_WAYPOINT"] and pos is not None}   # (each has one)
        self.runner = _Runner(items, home, p, self.waypoints, frame)
        self.runner.live = live
        heading_rad = math.radians(launch_heading_deg)
        first_nav = next(((it, pos) for _, it, pos in items if is_nav_command(it.command)), None)
        in_air = first_nav is not None and first_nav[0].command != MAV_CMD["NAV_TAKEOFF"]
        if in_air and first_nav is not None and first_nav[1] is not None:
            # a mission without a takeoff starts in flight at home, at cruise speed, heading for its first point
            heading_rad = math.atan2(first_nav[1][0] - home[0], first_nav[1][1] - home[1])
        ac = self.ac = Aircraft(north_m=home[1], east_m=home[0], up_m=home[2], datum_amsl_m=frame.alt_amsl_m,
                                speed=SpeedLoop(demand_m_s=0.0, airspeed_m_s=0.0), heading_rad=heading_rad,
                                air=self.air)
        v0 = p.AIRSPEED_CRUISE * ac.eas2tas(p)
        ac.speed = SpeedLoop(demand_m_s=v0, airspeed_m_s=v0 if in_air else 0.0)
        self.stats = _Stats(p)
        self.t_s = 0.0
        self.steps = 0
        self.active = self.runner.advance(ac, 0.0, 0)
        self.ended = "" if self.active else "no navigation item"
        self._l1 = 1.0

    @property
    def current_seq(self) -> int | None:
        """The wire seq of the navigation command in progress (None after the last)."""
        r = self.runner
        return None if r.index is None else r.items[r.index][0]

    def ground_velocity(self) -> tuple[float, float]:
        return self.ac.ground_velocity(*self.ac.wind_en_m_s())

    def step(self) -> bool:
        """Advance by ``dt_s``; True when the current navigation command completed in this step."""
        ac, p, runner = self.ac, self.params, self.runner
        vn, ve = ac.ground_velocity(*ac.wind_en_m_s())
        a_lat, h_target, self._l1 = runner.guidance(ac, vn, ve)
        dvdt, psidot = ac.step(p, bank_demand_rad=math.atan(a_lat / G_M_S2),
                               airspeed_target_m_s=runner.airspeed_target_m_s,
                               height_target_m=h_target, ground_vel=(vn, ve), dt_s=self.dt_s,
                               roll_limit_rad=self.roll_lim, roll_rate_rad_s=self.roll_rate)
        self.t_s += self.dt_s
        self.steps += 1
        self.stats.update(ac, dvdt, psidot, self.roll_lim, self.dt_s, ac.takeoff is None or ac.takeoff.airborne)
        vn, ve = ac.ground_velocity(*ac.wind_en_m_s())
        done = runner.verify(ac, self.t_s, self._l1, vn, ve)
        if runner.ended:
            self.ended = runner.ended
            self.active = False
            return False
        return done

    def complete(self) -> None:
        """Start the next navigation command (after the DO items before it)."""
        ac, p, runner = self.ac, self.params, self.runner
        was_takeoff = runner.mode == "takeoff"
        assert runner.index is not None
        self.active = runner.advance(ac, self.t_s, runner.index + 1)
        if not self.active:
            self.ended = "end of mission"
        if was_takeoff:
            # TECS held its speed demand at the commanded airspeed through the takeoff; the
            # DO_CHANGE_SPEED after it is the demand from here, without a ramp
            ac.speed.demand_m_s = p.clamp_airspeed_m_s(runner.airspeed_target_m_s) * ac.eas2tas(p)

    # -- a ground station's commands (live vehicle) ---------------------------------------
    def here(self) -> tuple[float, float, float]:
        return (self.ac.north_m, self.ac.east_m, self.ac.up_m)

    def change_speed(self, speed_m_s: float, speed_type: float = 0.0) -> bool:
        return self.runner.change_speed(-1, speed_m_s, speed_type, self.t_s)

    def return_to_launch(self) -> None:
        self.runner.return_home(self.here())
        self.active = True

    def loiter(self, center_neu_m: tuple[float, float, float] | None = None) -> None:
        """LOITER or GUIDED (a mode change: AIRSPEED_CRUISE until a DO_CHANGE_SPEED)."""
        self.runner.enter_mode()
        self.runner.loiter_at(center_neu_m or self.here())
        self.active = True

    def replace_items(self, mission: Mission) -> None:
        """A mission uploaded while flying (``AP_Mission``: MISSION_COUNT truncates the stored mission and each item
        is written to storage as it arrives; the navigation command in progress runs on from its copy in memory —
        ``replace_cmd``: "replacing the current active command will have no effect until the command is restarted"
        — and the next advance reads the new items).  The current command, its target and its turn stand; the
        items after it are the new mission's."""
        _, items = mission_points_local(mission, self.frame)
        r = self.runner
        for seq, it, pos in items:
            done = seq in self.waypoints and self.waypoints[seq].arrival_t_s is not None
            if it.command == MAV_CMD["NAV_WAYPOINT"] and pos is not None and not done and seq != self.current_seq:
                self.waypoints[seq] = WaypointEvent(seq=seq, target_local_m=pos)
        if r.index is not None:
            if r.index >= len(items):    # a mission that ends before the command in progress: it is the last
                items = list(items[:r.index]) + [r.items[r.index]]
            else:
                items[r.index] = r.items[r.index]
        r.items = self.items = items

    def resume(self, seq: int | None = None, *, mode_change: bool = True) -> bool:
        """AUTO again: restart the command at ``seq`` (default the current one); False past the end.
        ``mode_change`` False: the vehicle was in AUTO already (MISSION_SET_CURRENT), its speed stands."""
        r = self.runner
        if seq is None:
            j = r.index
        else:
            j = next((k for k, (s, _, _) in enumerate(r.items) if s >= seq), None)
        if j is None:
            return False
        r.next_wp_crosstrack = False      # from where the aircraft is, as ArduPlane re-entering AUTO
        r.next = self.here()
        if mode_change:                   # AUTO again flies AIRSPEED_CRUISE until the mission's next DO_CHANGE_SPEED
            r.enter_mode()
        self.active = r.advance(self.ac, self.t_s, j)
        return self.active


def flight_air(air: Air | None, wind_en_m_s: Sequence[float] | np.ndarray | None = None) -> Air:
    """The air of a flight: ``air`` (default still air), its wind replaced by a constant ``wind_en_m_s``."""
    air = STILL_AIR if air is None else air
    if wind_en_m_s is None:
        return air
    return air.with_constant_wind(float(wind_en_m_s[0]), float(wind_en_m_s[1]), source="constant wind")


def fly_mission(mission: Mission, frame: LocalFrame, params: AutopilotParams, *,
                wind_en_m_s: Sequence[float] | np.ndarray | None = None,
                air: Air | None = None, dt_s: float = 0.02, record_every: int = 5, max_time_s: float = 6 * 3600.0,
                launch_heading_deg: float = 0.0, stop_after_seq: int | None = None) -> FlownTrack:
    """Simulate the mission from launch to the end of RTL (or LAND, or the last item).

    ``stop_after_seq`` ends the flight once that item is complete (e.g. the first service
    waypoint, to time a launch).  The aircraft flies in ``air`` (the wind by altitude and the
    temperature; default still air), or in a constant ``wind_en_m_s`` (east, north) [m/s] with
    ``air``'s temperature.
    """
    flight = Flight(mission, frame, params, wind_en_m_s=wind_en_m_s, air=air, dt_s=dt_s,
                    launch_heading_deg=launch_heading_deg)
    ac, runner = flight.ac, flight.runner
    rec_t, rec_pos, rec_v, rec_phi, rec_psi, rec_hdot, rec_seq = [], [], [], [], [], [], []
    ended = flight.ended or "end of mission"
    while flight.active and flight.t_s < max_time_s:
        done = flight.step()
        cur_seq = flight.current_seq
        if flight.steps % record_every == 0:
            rec_t.append(flight.t_s)
            rec_pos.append((ac.east_m, ac.north_m, ac.up_m))
            rec_v.append(ac.speed.airspeed_m_s)
            rec_phi.append(ac.bank_rad)
            rec_psi.append(ac.heading_rad)
            rec_hdot.append(ac.climb_m_s)
            rec_seq.append(cur_seq)
        if flight.ended:
            ended = flight.ended
            break
        if done:
            if stop_after_seq is not None and cur_seq == stop_after_seq:
                ended = f"stopped after seq {cur_seq}"
                break
            flight.complete()
    else:
        if flight.t_s >= max_time_s:
            ended = f"time limit {max_time_s:g} s"
    home, step, stats, waypoints = flight.home, flight.steps, flight.stats, flight.waypoints
    pos = np.array(rec_pos, dtype=float).reshape(-1, 3)
    return FlownTrack(t_s=np.array(rec_t), pos_local_m=pos, airspeed_m_s=np.array(rec_v),
                      bank_deg=np.degrees(np.array(rec_phi)), heading_deg=np.degrees(np.array(rec_psi)) % 360.0,
                      climb_m_s=np.array(rec_hdot), seq=np.array(rec_seq, dtype=int),
                      waypoints=list(waypoints.values()), ignored_speed_commands=runner.ignored,
                      speed_commands=runner.commands, stats=stats.as_dict(), ended=ended, dt_s=dt_s,
                      home_local_m=home, steps=step, nav_started_t_s=runner.nav_started)
