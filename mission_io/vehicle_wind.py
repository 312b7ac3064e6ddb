"""The vehicle's own wind estimate: ArduPilot's ``WIND`` message (168), read over a MAVLink link.

ArduPlane sends ``WIND`` in its EXTRA3 stream (1 Hz by default, ``SR*_EXTRA3``) from
``GCS_MAVLINK_Plane::send_wind``: ``direction = degrees(atan2f(-wind.y, -wind.x))`` of its AHRS wind
estimate in NED — where the wind blows *from*, -180..180 deg — ``speed = wind.length()`` and
``speed_z = wind.z``.  The estimate is zero until the aircraft flies.  :func:`read_vehicle_wind`
asks for the message at 1 Hz (``SET_MESSAGE_INTERVAL``), averages the wind vectors of what arrives
over ``duration_s`` and reports the altitude they were estimated at (GLOBAL_POSITION_INT).
"""

from __future__ import annotations

import time

from mission_io.link import MavLink, Target
from uavplan.arduplane.mission import MAV_CMD
from uavplan.errors import UploadError
from uavplan.model.weather import en_to_wind_from, wind_from_to_en_m_s

__all__ = ["read_vehicle_wind", "describe", "WIND_MSG_ID"]

WIND_MSG_ID = 168
GLOBAL_POSITION_INT_ID = 33


def read_vehicle_wind(link: MavLink, target: Target, *, duration_s: float = 10.0, min_messages: int = 3) -> dict:
    """The vehicle's mean wind estimate over ``duration_s`` of WIND messages.

    Returns ``{"wind_en_m_s": [east, north], "wind_speed_m_s", "wind_from_deg", "alt_amsl_m" (or None),
    "messages", "duration_s", "target"}``; raises :class:`UploadError` when fewer than ``min_messages``
    arrive, or when every estimate is zero (ArduPilot's estimate before it flies)."""
    for msg_id in (WIND_MSG_ID, GLOBAL_POSITION_INT_ID):
        link.send(link.mav.command_long_encode(target.system, target.component, MAV_CMD["SET_MESSAGE_INTERVAL"], 0,
                                               float(msg_id), 1e6, 0, 0, 0, 0, 0))
    east = north = 0.0
    n = 0
    alts = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration_s:
        msg = link.recv(["WIND", "GLOBAL_POSITION_INT"], max(0.05, duration_s - (time.monotonic() - t0)))
        if msg is None or msg.get_srcSystem() != target.system:
            continue
        if msg.get_type() == "GLOBAL_POSITION_INT":
            alts.append(msg.alt / 1000.0)
            continue
        e, nn = wind_from_to_en_m_s(float(msg.speed), float(msg.direction))
        east += e
        north += nn
        n += 1
    if n < min_messages:
        raise UploadError(f"{link.url}: {n} WIND message(s) in {duration_s:g} s (need {min_messages}): the vehicle "
                          "does not send its wind estimate; ArduPilot sends it in its EXTRA3 stream (SR*_EXTRA3)")
    east, north = east / n, north / n
    speed, frm = en_to_wind_from(east, north)
    if speed == 0.0:
        raise UploadError(f"{link.url}: the vehicle's wind estimate is zero ({n} WIND messages): ArduPilot estimates "
                          "the wind only in flight; read it from a flying vehicle, or give [weather] in the scenario")
    return {"wind_en_m_s": [round(east, 3), round(north, 3)], "wind_speed_m_s": round(speed, 3),
            "wind_from_deg": round(frm, 2), "alt_amsl_m": round(sum(alts) / len(alts), 1) if alts else None,
            "messages": n, "duration_s": duration_s,
            "target": {"system": target.system, "component": target.component}}


def describe(wind: dict) -> str:
    alt = f" at {wind['alt_amsl_m']:.0f} m AMSL" if wind["alt_amsl_m"] is not None else ""
    e, n = wind["wind_en_m_s"]
    return (f"wind {wind['wind_speed_m_s']:.1f} m/s from {wind['wind_from_deg']:.0f} deg (towards east {e:+.1f}, "
            f"north {n:+.1f} m/s){alt}, the mean of {wind['messages']} WIND messages over {wind['duration_s']:g} s")

