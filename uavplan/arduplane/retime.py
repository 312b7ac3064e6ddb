"""The mission's timing on the flight model: leg geometry and wind, the leg commands corrected on the model's own
flight of the whole mission, and the airspeed of the flight home.

:mod:`uavplan.arduplane.timing` times one straight leg under TECS's speed loop; the autopilot cuts the corners and
each leg's entry speed is the previous leg's, so the exporter flies the whole mission on the flight model
(:func:`uavplan.arduplane.flight.fly_mission`, the check's own flight in the forecast air) and corrects the leg
commands until every timed waypoint is on the plan's clock (:func:`retime_on_the_flight`).  Plain Python (the
compiled flight model is what it flies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from uavplan.arduplane.flight import FlownTrack, fly_mission
from uavplan.arduplane.mission import MAV_CMD, MAV_FRAME, Mission, MissionItem
from uavplan.arduplane.tecs import eas2tas
from uavplan.arduplane.timing import ground_speed_m_s
from uavplan.errors import InfeasibleError
from uavplan.frames import WGS84, LocalFrame
from uavplan.model.weather import Air

__all__ = ["TIMING_TOLERANCE_S", "leg_lengths_m", "leg_winds_along_cross_m_s", "leg_eas2tas", "change_speed_item",
           "with_leg_commands", "retime_on_the_flight", "return_speed_eas_m_s", "Retimed",
           "flight_settings", "WHOLE_FLIGHT_S"]

TIMING_TOLERANCE_S = 1.0
"""An autopilot-model export refuses commands that leave a waypoint this far off plan (the timing model)."""


RETIME_ITERATIONS = 8
"""At most this many corrections of the leg commands on the flight model's flight of the mission."""


RETURN_GROUND_FRACTION = 0.5
"""A landing sequence is flown home at the transit speed, or faster where a headwind would leave it less than
this fraction of the transit's true airspeed over the ground."""


RETURN_MIN_GROUND_FRACTION = 0.25
"""The flight home must make at least this fraction of its true airspeed over the ground (else refused)."""


def leg_lengths_m(geo: np.ndarray) -> np.ndarray:
    """(K-1,) 3-D chord lengths between consecutive [lat, lon, alt] points: geodesic + height."""
    geo = np.asarray(geo, dtype=float)
    _, _, horizontal = WGS84.inv(geo[:-1, 1], geo[:-1, 0], geo[1:, 1], geo[1:, 0])
    return np.hypot(np.asarray(horizontal), np.diff(geo[:, 2]))


