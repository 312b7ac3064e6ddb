"""Does the vehicle fly the mission as planned?  Its parameters read over MAVLink, against the plan's.

A plan is made for one set of ArduPilot parameters (``result.json``'s ``flight.parameters``): the
airspeed range its DO_CHANGE_SPEED commands must stay inside (``Plane::do_change_speed`` refuses
an airspeed outside AIRSPEED_MIN/MAX), the TECS and L1 limits its timing and turns assume, the
waypoint radius its arrivals use.  Before ``upload`` and ``fly`` hand a mission to a vehicle,
:func:`vehicle_differences` reads those parameters (PARAM_REQUEST_READ by name; the older names
ArduPilot used before 4.5 — ARSPD_FBW_MIN, LIM_ROLL_CD, … — when the current one is not there)
and names every difference, and every speed command the vehicle would refuse.
"""

from __future__ import annotations

import math
import time

from mission_io.link import MavLink, Target
from uavplan.arduplane.mission import MAV_CMD, Mission
from uavplan.errors import InputError
from uavplan.model.vehicle import PARAM_ALIASES, AutopilotParams

__all__ = ["PLAN_PARAMS", "read_vehicle_params", "vehicle_differences", "check_vehicle_fits"]

PLAN_PARAMS = ("AIRSPEED_MIN", "AIRSPEED_MAX", "AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "WP_RADIUS", "WP_LOITER_RAD",
               "NAVL1_PERIOD", "NAVL1_DAMPING", "TECS_CLMB_MAX", "TECS_SINK_MIN", "TECS_SINK_MAX", "TECS_TIME_CONST",
               "TECS_HDEM_TCONST", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG", "ALT_SLOPE_MIN", "RTL_ALTITUDE",
               "ARSPD_RATIO")
"""The parameters a plan's timing, speeds and turns depend on (AIRSPEED_CRUISE: the transit)."""
PARAM_REL_TOL = 1e-3
"""PARAM_VALUE carries float32: values this close are the same parameter."""
_OLD_NAMES = {new: (old, scale) for old, (new, scale) in PARAM_ALIASES.items()}


def _read_one(link: MavLink, target: Target, name: str, timeout_s: float, retries: int) -> float | None:
    for _ in range(retries + 1):
        link.mav.param_request_read_send(target.system, target.component, name.encode(), -1)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = link.recv(["PARAM_VALUE"], deadline - time.monotonic())
            if msg is None:
                break
            pid = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else msg.param_id.decode().rstrip("\x00")
            if pid == name and msg.get_srcSystem() == target.system:
                return float(msg.param_value)
    return None


def read_vehicle_params(link: MavLink, target: Target, names=PLAN_PARAMS, *, timeout_s: float = 0.5,
                        retries: int = 2) -> dict[str, float | None]:
    """Current values of ``names`` on the vehicle (ArduPilot's current names and units), None when absent."""
    out: dict[str, float | None] = {}
    for name in names:
        value = _read_one(link, target, name, timeout_s, retries)
        if value is None and name in _OLD_NAMES:
            old, scale = _OLD_NAMES[name]
            raw = _read_one(link, target, old, timeout_s, 0)
            value = None if raw is None else raw * scale
        out[name] = value
    return out


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=PARAM_REL_TOL, abs_tol=1e-6)


def vehicle_differences(mission: Mission, vehicle: dict[str, float | None],
                        planned: AutopilotParams | None) -> list[str]:
    """Why the vehicle will not fly ``mission`` as planned: each speed command it refuses, and each
    parameter (of :data:`PLAN_PARAMS`) that differs from the one the plan was made for."""
    out = []
    lo, hi = vehicle.get("AIRSPEED_MIN"), vehicle.get("AIRSPEED_MAX")
    if lo is not None and hi is not None:
        refused = [(seq, it.param2) for seq, it in enumerate(mission.wire_items())
                   if it.command == MAV_CMD["DO_CHANGE_SPEED"] and int(it.param1) in (0, 1)
                   and it.param2 is not None and it.param2 > 0 and not lo <= it.param2 <= hi]
        if refused:
            seq, speed = max(refused, key=lambda r: max(lo - r[1], r[1] - hi))
            out.append(f"{len(refused)} of the mission's airspeed commands are outside the vehicle's AIRSPEED_MIN/MAX "
                       f"[{lo:g}, {hi:g}] m/s, which ArduPlane refuses (worst: seq {seq}, {speed:g} m/s)")
    if planned is not None:
        for name in PLAN_PARAMS:
            have = vehicle.get(name)
            want = float(getattr(planned, name))
            if have is None:
                continue
            if not _same(have, want):
                out.append(f"{name}: the plan was made for {want:g}, the vehicle has {have:g}")
    return out


def check_vehicle_fits(link: MavLink, target: Target, mission: Mission, planned: AutopilotParams | None, *,
                       force: bool, say=print) -> dict:
    """Read the vehicle's parameters and refuse (:class:`~uavplan.errors.InputError`, naming each
    difference) a mission it will not fly as planned, unless ``force``.  A vehicle that does not answer
    PARAM_REQUEST_READ (a mission server without parameters) is noted, not refused."""
    first = read_vehicle_params(link, target, PLAN_PARAMS[:1], retries=1)     # does it serve parameters at all?
    if first[PLAN_PARAMS[0]] is None:
        say(f"note: system {target.system} does not answer PARAM_REQUEST_READ: its parameters were not checked "
            "against the plan's")
        return {"checked": False, "differences": []}
    vehicle = {**first, **read_vehicle_params(link, target, PLAN_PARAMS[1:])}
    diffs = vehicle_differences(mission, vehicle, planned)
    if diffs and not force:
        raise InputError(f"{link.url}: the vehicle will not fly this mission as planned — " + "; ".join(diffs)
                         + ". Plan for this vehicle (uavplan plan --params FILE with its parameters), set them on the "
                           "vehicle, or add --force to go on")
    for d in diffs:
        say(f"warning (--force): {d}")
    return {"checked": True, "differences": diffs,
            "parameters": {k: v for k, v in vehicle.items() if v is not None}}
