"""Optimised plan -> flyable mission: waypoints, speed commands, takeoff, transit, RTL.

Item sequence of an ``autopilot``-model plan (QGC numbering; ArduPilot adds its home at wire
seq 0): ``NAV_TAKEOFF``; ``DO_CHANGE_SPEED`` to the transit speed; a lead-in ``NAV_WAYPOINT`` on
the first leg's line, far enough back to settle the track and the speed; ``DO_CHANGE_SPEED`` to
the first leg's speed; the T + 1 timed waypoints ``c_0 .. c_T`` (``c_0`` reached when service
starts, t = 0), each leg's ``DO_CHANGE_SPEED`` before its end waypoint being the equivalent
airspeed that keeps the arrivals on time under TECS's speed loop (:func:`uavplan.arduplane.timing.leg_speed_commands`,
then re-timed on the flight model's flight of the whole mission); a lead-out waypoint on the last leg's line;
``NAV_RETURN_TO_LAUNCH`` (RTL mode, flown at AIRSPEED_CRUISE), or ``DO_CHANGE_SPEED`` to the return speed (the
transit's, faster into a headwind) and the landing sequence.

Item sequence of a ``paper``-model plan: ``NAV_TAKEOFF``; ``DO_CHANGE_SPEED`` to the transit
speed, ``NAV_WAYPOINT`` at the first slot position (t = 0); per further slot the leg's average
airspeed — the 3-D chord between the exported waypoints (geodesic on WGS84 plus the height
change) over the slot time — then the slot's ``NAV_WAYPOINT``; ``NAV_RETURN_TO_LAUNCH``.

Both launch ``launch_lead_s`` before service starts: the simulator's flight of the mission's
takeoff and transit (:func:`uavplan.arduplane.timing.time_to_waypoint_s`), the same the check reads back.

Speed commands are checked against the vehicle profile: ArduPlane silently ignores a
``DO_CHANGE_SPEED`` outside [AIRSPEED_MIN, AIRSPEED_MAX], so an out-of-range leg is refused
(or, with ``speed_policy="clamp"``, clamped and reported with the timing error it causes).

Optional waypoint reduction keeps a slot waypoint only where dropping it would move the
UAV's *timed* position (constant speed along the simplified legs) more than
``reduce_tolerance_m`` from the plan at any slot time — a synchronous-distance
Douglas-Peucker, so both the cross-track and the timing error are bounded by the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from mission_io.airspace import qgc_geofence, qgc_rally_points
from uavplan.arduplane.envelope import command_band_m_s, default_timing_margin_s
from uavplan.arduplane.flight import FlownTrack
from uavplan.arduplane.mission import MAV_CMD, MAV_FRAME, Mission, MissionItem, home_item
from uavplan.arduplane.retime import (
    TIMING_TOLERANCE_S,
    change_speed_item,
    leg_lengths_m,
    leg_winds_along_cross_m_s,
    retime_on_the_flight,
    return_speed_eas_m_s,
)
from uavplan.arduplane.tecs import eas2tas, reading_of_tas_m_s, tas_of_command_m_s, transit_climb_m
from uavplan.arduplane.timing import (
    ground_speed_m_s,
    lead_in_length_m,
    leg_speed_commands,
    settled_tas_m_s,
    time_to_waypoint_s,
)
from uavplan.errors import MissionValidationError
from uavplan.frames import WGS84, LocalFrame, flat_earth_report
from uavplan.model import airspace as air
from uavplan.model.vehicle import params_for
from uavplan.model.weather import Air
from uavplan.optimise.fence import fence_of
from uavplan.optimise.result import PlanResult
from uavplan.units import lin_to_db, w_to_dbm

__all__ = ["VehicleProfile", "ExportedMission", "ScheduleRow", "build_mission", "reduce_waypoints",
           "leg_lengths_m", "ALTITUDE_MODES", "MAX_ITEMS_WARN"]

ALTITUDE_MODES = ("relative", "amsl")
SPEED_ROUNDING_M_S = 0.05
"""Leg speeds this close outside the airspeed range are set to the limit instead of refused."""
MAX_ITEMS_WARN = 700
"""Above this many items some autopilots run out of mission storage (ArduPilot on 16 kB boards)."""


@dataclass(frozen=True, kw_only=True)
class VehicleProfile:
    """What the exporter needs to know about the aircraft.

    airspeed_min_m_s, airspeed_max_m_s : float — ArduPlane AIRSPEED_MIN/MAX: commands outside are ignored
    transit_speed_m_s : float — airspeed from takeoff to the first slot position
    takeoff_alt_m : float — NAV_TAKEOFF height above home [m]
    takeoff_pitch_deg : float — NAV_TAKEOFF param1, minimum pitch [deg]
    speed_lead_s : float — the autopilot's speed-loop time constant to compensate (ArduPlane:
        about TECS_TIME_CONST, 5 s); 0 = command the leg-average speeds themselves
    return_speed_m_s : float | None — with ``[launch] recovery = "rtl"``: fly home in AUTO at this airspeed (a
        DO_CHANGE_SPEED and a NAV_WAYPOINT above home at RTL_ALTITUDE) before the NAV_RETURN_TO_LAUNCH, instead
        of RTL's AIRSPEED_CRUISE all the way (the battery's economy, uavplan/app/battery_fit.py); None: RTL
    """

    airspeed_min_m_s: float
    airspeed_max_m_s: float
    transit_speed_m_s: float
    takeoff_alt_m: float = 100.0
    takeoff_pitch_deg: float = 15.0
    speed_lead_s: float = 0.0
    return_speed_m_s: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed_lead_s) and self.speed_lead_s >= 0):
            raise MissionValidationError(f"vehicle profile: speed_lead_s = {self.speed_lead_s!r} must be >= 0")
        for name in ("airspeed_min_m_s", "airspeed_max_m_s", "transit_speed_m_s", "takeoff_alt_m"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise MissionValidationError(f"vehicle profile: {name} = {v!r} must be a positive number")
        if self.airspeed_min_m_s >= self.airspeed_max_m_s:
            raise MissionValidationError(
                f"vehicle profile: airspeed_min_m_s = {self.airspeed_min_m_s} must be below "
                f"airspeed_max_m_s = {self.airspeed_max_m_s}")
        for name in ("transit_speed_m_s", "return_speed_m_s"):
            v = getattr(self, name)
            if v is not None and not self.airspeed_min_m_s <= v <= self.airspeed_max_m_s:
                raise MissionValidationError(
                    f"vehicle profile: {name} = {v} is outside "
                    f"[{self.airspeed_min_m_s}, {self.airspeed_max_m_s}]: ArduPlane would ignore it")

    @classmethod
    def from_plan(cls, plan: PlanResult, **overrides) -> "VehicleProfile":
        """Profile from the scenario's speed limits; transit at the middle of the range."""
        uav = plan.scenario.uav
        overrides = {k: v for k, v in overrides.items() if v is not None}
        lo = overrides.get("airspeed_min_m_s", uav.speed_min_m_s)
        hi = overrides.get("airspeed_max_m_s", uav.speed_max_m_s)
        kw = {"airspeed_min_m_s": lo, "airspeed_max_m_s": hi, "transit_speed_m_s": 0.5 * (lo + hi)}
        kw.update(overrides)
        return cls(**kw)


