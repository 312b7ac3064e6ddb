"""sim-vehicle's MAVLink encoding, apart from its behaviour: the telemetry streams and the parameter protocol.

:class:`VehicleTelemetry` sends what ArduPlane sends, at the stream rates a ground station asks for, from the
simulated vehicle's state (it reads :class:`sim.vehicle.SimVehicle`'s attributes — its flight, mode, arming,
battery, home — and sends through its endpoint); :class:`ParamServer` answers PARAM_REQUEST_LIST / _READ / _SET
with the vehicle's ArduPilot parameters, and hands a change back to the vehicle (``set_params``).
"""

from __future__ import annotations

import functools
import math
import struct
import time
from dataclasses import fields, replace

from uavplan.errors import InputError
from uavplan.model.vehicle import PARAM_RANGES, SITL_ALIASES, AutopilotParams

__all__ = ["VehicleTelemetry", "ParamServer", "handle_message", "STREAMS", "DEFAULT_STREAM_HZ", "MAX_WALL_HZ",
           "HOME_PERIOD_DISARMED_S", "PARAM_INDEX_BY_NAME"]

MAX_WALL_HZ = 40.0
STREAMS = {2: (1, 42, 24, 62), 6: (33, 32), 10: (30,), 11: (74,), 12: (168, 2, 147)}
"""ArduPlane's telemetry streams (``GCS_MAVLink_Parameters.cpp``), by MAV_DATA_STREAM id, with the messages
of each the simulator produces: EXTENDED_STATUS (SYS_STATUS, MISSION_CURRENT, GPS_RAW_INT,
NAV_CONTROLLER_OUTPUT), POSITION (GLOBAL_POSITION_INT, LOCAL_POSITION_NED), EXTRA1 (ATTITUDE), EXTRA2
(VFR_HUD), EXTRA3 (WIND, SYSTEM_TIME, BATTERY_STATUS: ArduPlane's ``STREAM_EXTRA3_msgs``)."""
DEFAULT_STREAM_HZ = 1.0
"""ArduPlane's default rate of every stream above (SRn_* / MAVn_*): 1 Hz until a ground station asks."""
HOME_PERIOD_DISARMED_S = 6.0
"""``Plane::update_home``: while disarmed, home follows the GPS at most every 5 s from the 1 Hz loop — a
HOME_POSITION (and GPS_GLOBAL_ORIGIN) every 6 s; once more at arming; none in flight unless asked."""
ACCEPTED, DENIED, UNSUPPORTED = 0, 2, 3
_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x10 | 0x20 | 0x200000   # gyro, accel, mag, baro, airspeed, GPS, AHRS
PARAM_INDEX_BY_NAME = 65535
"""PARAM_VALUE's param_index (uint16) answering a request by name: ArduPilot echoes the request's -1."""


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class VehicleTelemetry:
    """The vehicle's telemetry: every stream at ``telemetry_hz`` simulated (ArduPlane: 1 Hz) until a ground
    station asks for another rate, no message more than MAX_WALL_HZ per wall second while the clock runs free (a
    ground station parses a few thousand messages a second, and a flooded UDP socket drops the command
    acknowledgements).  Reads the vehicle's state by attribute (``self.flight`` is the vehicle's)."""

    def __init__(self, vehicle, telemetry_hz: float = DEFAULT_STREAM_HZ) -> None:
        self.__dict__["vehicle"] = vehicle
        self.interval_s: dict[int, float] = {m: 1.0 / telemetry_hz for ids in STREAMS.values() for m in ids}
        self._default_interval_s = dict(self.interval_s)
        self._due: dict = {}

    def __getattr__(self, name: str):
        return getattr(self.__dict__["vehicle"], name)      # the vehicle's state: its flight, mode, battery, endpoint

    def resume(self, now: float) -> None:
        """The clock is held from now (lock-step): every stream due at once, not at the free clock's sparse slots."""
        self._due = {key: min(due_s, now) for key, due_s in self._due.items()}

    def tick(self, now: float) -> None:
        def due(key, period: float) -> bool:
            if now >= self._due.get(key, 0.0):
                self._due[key] = now + period
                return True
            return False

        # free running, no message more than MAX_WALL_HZ a wall second; locked, the ground station paces the clock
        floor_s = 0.0 if self._locked else self.speedup / MAX_WALL_HZ
        if due("hb", max(1.0, floor_s)):
            self.send_heartbeat()
        if not self.armed and due("home", HOME_PERIOD_DISARMED_S):
            self.send_home()            # Plane::update_home while disarmed
        senders = self.senders
        for msg_id, interval in self.interval_s.items():
            if interval > 0.0 and due(msg_id, max(interval, floor_s)):
                senders[msg_id]()

    @functools.cached_property
    def senders(self) -> dict:
        return {1: self.send_sys_status, 42: self.send_mission_current, 24: self.send_gps,
                62: self.send_nav_controller, 33: self.send_position, 32: self.send_local_position,
                30: self.send_attitude, 74: self.send_vfr_hud, 168: self.send_wind, 2: self.send_system_time,
                147: self.send_battery_status}

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """SET_MESSAGE_INTERVAL as ``GCS_MAVLINK::set_message_interval``: 0 the default, -1 stop."""
        if msg_id not in self.interval_s:
            return DENIED            # ArduPilot: a message it has no ap_message for; here: one not simulated
        if interval_us == 0:
            self.interval_s[msg_id] = self._default_interval_s[msg_id]
        elif interval_us == -1:
            self.interval_s[msg_id] = 0.0
        elif interval_us < 0:
            return DENIED
        else:
            self.interval_s[msg_id] = min(max(interval_us, 1000.0), 60e6) / 1e6
        self._due.pop(msg_id, None)
        return ACCEPTED

    def request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM as ``GCS_MAVLINK::handle_request_data_stream``: one stream's rate, or all (0)."""
        if start not in (0, 1):
            return
        hz = float(rate_hz) if start == 1 else 0.0
        for sid, ids in STREAMS.items():
            if stream_id in (0, sid):
                for m in ids:
                    self.interval_s[m] = 1.0 / hz if hz > 0 else 0.0
                    self._due.pop(m, None)

    def send_wind(self) -> None:
        """WIND (168) as ``GCS_MAVLINK_Plane::send_wind``: direction ``degrees(atan2f(-wind.y, -wind.x))`` of the
        NED wind (where it blows from, -180..180), speed ``wind.length()``, ``speed_z`` = ``wind.z``.  ArduPlane
        sends its AHRS estimate, zero until it flies; the simulator sends the true wind at the aircraft
        (the estimate converged)."""
        east = north = 0.0
        if self.airborne():
            east, north = self.air.wind_en_m_s(self.home[2] + self.state_neu()[2])
        self._send(self.mav.wind_send, math.degrees(math.atan2(-east, -north)), math.hypot(east, north), 0.0)

    def send_heartbeat(self) -> None:
        base = 1 | 64                                        # custom mode, manual input enabled
        if self.armed:
            base |= 128
        if self.mode in ("AUTO", "RTL", "LOITER", "GUIDED", "CIRCLE", "TAKEOFF"):
            base |= 4 | 8 | 16
        elif self.mode not in ("MANUAL", "ACRO", "TRAINING"):
            base |= 16
        status = 5 if self.battery.failsafe else (4 if self.armed else 3)   # Plane::send_heartbeat: CRITICAL
        self._send(self.mav.heartbeat_send, 1, 3, base, self.vehicle.mode_number, status)

    def send_position(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        lat, lon, alt = self.position_geo()
        rel = u - (self.flight.home[2] if self.flight else 0.0)
        hdg = int(round(math.degrees(psi) % 360.0 * 100)) % 36000
        self._send(self.mav.global_position_int_send, self._boot_ms(), round(lat * 1e7), round(lon * 1e7),
                   round(alt * 1000), round(rel * 1000), round(vn * 100), round(ve * 100), round(-climb * 100), hdg)

    def send_local_position(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        h = self.flight.home if self.flight else (0.0, 0.0, 0.0)
        self._send(self.mav.local_position_ned_send, self._boot_ms(), n - h[1], e - h[0], -(u - h[2]), vn, ve, -climb)

    def send_attitude(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        bank = self.flight.ac.bank_rad if self.flight else 0.0
        v = max(math.hypot(vn, ve), 0.1)
        self._send(self.mav.attitude_send, self._boot_ms(), bank, math.atan2(climb, v), _wrap_pi(psi), 0.0, 0.0, 0.0)

    def send_vfr_hud(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        alt = self.position_geo()[2]
        throttle = 0 if not self.armed or self.landed else (100 if self.flight and self.flight.ac.takeoff else 50)
        self._send(self.mav.vfr_hud_send, eas, math.hypot(vn, ve), int(round(math.degrees(psi))) % 360, throttle, alt,
                   climb)

    def send_nav_controller(self) -> None:
        """NAV_CONTROLLER_OUTPUT as ``GCS_MAVLINK_Plane::send_nav_controller_output``: not in MANUAL; the
        demanded bank, the bearing and distance to the current target."""
        f = self.flight
        if self.mode == "MANUAL" or f is None:
            return
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        tn, te, tu = f.runner.next
        bearing = int(round(math.degrees(math.atan2(te - e, tn - n)))) % 360
        wp_dist = min(int(math.hypot(tn - n, te - e)), 65535)
        self._send(self.mav.nav_controller_output_send, math.degrees(f.ac.bank_rad), 0.0,
                   int(round(math.degrees(psi))) % 360, bearing, wp_dist, tu - u, 0.0, 0.0)

    def send_gps(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        lat, lon, alt = self.position_geo()
        gs = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) % 36000 if gs > 0.1 else 0
        self._send(self.mav.gps_raw_int_send, int(self.sim_t_s * 1e6), 3, round(lat * 1e7), round(lon * 1e7),
                   round(alt * 1000), 121, 200, round(gs * 100), cog, 10)

    def send_mission_current(self) -> None:
        seq = self.flight.current_seq if self.flight is not None and self.flight.current_seq is not None else 0
        total = len(self.protocol.mission)
        self._send(self.mav.mission_current_send, seq, total)

    def send_sys_status(self) -> None:
        b = self.battery
        self._send(self.mav.sys_status_send, _SENSORS, _SENSORS, _SENSORS, 100, round(b.voltage_v * 1000),
                   round(b.current_a * 100), b.remaining_pct, 0, 0, 0, 0, 0, 0)

    def send_battery_status(self) -> None:
        """BATTERY_STATUS as ``GCS_MAVLINK::send_battery_status``: the pack's voltage in the first cell, the
        consumed charge [mAh] and energy [hJ], the remaining %."""
        b = self.battery
        cells = [min(round(b.voltage_v * 1000), 65534)] + [65535] * 9
        self._send(self.mav.battery_status_send, 0, 1, 0, 32767, cells, round(b.current_a * 100),
                   round(b.consumed_mah), round(b.consumed_mah * b.voltage_v * 3.6 / 100), b.remaining_pct)

    def send_system_time(self) -> None:
        self._send(self.mav.system_time_send, int((self.utc_boot_s + self.sim_t_s) * 1e6), self._boot_ms())

    def send_home(self) -> None:
        """HOME_POSITION and GPS_GLOBAL_ORIGIN, as ``AP_AHRS::set_home`` sends them together."""
        lat, lon, alt = self.home
        self._send(self.mav.home_position_send, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0.0, 0.0, 0.0,
                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        self._send(self.mav.gps_global_origin_send, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                   int(self.sim_t_s * 1e6))

    def send_version(self) -> None:
        # MISSION_FLOAT | PARAM_FLOAT | MISSION_INT | COMMAND_INT | SET_POSITION_TARGET_GLOBAL_INT | MAVLINK2 |
        # MISSION_FENCE | MISSION_RALLY
        caps = 1 | 2 | 4 | 8 | 256 | 8192 | 16384 | 32768
        version = (4 << 24) | (7 << 16) | (0 << 8) | 255
        self._send(self.mav.autopilot_version_send, caps, version, 0, 0, 0, list(b"uavplan\0"), [0] * 8, [0] * 8,
                   0, 0, struct.unpack("<Q", b"uavplsim")[0])

    # -- answered on request ---------------------------------------------------------------------------------
    def request_message(self, msg_id: int) -> int:
        senders = {148: self.send_version, 242: self.send_home, 0: self.send_heartbeat, **self.senders}
        fn = senders.get(msg_id)
        if fn is None:
            return UNSUPPORTED
        fn()
        return ACCEPTED


class ParamServer:
    """The parameter protocol of the vehicle's ArduPilot parameters (``GCS_Param.cpp``'s behaviour)."""

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle

    def names(self) -> list[str]:
        """The names served, as ArduPilot's: the model's ArduPilot parameters, not its ``PERF_*`` airframe
        performance (no vehicle has those); SITL's SIM_ARSPD_RATIO (= PERF_ARSPD_RATIO) when the simulated
        pitot is SITL's (PERF_ARSPD_EAS2TAS = 1), as real SITL has it."""
        names = [f.name for f in fields(AutopilotParams) if not f.name.startswith("PERF_") and len(f.name) <= 16]
        if self.vehicle.params.PERF_ARSPD_EAS2TAS == 1.0:
            names += list(SITL_ALIASES)
        return names + list(self.vehicle.core.fence_params)

    def send(self, k: int, *, index: int | None = None) -> None:
        """PARAM_VALUE of parameter ``k``; ``index`` is the param_index sent (ArduPilot echoes the request's:
        65535, i.e. -1, for a request by name)."""
        names = self.names()
        name = names[k]
        fence = self.vehicle.core.fence_params
        value = float(fence[name] if name in fence else getattr(self.vehicle.params, SITL_ALIASES.get(name, name)))
        self.vehicle._send(self.vehicle.mav.param_value_send, name.encode(), value, 9, len(names),
                           k if index is None else index)

    def request_read(self, name: str, index: int) -> None:
        """By index (``index`` >= 0) or by name; a name the vehicle does not have gets no answer (ArduPilot
        before 4.7)."""
        names = self.names()
        if index >= 0:
            if index < len(names):
                self.send(index)
        elif name in names:
            self.send(names.index(name), index=PARAM_INDEX_BY_NAME)

    def set(self, name: str, value: float) -> None:
        names = self.names()
        if name not in names:
            return
        if name in self.vehicle.core.fence_params:          # kept and answered; the simulator does not enforce it
            if math.isfinite(value):
                self.vehicle.core.fence_params[name] = float(value)
            self.send(names.index(name))
            return
        field = SITL_ALIASES.get(name, name)
        lo, hi, lo_open = PARAM_RANGES.get(field, (-math.inf, math.inf, False))
        if math.isfinite(value) and (lo < value or (not lo_open and value == lo)) and value <= hi:
            try:
                self.vehicle.set_params(replace(self.vehicle.params, **{field: value}))
            except InputError as exc:
                self.vehicle._statustext(4, str(exc)[:50])
        self.send(names.index(name))


def _param_id(msg) -> str:
    pid = msg.param_id
    return (pid.decode(errors="replace") if isinstance(pid, bytes) else pid).rstrip("\x00")


def handle_message(vehicle, msg) -> None:
    """Decode one message from a ground station (not the mission protocol's: the endpoint answers those) and act
    on the vehicle: commands (COMMAND_LONG / _INT, acknowledged), SET_MODE, MISSION_SET_CURRENT, the parameter
    protocol, REQUEST_DATA_STREAM, TIMESYNC."""
    kind = msg.get_type()
    src = (msg.get_srcSystem(), msg.get_srcComponent())
    if kind == "COMMAND_LONG":
        result = vehicle._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                             msg.param6, msg.param7], None)
        vehicle._send(vehicle.mav.command_ack_send, msg.command, result, 0, 0, *src)
    elif kind == "COMMAND_INT":
        result = vehicle._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z],
                               (msg.x / 1e7, msg.y / 1e7, msg.z))
        vehicle._send(vehicle.mav.command_ack_send, msg.command, result, 0, 0, *src)
    elif kind == "SET_MODE":
        vehicle._set_mode(msg.custom_mode)
    elif kind == "MISSION_SET_CURRENT":
        vehicle._set_current(msg.seq)
    elif kind == "PARAM_REQUEST_LIST":
        for k in range(len(vehicle.param_server.names())):
            vehicle.param_server.send(k)
    elif kind == "PARAM_REQUEST_READ":
        vehicle.param_server.request_read(_param_id(msg), msg.param_index)
    elif kind == "PARAM_SET":
        vehicle.param_server.set(_param_id(msg), float(msg.param_value))
    elif kind == "REQUEST_DATA_STREAM":
        vehicle.tx.request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
    elif kind == "TIMESYNC":
        if msg.tc1 == 0:           # a ground station's request: answered as ArduPilot does (GCS_Common.cpp)
            vehicle._send(vehicle.mav.timesync_send, max(1, int(vehicle.sim_t_s * 1e9)), msg.ts1)
        elif vehicle.lockstep is not None:
            vehicle.lockstep.answered(msg.tc1, msg.ts1, time.monotonic())
