"""A served ship that leaves its forecast, as an AIS receiver hears it (for the tests of ``fly --ais``): the ship
of a scenario on its forecast line until ``turn_at_s`` of the service, then turning ``turn_deg`` at 3 deg/s while
slowing to ``slow_to`` of its speed; NMEA ``!AIVDM`` type 1 reports encoded with pyais, each with a tag block
``c:`` time, every ``step_s``; and the same truth as track rows for a scenario (what the ship really did)."""

from __future__ import annotations

import math
import socket
import threading
import time

import numpy as np


def _tag(fields: str) -> str:
    check = 0
    for ch in fields:
        check ^= ord(ch)
    return f"\\{fields}*{check:02X}\\"


def nmea_position(mmsi: int, t_unix_s: int, lat: float, lon: float, sog_m_s: float, cog_deg: float) -> str:
    import pyais
    from pyais.messages import MessageType1

    sentence = pyais.encode_msg(MessageType1.create(mmsi=mmsi, lat=lat, lon=lon, speed=sog_m_s * 3600.0 / 1852.0,
                                                    course=cog_deg % 360.0, heading=round(cog_deg) % 360, status=0),
                                sentence_type="VDM")[0]
    return _tag(f"s:test,c:{int(t_unix_s)}") + sentence


def turning_ship(scenario, *, start_unix_s: int, turn_at_s: float, turn_deg: float, slow_to: float, mmsi: int,
                 step_s: float = 2.0, before_s: float = 30.0):
    """(NMEA lines [(t_unix_s, line)], truth rows [t, lat, lon, sog, cog]) from ``before_s`` before the service to
    60 s after it."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    ship = scenario.ship_positions_m()
    dt = scenario.time.slot_s
    span = (len(ship) - 1) * dt
    v_m = (ship[-1] - ship[0]) / span
    speed0 = float(np.hypot(*v_m[:2]))
    frame = scenario.frame
    lat0, lon0, _ = frame.local_to_geodetic(*(ship[0] - v_m * before_s))
    lat_t, lon_t, _ = frame.local_to_geodetic(*(ship[0] + v_m * turn_at_s))
    course0 = float(geod.inv(lon0, lat0, lon_t, lat_t)[0]) % 360.0
    lines, rows = [], []
    t = -before_s
    lat, lon = float(lat0), float(lon0)
    cog, sog = course0, speed0
    end = len(ship) * dt + 60.0
    while t <= end + 1e-9:
        if t >= turn_at_s:
            frac = min((t - turn_at_s) * 3.0 / abs(turn_deg), 1.0)
            cog = course0 + math.copysign(abs(turn_deg) * frac, turn_deg)
            sog = speed0 * (1.0 - (1.0 - slow_to) * frac)
        tu = int(start_unix_s + t)
        lines.append((tu, nmea_position(mmsi, tu, lat, lon, sog, cog)))
        rows.append([float(tu), lat, lon, sog, cog % 360.0])
        lon, lat, _ = geod.fwd(lon, lat, cog, sog * step_s)
        t += step_s
    return lines, rows


class AisSender:
    """Send NMEA lines over UDP on a vehicle's UTC clock (``clock()``): each line once its time is less than
    ``ahead_s`` away, as a receiver forwards what it hears."""

    def __init__(self, port: int, lines, clock, *, ahead_s: float = 5.0) -> None:
        self.port, self.lines, self.clock, self.ahead_s = port, list(lines), clock, ahead_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._stop = False
        self.sent = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop and self.sent < len(self.lines):
            now = self.clock()
            while self.sent < len(self.lines) and self.lines[self.sent][0] <= now + self.ahead_s:
                self.sock.sendto((self.lines[self.sent][1] + "\r\n").encode(), ("127.0.0.1", self.port))
                self.sent += 1
            time.sleep(0.005)

    def stop(self) -> None:
        self._stop = True
        self.thread.join(2.0)
        self.sock.close()