APPROACH_DISTANCE_M = 2000.0
APPROACH_HEIGHT_M = 100.0


def recovery_items(sc, frame: LocalFrame, home_geo, last_geo, altitude_mode: str, *,
                   home_first_alt_m: float | None = None) -> list[MissionItem]:
    """After the service: ``NAV_RETURN_TO_LAUNCH`` (``[launch] recovery = "rtl"``; with ``home_first_alt_m``, a
    NAV_WAYPOINT above home at that height first, flown in AUTO at the last commanded airspeed), or a landing
    sequence at the launch site (``"land"``): DO_LAND_START (the marker ArduPlane's RTL / DO_LAND_START jumps
    to), an approach waypoint 2 km out on the line from the last waypoint at 100 m above home, and
    NAV_LAND at the site, so the final approach comes straight in from the service area."""
    home_lat, home_lon, home_amsl = home_geo
    if sc.launch.recovery == "rtl":
        rtl = [MissionItem(command=MAV_CMD["NAV_RETURN_TO_LAUNCH"], frame=MAV_FRAME["MISSION"])]
        if home_first_alt_m is None:
            return rtl
        f_home, alt_home = _alt_field(home_amsl + home_first_alt_m, home_amsl, altitude_mode)
        return [MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=f_home, param4=0.0, latitude_deg=home_lat,
                            longitude_deg=home_lon, altitude_m=alt_home)] + rtl
    hx, hy, hz = frame.geodetic_to_local(home_lat, home_lon, home_amsl)
    lx, ly, _ = frame.geodetic_to_local(float(last_geo[0]), float(last_geo[1]), float(last_geo[2]))
    d = np.array([float(lx) - float(hx), float(ly) - float(hy)])
    u = d / max(float(np.linalg.norm(d)), 1.0)
    a_lat, a_lon, _ = (float(v) for v in frame.local_to_geodetic(float(hx) + APPROACH_DISTANCE_M * u[0],
                                                                 float(hy) + APPROACH_DISTANCE_M * u[1], float(hz)))
    f_app, alt_app = _alt_field(home_amsl + APPROACH_HEIGHT_M, home_amsl, altitude_mode)
    f_land, alt_land = _alt_field(home_amsl, home_amsl, altitude_mode)
    return [MissionItem(command=MAV_CMD["DO_LAND_START"], frame=MAV_FRAME["GLOBAL"], latitude_deg=home_lat,
                        longitude_deg=home_lon, altitude_m=0.0),
            MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=f_app, param4=0.0, latitude_deg=a_lat,
                        longitude_deg=a_lon, altitude_m=alt_app),
            MissionItem(command=MAV_CMD["NAV_LAND"], frame=f_land, latitude_deg=home_lat, longitude_deg=home_lon,
                        altitude_m=alt_land)]