def leg_winds_along_cross_m_s(geo: np.ndarray, air: Air | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(K,) wind components along and across each leg between geodetic points ``geo`` (K+1, 3)
    [lat, lon, alt AMSL], the forecast's at the leg's middle altitude; (None, None) in calm air."""
    if air is None or air.calm:
        return None, None
    geo = np.asarray(geo, dtype=float)
    az_deg, _, _ = WGS84.inv(geo[:-1, 1], geo[:-1, 0], geo[1:, 1], geo[1:, 0])
    az = np.radians(np.asarray(az_deg, dtype=float))
    u_e, u_n = np.sin(az), np.cos(az)
    wind = np.array([air.wind_en_m_s(float(z)) for z in 0.5 * (geo[:-1, 2] + geo[1:, 2])])
    return u_e * wind[:, 0] + u_n * wind[:, 1], u_e * wind[:, 1] - u_n * wind[:, 0]


def leg_eas2tas(geo: np.ndarray, params, air: Air) -> np.ndarray:
    """(K,) — true over equivalent airspeed at each timed leg's middle altitude (``geo`` rows: lat, lon, alt AMSL)."""
    return np.array([eas2tas(params, 0.5 * (geo[k, 2] + geo[k + 1, 2]), air) for k in range(len(geo) - 1)])


def change_speed_item(speed_m_s: float) -> MissionItem:
    """DO_CHANGE_SPEED to ``speed_m_s``: param1 0 = airspeed, param2 speed [m/s], param3 -1 = throttle unchanged
    (as QGC writes)."""
    return MissionItem(command=MAV_CMD["DO_CHANGE_SPEED"], frame=MAV_FRAME["MISSION"], param1=0.0,
                       param2=float(speed_m_s), param3=-1.0, param4=0.0)


def with_leg_commands(mission: Mission, seqs: list[int], commands: np.ndarray) -> Mission:
    """The mission with each timed leg's DO_CHANGE_SPEED (the item before the leg's end waypoint) replaced."""
    items = list(mission.items)
    off = mission.seq_offset
    for k, seq in enumerate(seqs[1:]):
        i = seq - off - 1
        items[i] = change_speed_item(commands[k])
    return replace(mission, items=tuple(items))


def flight_settings(frame: LocalFrame, params, air: Air, dt_s: float, launch_heading_deg: float,
                    max_time_s: float) -> tuple:
    """What a whole flight of a mission on the flight model depends on beside the mission: two flights with equal
    settings and equal missions are the same flight, step for step."""
    return (frame, params, air, float(dt_s), float(launch_heading_deg), float(max_time_s))


WHOLE_FLIGHT_S = 6 * 3600.0
"""The whole flight's time limit: the check's (:class:`sim.check.CheckOptions` ``max_flight_s``)."""


@dataclass(frozen=True)
class Retimed:
    """What :func:`retime_on_the_flight` found: ``commands`` — the corrected leg commands, None when the mission
    was on time as given (its commands stand, to the bit); ``flight`` — the flight model's whole flight (launch to
    the end, the check's sampling, with ``settings``: :func:`flight_settings`) of ``flown``, the mission with the
    commands kept (the given ones when ``commands`` is None).  The export builds its mission again from the
    commands; when that is ``flown`` item for item, ``flight`` is its flight, and the battery budget and the check
    read it instead of flying it again."""

    commands: np.ndarray | None
    flight: FlownTrack | None
    flown: Mission | None
    settings: tuple

    def flight_of(self, mission: Mission) -> FlownTrack | None:
        """``flight`` when ``mission`` is the mission it flew (the same items and home), else None."""
        f = self.flown
        if self.flight is None or f is None or (f.items, f.home) != (mission.items, mission.home):
            return None
        return self.flight


def retime_on_the_flight(mission: Mission, seqs: list[int], commands: np.ndarray, geo: np.ndarray, dt: float,
                          frame: LocalFrame, params, launch_heading_deg: float, air: Air,
                          tas_band_m_s: tuple[float, float]) -> Retimed:
    """Leg commands corrected on the flight model itself, whenever the straight-leg timing misses.

    The leg commands come from each leg's chord flown under TECS's speed loop; the autopilot cuts
    the corners, and over a long service, in a strong tailwind or at sharp turns, that shortens
    the path enough to arrive early — each leg a little, the whole service by many seconds.  So
    the mission is always flown on the flight model (the check's own flight, in the forecast air)
    and the arrivals at *every* timed waypoint are compared with the plan's clock: the error does
    not grow with the service's length.  When a waypoint is more than TIMING_TOLERANCE_S off, each
    leg's command is moved by its overrun over the leg time's slope in the command,
    ``dt/du = -L ratio (V / sqrt(V^2 - w_c^2)) / v_g^2`` (a Jacobi step: a leg's entry speed is the
    previous leg's, so the corrections interact and are flown again), up to RETIME_ITERATIONS
    times while they improve; the best set is kept.  Returns :class:`Retimed`: its ``commands`` None when the first
    flight is on time (the commands stand, to the bit), and the whole flight of the mission kept (every flight here
    flies the whole mission, so the one kept can be the budget's and the check's too)."""
    settings = flight_settings(frame, params, air, 0.02, launch_heading_deg, WHOLE_FLIGHT_S)
    kept: tuple[FlownTrack | None, Mission | None] = (None, None)
    lengths = leg_lengths_m(geo)
    ratios = leg_eas2tas(geo, params, air)
    w_along, w_cross = leg_winds_along_cross_m_s(geo, air)
    best, best_err, best_iteration = None, None, 0
    current = np.asarray(commands, dtype=float)
    m = mission
    for iteration in range(RETIME_ITERATIONS + 1):
        track = fly_mission(m, frame, params, air=air, launch_heading_deg=launch_heading_deg, dt_s=0.02,
                            max_time_s=WHOLE_FLIGHT_S)
        arrivals = {w.seq: w.arrival_t_s for w in track.waypoints}
        if any(arrivals.get(s) is None for s in seqs):
            break
        t = np.array([arrivals[s] for s in seqs])
        errs = t - t[0] - np.arange(len(seqs)) * dt
        worst = float(np.max(np.abs(errs)))
        if best_err is None and worst <= TIMING_TOLERANCE_S:
            return Retimed(None, track, m, settings)
        if best_err is None or worst < best_err:
            best, best_err, best_iteration, kept = current.copy(), worst, iteration, (track, m)
        elif iteration - best_iteration >= 2:      # two corrections in a row made it no better
            break
        if worst <= TIMING_TOLERANCE_S:
            break
        current = leg_corrections(current, np.diff(errs), lengths, ratios, w_along, w_cross, params, tas_band_m_s)
        m = with_leg_commands(mission, seqs, current)
    return Retimed(best if best_iteration > 0 else None, *kept, settings)


def leg_corrections(commands: np.ndarray, overrun_s: np.ndarray, lengths: np.ndarray, ratios: np.ndarray,
                     w_along, w_cross, params, tas_band_m_s: tuple[float, float]) -> np.ndarray:
    """Each leg's command moved by ``overrun_s`` (the leg took that much longer than planned) over the
    leg time's slope in the command, inside the airspeed range and the plan's true-airspeed band."""
    new = np.asarray(commands, dtype=float).copy()
    for k in range(len(new)):
        ratio = ratios[k]
        tas = new[k] * ratio
        wa = 0.0 if w_along is None else float(w_along[k])
        wc = 0.0 if w_cross is None else float(w_cross[k])
        vg = max(ground_speed_m_s(tas, wa, wc), 1.0)
        dvg_dtas = tas / max(math.sqrt(max(tas * tas - wc * wc, 1e-6)), 1e-3)
        dt_du = -lengths[k] * ratio * dvg_dtas / (vg * vg)
        u = params.clamp_airspeed_m_s(new[k] - overrun_s[k] / dt_du)
        new[k] = min(max(u, tas_band_m_s[0] / ratio), tas_band_m_s[1] / ratio)
    return new


def return_speed_eas_m_s(sc, params, out_geo, home_geo, transit_eas_m_s: float, air: Air,
                          economy_eas_m_s: float | None = None) -> float | None:
    """The airspeed command [m/s, EAS] for the flight home after the service, None for an RTL.

    ArduPlane keeps a DO_CHANGE_SPEED until the next one or a mode change: a landing sequence (in AUTO)
    would fly home at the last service leg's speed — a crawl into a headwind when the leg was timed near
    the floor for a slow ship — so it is commanded: the transit speed, raised where the forecast headwind
    between the service altitude and RTL_ALTITUDE would leave less than RETURN_GROUND_FRACTION of it over
    the ground.  NAV_RETURN_TO_LAUNCH changes to RTL mode, which flies AIRSPEED_CRUISE whatever was
    commanded.  Either way a flight home that makes less than RETURN_MIN_GROUND_FRACTION of its airspeed
    over the ground somewhere between those altitudes is refused (exit 3), naming the wind.  With
    ``economy_eas_m_s`` (an RTL recovery flown home in AUTO, :class:`VehicleProfile`'s ``return_speed_m_s``) the
    flight home is commanded at that airspeed, raised as a landing sequence's is."""
    rtl = sc.launch.recovery == "rtl" and economy_eas_m_s is None
    command = params.AIRSPEED_CRUISE if rtl else (economy_eas_m_s or transit_eas_m_s)
    if air.calm:
        return None if rtl else command
    home_lat, home_lon, home_amsl = home_geo
    legs = []
    for alt in np.linspace(home_amsl + params.RTL_ALTITUDE, float(out_geo[2]), 5):
        track = np.array([[float(out_geo[0]), float(out_geo[1]), alt], [home_lat, home_lon, alt]])
        w_along, w_cross = leg_winds_along_cross_m_s(track, air)
        assert w_along is not None and w_cross is not None      # (the air is not calm)
        legs.append((float(alt), float(w_along[0]), float(w_cross[0]), eas2tas(params, float(alt), air)))
    if not rtl:
        for alt, along, cross, ratio in legs:
            g_want = RETURN_GROUND_FRACTION * (economy_eas_m_s or transit_eas_m_s) * ratio
            command = max(command, math.hypot(g_want - along, cross) / ratio)
        command = min(command, params.AIRSPEED_MAX)
    for alt, along, cross, ratio in legs:
        tas = command * ratio
        if ground_speed_m_s(tas, along, cross) < RETURN_MIN_GROUND_FRACTION * tas:
            fix = ("raise AIRSPEED_CRUISE (RTL's airspeed) or land at the site ([launch] recovery = \"land\", "
                   "flown up to AIRSPEED_MAX)" if rtl else "choose a launch site downwind or a faster vehicle")
            raise InfeasibleError(
                f"the flight home cannot make headway in the forecast wind ({air.describe()}): at {alt:.0f} m AMSL "
                f"a {-along:.1f} m/s headwind and {abs(cross):.1f} m/s crosswind leave {command:g} m/s of airspeed "
                f"({'AIRSPEED_CRUISE, as RTL flies' if rtl else 'the return command'}) less than "
                f"{RETURN_MIN_GROUND_FRACTION:.0%} of it over the ground: {fix}")
    return None if rtl else command