def _takeoff_alt_m(params, profile: VehicleProfile, home_geo, lead_geo, transit_eas: float, air: Air,
                   warnings: list[str]) -> float:
    """NAV_TAKEOFF's height: TECS climbs the transit at no more than TECS_CLMB_MAX; when the transit is too short for
    the climb, the full-throttle takeoff climbs the rest."""
    home_lat, home_lon, home_amsl = home_geo
    _, _, transit_h_m = WGS84.inv(home_lon, home_lat, float(lead_geo[1]), float(lead_geo[0]))
    transit_tas = settled_tas_m_s(params, transit_eas, float(lead_geo[2]), air)
    if not air.calm:   # the climb takes as long as the transit over the ground, in the wind at the service altitude
        w_along, w_cross = leg_winds_along_cross_m_s(np.array([[home_lat, home_lon, float(lead_geo[2])], lead_geo]),
                                                     air)
        assert w_along is not None and w_cross is not None      # (the air is not calm)
        transit_tas = max(ground_speed_m_s(transit_tas, float(w_along[0]), float(w_cross[0])), 1.0)
    climbable_m = transit_climb_m(params, float(transit_h_m), transit_tas)
    service_h_m = float(lead_geo[2]) - home_amsl
    takeoff_alt_m = max(profile.takeoff_alt_m, min(service_h_m - climbable_m, service_h_m))
    if takeoff_alt_m > profile.takeoff_alt_m + 1.0:
        warnings.append(f"the transit is too short to climb to the service altitude: NAV_TAKEOFF climbs to "
                        f"{takeoff_alt_m:.0f} m at full throttle")
    return takeoff_alt_m


def _around_the_airspace(plan: PlanResult, frame: LocalFrame, home_geo, lead_geo, out_geo,
                         warnings: list[str]) -> tuple[list, list]:
    """The transit's and the flight home's waypoints round the ``[airspace]`` keep-out zones (geodetic, at the
    lead-in's and the lead-out's altitudes): the shortest paths that keep the planner's clearance (eps + margin)
    from every zone (:func:`uavplan.model.airspace.detour`); none when the straight lines are clear."""
    sc = plan.scenario
    if not sc.airspace.fenced:
        return [], []
    fence = fence_of(sc, float((plan.envelope or {}).get("position_margin_m", 0.0)))
    assert fence is not None                # (fenced)
    home = np.asarray(frame.geodetic_to_local(*home_geo), dtype=float)
    ends = np.array([frame.geodetic_to_local(*(float(v) for v in g)) for g in (lead_geo, out_geo)], dtype=float)
    out = []
    for (a, b, z, what) in ((home, ends[0], float(ends[0][2]), "the transit"), (ends[1], home, float(ends[1][2]),
                                                                                    "the flight home")):
        via = air.detour(a, b, fence.zones, fence.clearance_m)
        if via is None:
            warnings.append(f"[airspace]: no path round the keep-out zones found for {what}; it flies straight")
            via = []
        out.append([tuple(float(v) for v in frame.local_to_geodetic(p[0], p[1], z)) for p in via])
    return out[0], out[1]


def _check_takeoff_alt(profile: VehicleProfile, first_height_m: float) -> None:
    """A NAV_TAKEOFF above the first service waypoint would climb past it and dive back: refused."""
    if profile.takeoff_alt_m > first_height_m + 1e-6:
        raise MissionValidationError(
            f"--takeoff-alt {profile.takeoff_alt_m:g} m is above the first service waypoint ({first_height_m:.0f} m "
            f"above home): give a takeoff height up to {first_height_m:.0f} m (default 100 m)")


@dataclass(frozen=True, kw_only=True)
class ScheduleRow:
    """One row of ``power_schedule.csv``: from ``t_s`` until the next row, transmit ``power_w``.

    seq is the wire sequence number of the NAV_WAYPOINT whose arrival starts the slot (with
    waypoint reduction: the last kept waypoint reached at or before ``t_s``).
    """

    t_s: float
    seq: int
    power_w: float

    @property
    def power_dbm(self) -> float:
        return float(w_to_dbm(self.power_w))


@dataclass(frozen=True, kw_only=True)
class ExportedMission:
    """A mission built from a plan, with what the other exports need.

    mission : Mission
    waypoints_geo : (K, 3) float — [lat_deg, lon_deg, alt_amsl_m] of each kept slot waypoint
    waypoint_slots : (K,) int — slot index of each kept waypoint
    waypoint_seqs : (K,) int — wire seq of each kept waypoint
    leg_speeds_m_s : (K-1,) float — commanded airspeed of each leg
    leg_times_s : (K-1,) float — planned time of each leg [s]
    launch_lead_s : float — launch this long before service starts [s]
    schedule : list of ScheduleRow
    warnings : list of str
    """

    mission: Mission
    waypoints_geo: np.ndarray
    waypoint_slots: np.ndarray
    waypoint_seqs: np.ndarray
    leg_speeds_m_s: np.ndarray
    leg_times_s: np.ndarray
    launch_lead_s: float
    transit_distance_m: float
    schedule: list[ScheduleRow]
    home_geo: tuple[float, float, float]
    takeoff_geo: tuple[float, float, float]
    altitude_mode: str
    reduce_tolerance_m: float | None = None
    max_sync_error_m: float = 0.0
    flat_earth: dict[str, dict[str, float]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    # the flight model's whole flight of this mission in the forecast air, when the export flew it (an autopilot-model
    # plan whose leg commands stood: retime_on_the_flight), and its settings (flight_settings)
    forecast_flight: FlownTrack | None = field(default=None, compare=False, repr=False)
    forecast_flight_settings: tuple | None = field(default=None, compare=False, repr=False)


def lead_speeds(speeds_m_s: np.ndarray, times_s: np.ndarray, tau_s: float, lo: float, hi: float) -> np.ndarray:
    """Leg speed commands ``v + tau * dv/dt`` (centred differences over the leg mid-times), clamped."""
    v = np.asarray(speeds_m_s, dtype=float)
    if v.size < 2:
        return v.copy()
    mid = 0.5 * (np.asarray(times_s[:-1]) + np.asarray(times_s[1:]))
    return np.clip(v + tau_s * np.gradient(v, mid), lo, hi)


def reduce_waypoints(pos_m: np.ndarray, times_s: np.ndarray, tolerance_m: float) -> tuple[np.ndarray, float]:
    """Indices of the waypoints to keep so that the timed path stays within ``tolerance_m``.

    The error of a dropped point k between kept i < k < j is the distance between the plan's
    position at t_k and the position at t_k when flying i -> j at constant speed
    (synchronous Euclidean distance).  Returns (sorted kept indices, max error [m]).
    """
    pos = np.asarray(pos_m, dtype=float)
    t = np.asarray(times_s, dtype=float)
    n = len(pos)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    worst = 0.0
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        k = np.arange(i + 1, j)
        frac = ((t[k] - t[i]) / (t[j] - t[i]))[:, None]
        err = np.linalg.norm(pos[k] - (pos[i] + frac * (pos[j] - pos[i])), axis=1)
        m = int(np.argmax(err))
        if err[m] > tolerance_m:
            keep[k[m]] = True
            stack += [(i, k[m]), (k[m], j)]
        else:
            worst = max(worst, float(err[m]))
    return np.flatnonzero(keep), worst


def _alt_field(alt_amsl_m: float, home_amsl_m: float, mode: str) -> tuple[int, float]:
    if mode == "relative":
        return MAV_FRAME["GLOBAL_RELATIVE_ALT"], alt_amsl_m - home_amsl_m
    return MAV_FRAME["GLOBAL"], alt_amsl_m


def _flat_earth(frame: LocalFrame, plan: PlanResult, pos_m: np.ndarray, warnings: list[str]) -> dict:
    """What the optimizer's flat-earth distances miss on each link (docs/MODEL.md §4)."""
    sc = plan.scenario
    tbs = np.asarray(sc.tbs.position_m, dtype=float)
    exponent = sc.channel.pathloss_exponent
    links = {"access": plan.ship_m, "backhaul": np.tile(tbs, (len(plan.ship_m), 1))}
    flat = {}
    for name, other in links.items():
        rep = flat_earth_report(frame, pos_m[: len(other)], other)
        rep["max_pathloss_error_db"] = float(exponent * lin_to_db(1.0 + rep["max_distance_error_rel"]))
        flat[name] = rep
    if flat["backhaul"]["min_line_of_sight_clearance_m"] < 0:
        warnings.append("the TBS-UAV line of sight is blocked by the Earth's curvature in at least one slot")
    return flat


def _home(sc, frame: LocalFrame) -> tuple[float, float, float]:
    """Home: the launch site ([launch] position_m; default the ground below the TBS), [lat, lon, alt AMSL]."""
    lat, lon, alt = frame.local_to_geodetic(*sc.launch_site_m)
    return float(lat), float(lon), float(alt)


def _waypoint_item(g, home_amsl_m: float, altitude_mode: str) -> MissionItem:
    f, a = _alt_field(float(g[2]), home_amsl_m, altitude_mode)
    return MissionItem(command=MAV_CMD["NAV_WAYPOINT"], frame=f, param4=0.0, latitude_deg=float(g[0]),
                       longitude_deg=float(g[1]), altitude_m=a)


def _takeoff_item(home_geo, takeoff_alt_m: float, pitch_deg: float, altitude_mode: str) -> MissionItem:
    home_lat, home_lon, home_amsl = home_geo
    f, a = _alt_field(home_amsl + takeoff_alt_m, home_amsl, altitude_mode)
    return MissionItem(command=MAV_CMD["NAV_TAKEOFF"], frame=f, param1=pitch_deg, latitude_deg=home_lat,
                       longitude_deg=home_lon, altitude_m=a)


def _timed_waypoints(items: list[MissionItem], geo: np.ndarray, commands, times_s, off: int, home_amsl_m: float,
                     altitude_mode: str) -> tuple[list[int], dict[int, float]]:
    """Append each timed waypoint, every one after the first preceded by its leg's DO_CHANGE_SPEED;
    (wire seqs, wire seq -> planned time)."""
    seqs, planned = [], {}
    for k in range(len(geo)):
        if k > 0:
            items.append(change_speed_item(commands[k - 1]))
        items.append(_waypoint_item(geo[k], home_amsl_m, altitude_mode))
        seqs.append(off + len(items) - 1)
        planned[seqs[-1]] = float(times_s[k])
    return seqs, planned


def _timed_mission(items: list[MissionItem], home_geo, flavour: str, cruise_m_s: float, planned: dict,
                   frame: LocalFrame, params, first_seq: int, launch_heading_deg: float,
                   air: Air | None = None) -> tuple[Mission, float]:
    """The mission and its launch lead: the autopilot model's flight from arming to the first timed
    waypoint, recorded as the planned time (-lead) of the launch (the home's seq, or the first item's)."""
    home = home_item(*home_geo, current=True)
    mission = Mission(items=tuple(items), home=home, flavour=flavour, vehicle_type=1,
                      cruise_speed_m_s=float(cruise_m_s), hover_speed_m_s=5.0, planned_time_s=planned)
    lead_s = time_to_waypoint_s(mission, frame, params, first_seq, launch_heading_deg=launch_heading_deg, air=air)
    off = mission.seq_offset
    return replace(mission, planned_time_s={**planned, off: -lead_s}), lead_s


def _item_count_warning(n_wire: int, warnings: list[str], hint: str = "") -> None:
    if n_wire > MAX_ITEMS_WARN:
        warnings.append(f"{n_wire} mission items: more than some autopilots store (ArduPilot on 16 kB boards "
                        f"holds about {MAX_ITEMS_WARN}){hint}")


def _lead_in_and_out(sc, params, wp: np.ndarray, transit_eas_m_s: float, first_tas_m_s: float,
                     air: Air | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """The lead-in point on leg 0's line (long enough to settle track and speed in the first leg's wind),
    the lead-out point on the last leg's line, and the lead-in's length [m]."""
    dt, datum = sc.time.slot_s, sc.origin.alt_amsl_m
    d_first, d_last = wp[1] - wp[0], wp[-1] - wp[-2]
    v_last = float(np.linalg.norm(d_last)) / dt
    geo0 = sc.frame.pos_local_to_geodetic(wp[:2])
    w_along, w_cross = leg_winds_along_cross_m_s(geo0, air)
    ratio = eas2tas(params, datum + wp[0, 2], air)
    lead_len = lead_in_length_m(params, first_tas_m_s, settled_tas_m_s(params, transit_eas_m_s, datum + wp[0, 2], air),
                                dt, eas2tas_ratio=ratio,
                                wind_along_m_s=0.0 if w_along is None else float(w_along[0]),
                                wind_cross_m_s=0.0 if w_cross is None else float(w_cross[0]))
    lead_pt = wp[0] - d_first / np.linalg.norm(d_first) * lead_len
    # long enough to fly the service's last timing margin straight, twice
    out_len = v_last * (2.0 * default_timing_margin_s(dt)) + params.WP_RADIUS
    out_pt = wp[-1] + d_last / np.linalg.norm(d_last) * out_len
    z_lo, z_hi = sc.uav.altitude_min_m, sc.uav.altitude_max_m
    lead_pt[2] = min(max(lead_pt[2], z_lo), z_hi)
    out_pt[2] = min(max(out_pt[2], z_lo), z_hi)
    return lead_pt, out_pt, lead_len


def _timed_leg_commands(params, geo: np.ndarray, dt: float, start_eas_m_s: float, overcommand_m_s,
                        speed_policy: str, warnings: list[str], air: Air | None = None,
                        tas_band_m_s: tuple[float, float] | None = None) -> np.ndarray:
    """Each leg's EAS command that makes it last one slot (:func:`leg_speed_commands`); a leg that cannot be
    on time within the vehicle's airspeed range is refused (``speed_policy = "refuse"``) or clamped."""
    times = np.full(len(geo) - 1, dt)
    w_along, w_cross = leg_winds_along_cross_m_s(geo, air)
    commands, errors = leg_speed_commands(params, leg_lengths_m(geo), times, geo[:, 2],
                                          start_tas_m_s=settled_tas_m_s(params, start_eas_m_s, geo[0, 2], air),
                                          max_overcommand_m_s=overcommand_m_s, wind_along_m_s=w_along,
                                          wind_cross_m_s=w_cross, air=air, tas_band_m_s=tas_band_m_s)
    bad = np.flatnonzero(np.abs(errors) > TIMING_TOLERANCE_S)
    if bad.size:
        k = int(bad[np.argmax(np.abs(errors[bad]))])
        detail = (f"waypoint of slot {k + 1} cannot be reached on time with airspeed commands inside the "
                  f"vehicle's [{params.AIRSPEED_MIN:g}, {params.AIRSPEED_MAX:g}] m/s"
                  + (f" in the forecast wind ({air.describe()})" if air is not None and not air.calm else "")
                  + f": {errors[k]:+.1f} s ({bad.size} waypoint(s) more than {TIMING_TOLERANCE_S:g} s off)")
        if speed_policy == "refuse":
            raise MissionValidationError(f"{detail}; re-plan with the vehicle's parameters (--params, [flight] params) "
                                         "or export with --speed-policy clamp")
        warnings.append(f"{detail}; clamped")
    return commands


def _build_flyable(plan: PlanResult, *, flavour: str, altitude_mode: str, profile: VehicleProfile,
                   params, launch_heading_deg: float, speed_policy: str) -> ExportedMission:
    """The mission of an ``autopilot``-model plan (see the module docstring)."""
    if (profile.airspeed_min_m_s, profile.airspeed_max_m_s) != (params.AIRSPEED_MIN, params.AIRSPEED_MAX):
        params = replace(params, AIRSPEED_MIN=profile.airspeed_min_m_s, AIRSPEED_MAX=profile.airspeed_max_m_s)
    sc = plan.scenario
    frame = sc.frame
    air = sc.weather.air()
    warnings: list[str] = []
    dt, n = sc.time.slot_s, sc.time.slots
    wp = plan.waypoints_m                                   # (T+1, 3)
    transit_eas = profile.transit_speed_m_s
    leg0 = wp[1] - wp[0]
    wind0 = np.array([*air.wind_en_m_s(sc.origin.alt_amsl_m + 0.5 * (wp[0, 2] + wp[1, 2])), 0.0])
    # the first leg's airspeed: its ground velocity minus the wind (the wind triangle)
    ratio0 = eas2tas(params, sc.origin.alt_amsl_m + wp[0, 2], air)
    u_first = reading_of_tas_m_s(params, float(np.linalg.norm(leg0 - wind0 * dt) if not air.calm else
                                               np.linalg.norm(leg0)) / dt, ratio0)
    lead_pt, out_pt, lead_len = _lead_in_and_out(sc, params, wp, transit_eas,
                                                 tas_of_command_m_s(params, u_first, ratio0), air)
    geo = frame.pos_local_to_geodetic(wp)
    lead_geo, out_geo = frame.pos_local_to_geodetic(np.vstack([lead_pt, out_pt]))
    band = command_band_m_s(sc, plan.envelope)
    commands = _timed_leg_commands(params, geo, dt, u_first, (plan.envelope or {}).get("speed_change_m_s"),
                                   speed_policy, warnings, air, band)
    home_geo = _home(sc, frame)
    home_lat, home_lon, home_amsl = home_geo
    _check_takeoff_alt(profile, float(lead_geo[2]) - home_amsl)
    takeoff_alt_m = _takeoff_alt_m(params, profile, home_geo, lead_geo, transit_eas, air, warnings)
    lo, hi = params.AIRSPEED_MIN, params.AIRSPEED_MAX
    off = 1 if flavour == "ardupilot" else 0
    economy = profile.return_speed_m_s if sc.launch.recovery == "rtl" else None
    return_eas = return_speed_eas_m_s(sc, params, out_geo, home_geo, transit_eas, air, economy)

    out_via, home_via = _around_the_airspace(plan, frame, home_geo, lead_geo, out_geo, warnings)

    def build(cmds):
        items = [_takeoff_item(home_geo, takeoff_alt_m, profile.takeoff_pitch_deg, altitude_mode),
                 change_speed_item(transit_eas),
                 *(_waypoint_item(g, home_amsl, altitude_mode) for g in out_via),   # round the keep-out zones
                 _waypoint_item(lead_geo, home_amsl, altitude_mode),   # the approach: leg 0's line, at its speed
                 change_speed_item(min(max(u_first, lo), hi))]
        seqs, planned = _timed_waypoints(items, geo, cmds, np.arange(n + 1) * dt, off, home_amsl, altitude_mode)
        items.append(_waypoint_item(out_geo, home_amsl, altitude_mode))   # straight on after the service's end
        if return_eas is not None:                                         # a landing sequence's speed home
            items.append(change_speed_item(return_eas))
        items += [_waypoint_item(g, home_amsl, altitude_mode) for g in home_via]
        items += recovery_items(sc, frame, home_geo, home_via[-1] if home_via else out_geo, altitude_mode,
                                home_first_alt_m=None if economy is None else params.RTL_ALTITUDE)
        mission, lead_s = _timed_mission(items, home_geo, flavour, transit_eas, planned, frame, params, seqs[0],
                                         launch_heading_deg, air)
        return items, seqs, mission, lead_s

    items, seqs, mission, lead_s = build(commands)
    # the flight model's own flight of the mission (the check's) re-times the legs whenever it puts a timed
    # waypoint more than TIMING_TOLERANCE_S off plan; a mission on time stays what it was, to the bit
    retimed = retime_on_the_flight(mission, seqs, commands, geo, dt, frame, params, launch_heading_deg, air, band)
    if retimed.commands is not None:
        commands = retimed.commands
        items, seqs, mission, lead_s = build(commands)
    _item_count_warning(len(items) + off, warnings)
    schedule = [ScheduleRow(t_s=float(k * dt), seq=seqs[k], power_w=float(plan.power_w[k])) for k in range(n)]
    schedule.append(ScheduleRow(t_s=float(n * dt), seq=seqs[n], power_w=0.0))   # service ends: transmitter off
    transit_m = float(leg_lengths_m(np.vstack([[home_lat, home_lon, home_amsl + takeoff_alt_m], lead_geo]))[0])
    return ExportedMission(mission=mission, waypoints_geo=geo, waypoint_slots=np.arange(n + 1),
                           waypoint_seqs=np.array(seqs), leg_speeds_m_s=commands, leg_times_s=np.full(n, dt),
                           launch_lead_s=lead_s, transit_distance_m=transit_m + lead_len, schedule=schedule,
                           home_geo=home_geo, takeoff_geo=(home_lat, home_lon, home_amsl + takeoff_alt_m),
                           altitude_mode=altitude_mode, flat_earth=_flat_earth(frame, plan, wp, warnings),
                           warnings=warnings,
                           forecast_flight=retimed.flight_of(mission), forecast_flight_settings=retimed.settings)


def _paper_leg_speeds(lengths_m: np.ndarray, leg_times_s: np.ndarray, keep: np.ndarray, profile: VehicleProfile,
                      speed_policy: str, warnings: list[str]) -> np.ndarray:
    """A paper-model plan's leg speeds (chord over leg time) inside the vehicle's airspeed range: within
    SPEED_ROUNDING_M_S of a limit set to the limit, farther refused or (``clamp``) clamped."""
    speeds = lengths_m / leg_times_s
    lo, hi = profile.airspeed_min_m_s, profile.airspeed_max_m_s
    # Within SPEED_ROUNDING_M_S of a limit (solver tolerance, the projection's 1e-5 scale error)
    # the command is set exactly to the limit: ArduPlane would ignore 9.9999 m/s for a 10 m/s minimum.
    speeds = np.where((speeds < lo) & (speeds >= lo - SPEED_ROUNDING_M_S), lo, speeds)
    speeds = np.where((speeds > hi) & (speeds <= hi + SPEED_ROUNDING_M_S), hi, speeds)
    bad = np.flatnonzero((speeds < lo) | (speeds > hi))
    if not bad.size:
        return speeds
    k = int(bad[0])
    detail = (f"leg {k} (slot {int(keep[k])} -> {int(keep[k + 1])}) needs {speeds[k]:.2f} m/s, outside the "
              f"vehicle's [{lo:g}, {hi:g}] m/s ({bad.size} leg(s) out of range)")
    if speed_policy == "refuse":
        raise MissionValidationError(
            f"{detail}: ArduPlane ignores DO_CHANGE_SPEED outside [AIRSPEED_MIN, AIRSPEED_MAX]; re-plan with "
            "[uav] speed limits inside the vehicle's, or export with --speed-policy clamp")
    clamped = np.clip(speeds, lo, hi)
    timing = np.max(np.abs(lengths_m / clamped - leg_times_s))
    warnings.append(f"{detail}; clamped, so waypoints are reached up to {timing:.1f} s off plan")
    return clamped


def _build_paper(plan: PlanResult, *, flavour: str, altitude_mode: str, profile: VehicleProfile,
                 speed_policy: str, reduce_tolerance_m: float | None, params,
                 launch_heading_deg: float) -> ExportedMission:
    """The mission of a ``paper``-model plan: takeoff, transit, the slot waypoints with each leg's average
    speed (optionally thinned, optionally led by the speed loop's time constant), recovery."""
    sc = plan.scenario
    frame = sc.frame
    warnings: list[str] = []
    keep = np.arange(len(plan.pos_m))
    sync_err = 0.0
    if reduce_tolerance_m is not None:
        keep, sync_err = reduce_waypoints(plan.pos_m, plan.times_s, reduce_tolerance_m)
    geo = frame.pos_local_to_geodetic(plan.pos_m[keep])
    times = plan.times_s[keep]
    lengths = leg_lengths_m(geo)
    leg_times = np.diff(times)
    speeds = _paper_leg_speeds(lengths, leg_times, keep, profile, speed_policy, warnings)
    if profile.speed_lead_s > 0:
        # Lead the commands by the speed loop's time constant: u = v + tau * dv/dt (centred differences of
        # the leg speeds), so a first-order speed loop tracks the leg averages instead of lagging them.
        speeds = lead_speeds(speeds, times, profile.speed_lead_s, profile.airspeed_min_m_s, profile.airspeed_max_m_s)
    home_geo = _home(sc, frame)
    home_lat, home_lon, home_amsl = home_geo
    _check_takeoff_alt(profile, float(geo[0, 2]) - home_amsl)
    items = [_takeoff_item(home_geo, profile.takeoff_alt_m, profile.takeoff_pitch_deg, altitude_mode),
             change_speed_item(profile.transit_speed_m_s)]
    # Transit: from the top of the takeoff climb to the first slot position.
    takeoff_geo = np.array([[home_lat, home_lon, home_amsl + profile.takeoff_alt_m]])
    transit_m = float(leg_lengths_m(np.vstack([takeoff_geo, geo[:1]]))[0])
    off = 1 if flavour == "ardupilot" else 0
    seqs, planned = _timed_waypoints(items, geo, speeds, times, off, home_amsl, altitude_mode)
    items += recovery_items(sc, frame, home_geo, geo[-1], altitude_mode)
    _item_count_warning(len(items) + off, warnings, "; use --reduce-tolerance-m to thin the waypoints")
    # Power schedule: slot k's power from t_k, keyed to the waypoint reached at or before t_k.
    schedule = []
    for k, (t_s, p_w) in enumerate(zip(plan.times_s, plan.power_w)):
        j = int(np.searchsorted(keep, k, side="right")) - 1
        schedule.append(ScheduleRow(t_s=float(t_s), seq=seqs[j], power_w=float(p_w)))
    flat = _flat_earth(frame, plan, plan.pos_m, warnings)
    # the launch lead from the autopilot model's flight of the takeoff and transit (as the check reads it)
    mission, lead_s = _timed_mission(items, home_geo, flavour, profile.transit_speed_m_s, planned, frame,
                                     params or params_for(sc), seqs[0], launch_heading_deg, sc.weather.air())
    return ExportedMission(mission=mission, waypoints_geo=geo, waypoint_slots=keep, waypoint_seqs=np.array(seqs),
                           leg_speeds_m_s=speeds, leg_times_s=leg_times, launch_lead_s=lead_s,
                           transit_distance_m=transit_m, schedule=schedule, home_geo=home_geo,
                           takeoff_geo=(home_lat, home_lon, home_amsl + profile.takeoff_alt_m),
                           altitude_mode=altitude_mode, reduce_tolerance_m=reduce_tolerance_m,
                           max_sync_error_m=sync_err, flat_earth=flat, warnings=warnings)


def build_mission(plan: PlanResult, *, flavour: str = "ardupilot", altitude_mode: str = "relative",
                  profile: VehicleProfile | None = None, speed_policy: str = "refuse",
                  reduce_tolerance_m: float | None = None, params=None,
                  launch_heading_deg: float | None = None) -> ExportedMission:
    """Turn a plan into a mission with timed waypoints and speed commands.

    ``params`` (:class:`uavplan.model.vehicle.AutopilotParams`) is the vehicle an
    ``autopilot``-model plan is flown by (default: the plan's own, else the scenario's).
    """
    if altitude_mode not in ALTITUDE_MODES:
        raise MissionValidationError(f"--frame {altitude_mode!r}: use relative or amsl")
    if speed_policy not in ("refuse", "clamp"):
        raise MissionValidationError(f"speed policy {speed_policy!r}: use refuse or clamp")
    if reduce_tolerance_m is not None and not reduce_tolerance_m > 0:
        raise MissionValidationError(f"--reduce-tolerance-m {reduce_tolerance_m!r}: must be > 0 metres")
    heading = plan.scenario.flight.launch_heading_deg if launch_heading_deg is None else launch_heading_deg
    if plan.flight_model != "autopilot":
        return _finished(plan, _build_paper(plan, flavour=flavour, altitude_mode=altitude_mode,
                                                 profile=profile or VehicleProfile.from_plan(plan),
                                                 speed_policy=speed_policy, reduce_tolerance_m=reduce_tolerance_m,
                                                 params=params, launch_heading_deg=heading))
    if reduce_tolerance_m is not None:
        raise MissionValidationError(
            "--reduce-tolerance-m: an autopilot-model plan's guarantee holds for its own waypoints; thinning "
            "them would void it (plan with longer [time] slot_s instead)")
    params = params or plan.params or params_for(plan.scenario)
    if profile is None:
        profile = VehicleProfile(airspeed_min_m_s=params.AIRSPEED_MIN, airspeed_max_m_s=params.AIRSPEED_MAX,
                                 transit_speed_m_s=min(max(params.AIRSPEED_CRUISE, params.AIRSPEED_MIN),
                                                       params.AIRSPEED_MAX))
    return _finished(plan, _build_flyable(plan, flavour=flavour, altitude_mode=altitude_mode, profile=profile,
                                          params=params, launch_heading_deg=heading, speed_policy=speed_policy))


def _finished(plan: PlanResult, exp: ExportedMission) -> ExportedMission:
    """The mission with the scenario's airspace, and a relief sortie's radio silent through its handover."""
    return _with_airspace(plan, silent_handover(exp, plan.scenario.fleet.relief_slots * plan.scenario.time.slot_s))


def silent_handover(exp: ExportedMission, until_s: float) -> ExportedMission:
    """``exp`` with its power schedule at 0 W before ``until_s`` (a campaign's relief on station while the vehicle
    it relieves still serves: one transmitter at a time); from ``until_s`` on the plan's own power."""
    if until_s <= 0:
        return exp
    return replace(exp, schedule=[replace(r, power_w=0.0) if r.t_s < until_s - 1e-9 else r
                                              for r in exp.schedule])


def _with_airspace(plan: PlanResult, exp: ExportedMission) -> ExportedMission:
    """The mission with the scenario's ``[airspace]`` fence and rally points (``.plan``'s geoFence and rallyPoints,
    what ``upload`` sends as mission types 1 and 2)."""
    a = plan.scenario.airspace
    if a.is_default:
        return exp
    mission = replace(exp.mission, geofence=qgc_geofence(plan.scenario), rally_points=qgc_rally_points(plan.scenario))
    return replace(exp, mission=mission)
