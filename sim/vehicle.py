"""``uavplan sim-vehicle``: the project's fixed-wing simulator served as a MAVLink vehicle.

It looks to a ground station like ArduPlane: HEARTBEAT as an ArduPilot fixed wing (type 1,
autopilot 3, ArduPlane's custom mode numbers), ArduPilot's mission protocol reply by reply
(:class:`mission_io.ardupilot_protocol.ArduPilotMissionProtocol` behind
:class:`mission_io.vehicle_side.VehicleEndpoint`, the code the upload tests' double runs), the
parameter protocol over the model's ArduPilot parameters as ArduPilot answers it (no ``PERF_*``
name, which no vehicle has; SITL's SIM_ARSPD_RATIO while it simulates SITL's pitot; no answer to a
name it does not have), and the commands a ground station and ``uavplan fly`` use:

* ``COMPONENT_ARM_DISARM`` (400) — arming is refused, with a ``PreArm:`` STATUSTEXT, when the
  stored mission cannot be flown by the simulator; disarming in flight needs ArduPilot's force
  code 21196.
* ``DO_SET_MODE`` (176) and ``SET_MODE`` — MANUAL, CIRCLE, FBWA, AUTO, RTL, LOITER, GUIDED (and the
  other ArduPlane numbers: without a pilot they circle where they are).  ``MISSION_START`` (300)
  sets AUTO.  ``NAV_RETURN_TO_LAUNCH`` (20) sets RTL.
* ``DO_CHANGE_SPEED`` (178) — a new airspeed, ignored outside [AIRSPEED_MIN, AIRSPEED_MAX] as
  ArduPlane does (ACK FAILED); the next mission DO_CHANGE_SPEED replaces it.
* ``DO_SET_MISSION_CURRENT`` (224) and ``MISSION_SET_CURRENT``; ``DO_REPOSITION`` (192, GUIDED
  to a point); ``SET_MESSAGE_INTERVAL`` (511), ``REQUEST_MESSAGE`` (512),
  ``REQUEST_AUTOPILOT_CAPABILITIES`` (520), ``GET_HOME_POSITION`` (410); others: UNSUPPORTED.
  ``SET_MESSAGE_INTERVAL`` of GLOBAL_POSITION_INT sets the position telemetry interval.

Telemetry runs on simulated time like SITL's scheduler: GLOBAL_POSITION_INT, VFR_HUD (EAS as
airspeed, as ArduPilot) and ATTITUDE at ``telemetry_hz`` (but at most 40 a wall second: at a
high ``--speedup`` the simulated interval grows, so that a ground station keeps up);
HEARTBEAT, SYS_STATUS, SYSTEM_TIME, GPS_RAW_INT and MISSION_CURRENT at 1 Hz (MISSION_CURRENT
also on each change); HOME_POSITION every 5 s; MISSION_ITEM_REACHED on each completed command;
STATUSTEXT on events; TIMESYNC requests answered with the simulated time since boot [ns], as ArduPilot
answers them.  ``time_boot_ms`` is simulated time: at ``--speedup N`` it runs N times
faster than the wall clock, as in ArduPilot SITL; SYSTEM_TIME's UTC is the host's at boot plus
simulated time.

``lockstep=True`` (``--lockstep``): the simulated clock is held by the ground station — see
:mod:`sim.lockstep` — so a closed loop flies the same on a loaded machine; ``speedup`` is then an upper bound.

The flight is :class:`uavplan.arduplane.flight.Flight` — the same model ``uavplan check`` flies — started at
arming.  Uploading a new mission while armed takes effect at the next disarm (said by
STATUSTEXT).  After the last command the aircraft circles where it is; RTL circles home at
RTL_ALTITUDE; NAV_LAND disarms on the ground.
"""

from __future__ import annotations

import functools
import math
import struct
import time
from dataclasses import fields, replace

from mission_io.ardupilot_protocol import ArduPilotMissionProtocol
from mission_io.vehicle_side import HANDLED, VehicleEndpoint
from sim.battery import SimBattery
from sim.lockstep import LockStep
from uavplan.arduplane.flight import SUPPORTED_COMMANDS, Flight, flight_air
from uavplan.arduplane.mission import MAV_CMD, Mission, MissionItem, home_item, is_nav_command
from uavplan.errors import InputError
from uavplan.model.weather import Air
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import PARAM_RANGES, SITL_ALIASES, AutopilotParams

__all__ = ["SimVehicle", "PLANE_MODES", "MODE_NAMES", "SITL_HOME", "mission_from_rows"]

PLANE_MODES = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
               "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
"""ArduPlane's custom mode numbers (``ArduPlane/mode.h``)."""
MODE_NAMES = {v: k for k, v in PLANE_MODES.items()}
SITL_HOME = (-35.363262, 149.165237, 584.0)
"""ArduPilot SITL's default home (CMAC): latitude, longitude [deg], altitude AMSL [m]."""

FORCE_DISARM = 21196.0
MAX_WALL_HZ = 40.0
STREAMS = {2: (1, 42, 24, 62), 6: (33, 32), 10: (30,), 11: (74,), 12: (168, 2, 147)}
"""ArduPlane's telemetry streams (``GCS_MAVLink_Parameters.cpp``), by MAV_DATA_STREAM id, with the messages
of each the simulator produces: EXTENDED_STATUS (SYS_STATUS, MISSION_CURRENT, GPS_RAW_INT,
NAV_CONTROLLER_OUTPUT), POSITION (GLOBAL_POSITION_INT, LOCAL_POSITION_NED), EXTRA1 (ATTITUDE), EXTRA2
(VFR_HUD), EXTRA3 (WIND, SYSTEM_TIME, BATTERY_STATUS: ArduPlane's ``STREAM_EXTRA3_msgs``)."""
BATTERY_PERIOD_S = 0.2
"""How often [s, simulated] the battery integrates the energy model's current (ArduPlane's monitor reads at
10 Hz; the current changes with the flight's seconds-long manoeuvres)."""
DEFAULT_STREAM_HZ = 1.0
"""ArduPlane's default rate of every stream above (SRn_* / MAVn_*): 1 Hz until a ground station asks."""
HOME_PERIOD_DISARMED_S = 6.0
"""``Plane::update_home``: while disarmed, home follows the GPS at most every 5 s from the 1 Hz loop — a
HOME_POSITION (and GPS_GLOBAL_ORIGIN) every 6 s; once more at arming; none in flight unless asked."""
COMMAND_NAMES = {16: "WP", 20: "RTL", 21: "Land", 22: "Takeoff", 178: "ChangeSpeed", 189: "LandStart"}
"""``AP_Mission::Mission_Command::type()`` of the commands simulated: the "Mission: N WP" STATUSTEXT."""
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x10 | 0x20 | 0x200000   # gyro, accel, mag, baro, airspeed, GPS, AHRS
PARAM_INDEX_BY_NAME = 65535
"""PARAM_VALUE's param_index (uint16) answering a request by name: ArduPilot echoes the request's -1."""


def _param_id(msg) -> str:
    pid = msg.param_id
    return (pid.decode(errors="replace") if isinstance(pid, bytes) else pid).rstrip("\x00")


def mission_from_rows(rows: list[tuple], home: tuple[float, float, float]) -> Mission:
    """The stored mission (the protocol's rows; row 0 is home) as a :class:`Mission`."""
    items = []
    for r in rows[1:]:
        seq, cmd, frame, p1, p2, p3, p4, x, y, z, auto = r
        positional = is_nav_command(cmd) or cmd == MAV_CMD["DO_LAND_START"]
        lat, lon = (x / 1e7, y / 1e7) if positional else (None, None)
        items.append(MissionItem(command=int(cmd), frame=int(frame), param1=p1, param2=p2, param3=p3, param4=p4,
                                 latitude_deg=lat, longitude_deg=lon, altitude_m=float(z) if positional else None,
                                 autocontinue=bool(auto)))
    return Mission(items=tuple(items), home=home_item(*home, current=True), flavour="ardupilot", vehicle_type=1)


class SimVehicle:
    """A simulated ArduPlane on a MAVLink link; ``run()`` serves it until ``stop()`` or ``duration_s``."""

    def __init__(self, url: str, params: AutopilotParams, *, home: tuple[float, float, float] = SITL_HOME,
                 speedup: float = 1.0, wind_en_m_s=None, air: Air | None = None, launch_heading_deg: float = 0.0,
                 system_id: int = 1, telemetry_hz: float = DEFAULT_STREAM_HZ, dt_s: float = 0.02, log=None,
                 lockstep: bool = False, battery_drain: float = 1.0):
        if not 0.01 <= speedup <= 1000.0:
            raise InputError(f"--speedup {speedup!r}: must be within [0.01, 1000]")
        self.params = params
        self.home = tuple(float(v) for v in home)
        self.frame = LocalFrame(*self.home)
        self.protocol = ArduPilotMissionProtocol(home=(round(self.home[0] * 1e7), round(self.home[1] * 1e7),
                                                       self.home[2]))
        self.endpoint = VehicleEndpoint(url, self.protocol, system_id=system_id)
        self.mav = self.endpoint.mav
        self.speedup = float(speedup)
        self.air = flight_air(air, wind_en_m_s)      # the true air: the scenario's weather, or a constant wind
        self.launch_heading_deg = float(launch_heading_deg)
        # every stream at telemetry_hz simulated (ArduPlane: 1 Hz) until a ground station asks for another
        # rate, but no message more than MAX_WALL_HZ per wall second: a ground station parses a few
        # thousand messages a second, and a flooded UDP socket drops the command acknowledgements
        self.interval_s: dict[int, float] = {m: 1.0 / telemetry_hz for ids in STREAMS.values() for m in ids}
        self._default_interval_s = dict(self.interval_s)
        self.dt_s = dt_s
        self.log = log or (lambda text: None)
        self.mode = "MANUAL"
        self.armed = False
        self.flight: Flight | None = None
        self.flight_changes = -1       # endpoint.mission_changes the flight was built from
        self.sim_t_s = 0.0             # since boot
        self.arm_t_s: float | None = None
        self.landed = False
        self.utc_boot_s = time.time()
        self._stop = False
        self._due: dict[str, float] = {}
        self._last_seq_sent: int | None = None
        self.lockstep = LockStep() if lockstep else None     # simulated time held by the ground station's answers
        self._locked = False
        try:
            self.battery = SimBattery(params, drain=battery_drain)  # consumed from the energy model, x drain
        except ValueError as exc:
            raise InputError(f"--battery-drain: {exc}") from None
        self._battery_due_s = 0.0

    # -- the loop ------------------------------------------------------------------------
    def stop(self) -> None:
        self._stop = True

    def run(self, duration_s: float | None = None) -> None:
        wall0 = start = time.monotonic()
        try:
            while not self._stop:
                now = time.monotonic()
                if duration_s is not None and now - start >= duration_s:
                    break
                target = (now - wall0) * self.speedup
                if self.lockstep is not None:
                    locked = self.lockstep.locked(now)
                    if locked and not self._locked:     # the free clock's sparse schedule ends: every stream now
                        self._due = {key: min(due_s, self.sim_t_s) for key, due_s in self._due.items()}
                    self._locked = locked
                    held = self.lockstep.limit(target, now)
                    if held < target:      # waiting for the ground station: no burst to catch up afterwards
                        wall0 += (target - held) / self.speedup
                        target = held
                n = 0
                while self.sim_t_s + self.dt_s <= target and n < 2000:
                    self._step()
                    self._telemetry(self.sim_t_s)
                    n += 1
                if n == 2000:      # cannot keep up: the simulated clock slips rather than starve the link
                    wall0 += (target - self.sim_t_s) / self.speedup
                if self.lockstep is not None:
                    ts1_ns = self.lockstep.request(self.sim_t_s, now)
                    if ts1_ns is not None:
                        self._send(self.mav.timesync_send, 0, ts1_ns)
                msg = self.endpoint.poll(time.monotonic, 0.002)
                for _ in range(50):            # what else is waiting, without blocking
                    if msg is None:
                        break
                    if msg is not HANDLED:
                        self._handle(msg)
                    msg = self.endpoint.poll(time.monotonic, 0.0)
        finally:
            self.endpoint.close()

    def on_ground(self) -> bool:
        """Before the takeoff roll lifts off, or after landing."""
        f = self.flight
        return f is None or self.landed or (f.ac.takeoff is not None and not f.ac.takeoff.airborne)

    def _step(self) -> None:
        self.sim_t_s += self.dt_s
        f = self.flight
        if f is None or not self.armed or not f.active:
            return
        if self.mode != "AUTO" and self.on_ground():
            return                  # on the runway outside AUTO: nothing moves
        done = f.step()
        if self.sim_t_s >= self._battery_due_s:
            self._battery_due_s = self.sim_t_s + BATTERY_PERIOD_S
            self._update_battery()
        if f.ended == "landed":
            self.landed = True
            self.armed = False
            self._statustext(6, "Landed; disarmed")
            self._send_heartbeat()
            return
        if done:
            seq = f.current_seq
            self._say_completed(seq)
            self._send(self.mav.mission_item_reached_send, self._reached_index(seq))
            f.complete()
            self._say_started(seq + 1, f.current_seq)
            if not f.active:
                # Plane::exit_mission_callback
                self._statustext(6, "Mission complete, changing mode to RTL")
                self.mode = "RTL"
                f.return_to_launch()

    def _say_completed(self, seq: int) -> None:
        """ArduPlane's STATUSTEXT as a NAV command completes (``commands_logic.cpp``)."""
        f = self.flight
        cmd = int(self.protocol.mission[seq][1])
        if cmd == MAV_CMD["NAV_TAKEOFF"]:
            self._statustext(6, f"Takeoff complete at {f.ac.up_m - f.home[2]:.2f}m")
        elif cmd == MAV_CMD["NAV_WAYPOINT"] and seq in f.waypoints:
            wp = f.waypoints[seq]
            tn, te, _ = f.runner.next
            dist = int(math.hypot(tn - f.ac.north_m, te - f.ac.east_m))
            self._statustext(6, f"{'Reached' if wp.how == 'radius' else 'Passed'} waypoint #{seq} dist {dist}m")

    def _say_auto_start(self, airborne: bool) -> None:
        """Entering AUTO starts the mission's current command (on the ground: its first)."""
        rows = self.protocol.mission
        if self.flight is not None and airborne and self.flight.current_seq is not None:
            seq = self.flight.current_seq
        else:
            seq = next((k for k in range(1, len(rows)) if is_nav_command(int(rows[k][1]))), None)
        if seq is not None:
            self._statustext(6, f"Mission: {seq} {COMMAND_NAMES.get(int(rows[seq][1]), str(int(rows[seq][1])))}")

    def _say_started(self, first: int, nav_seq: int | None) -> None:
        """``AP_Mission::start_command``'s "Mission: N Type" for the DO items from ``first`` and the NAV item
        ``nav_seq`` started after them; an accepted DO_CHANGE_SPEED also says "Set airspeed N m/s"."""
        rows = self.protocol.mission
        last = nav_seq if nav_seq is not None else len(rows) - 1
        for k in range(max(first, 1), last + 1):
            cmd, p1, p2 = int(rows[k][1]), rows[k][3], rows[k][4]
            self._statustext(6, f"Mission: {k} {COMMAND_NAMES.get(cmd, str(cmd))}")
            if cmd == MAV_CMD["DO_CHANGE_SPEED"] and int(p1) == 0 and \
                    self.params.AIRSPEED_MIN <= p2 <= self.params.AIRSPEED_MAX:
                self._statustext(6, f"Set airspeed {int(p2)} m/s")

    def _reached_index(self, nav_seq: int) -> int:
        """The seq MISSION_ITEM_REACHED carries when NAV item ``nav_seq`` completes, as ArduPilot sends it:
        ``GCS::send_mission_item_reached_message`` keeps *one* index per channel and defers the message,
        and ``Plane::verify_command_callback`` calls it for every completed command — so the DO items
        that run (and complete at once) right after the waypoint overwrite it: the ground station hears
        the last of them, e.g. the leg's DO_CHANGE_SPEED, not the waypoint."""
        rows = self.protocol.mission
        last = nav_seq
        k = nav_seq + 1
        while 0 < k < len(rows) and not is_nav_command(int(rows[k][1])):
            last = k
            k += 1
        return last

    # -- state changes ---------------------------------------------------------------------
    def _build_flight(self) -> str | None:
        """A new flight from the stored mission; the reason when the simulator cannot fly it."""
        mission = mission_from_rows(self.protocol.mission, self.home)
        bad = [i for i, it in enumerate(mission.items, start=1) if it.command not in SUPPORTED_COMMANDS]
        if bad:
            return f"mission item {bad[0]}: command {mission.items[bad[0] - 1].command} is not simulated"
        try:
            self.flight = Flight(mission, self.frame, self.params, air=self.air, dt_s=self.dt_s,
                                 launch_heading_deg=self.launch_heading_deg, live=True)
        except InputError as exc:
            return str(exc)
        self.flight_changes = self.endpoint.mission_changes
        self.landed = False
        return None

    def _arm(self, arm: bool, force: bool) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            reason = self._build_flight()
            if reason is not None:
                self._statustext(3, f"PreArm: {reason}")
                return FAILED
            self.armed = True
            self.arm_t_s = self.sim_t_s
            self._statustext(6, "Throttle armed")      # AP_Arming_Plane::arm
            self._send_home()                           # update_home at arming
            self._send_heartbeat()      # the armed state at once, also when free running spaces the heartbeats
            return ACCEPTED
        if self.armed and not self.on_ground() and not force:
            self._statustext(3, "Arm: cannot disarm in flight (force with 21196)")
            return FAILED
        self.armed = False
        self._statustext(6, "Throttle disarmed")
        self._send_heartbeat()
        return ACCEPTED

    def _set_mode(self, number: int) -> int:
        name = MODE_NAMES.get(int(number))
        if name is None:
            return FAILED
        f = self.flight
        airborne = self.armed and not self.on_ground()
        if name == "AUTO" and f is not None and self.armed and self.mode != "AUTO" and airborne:
            if not f.resume():
                f.loiter()
        elif name == "RTL" and airborne:
            f.return_to_launch()
        elif name not in ("AUTO", "RTL") and airborne:
            f.loiter()
        if name == "AUTO" and self.mode != "AUTO":
            self._say_auto_start(airborne)
        self.mode = name
        self._send_heartbeat()
        return ACCEPTED

    # -- messages --------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        kind = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "COMMAND_LONG":
            result = self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                                 msg.param6, msg.param7], None)
            self._send(self.mav.command_ack_send, msg.command, result, 0, 0, *src)
        elif kind == "COMMAND_INT":
            result = self._command(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z],
                                   (msg.x / 1e7, msg.y / 1e7, msg.z))
            self._send(self.mav.command_ack_send, msg.command, result, 0, 0, *src)
        elif kind == "SET_MODE":
            self._set_mode(msg.custom_mode)
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)
        elif kind == "PARAM_REQUEST_LIST":
            for k in range(len(self._param_names())):
                self._send_param(k)
        elif kind == "PARAM_REQUEST_READ":
            self._param_request_read(_param_id(msg), msg.param_index)
        elif kind == "PARAM_SET":
            self._param_set(_param_id(msg), float(msg.param_value))
        elif kind == "REQUEST_DATA_STREAM":
            self._request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:           # a ground station's request: answered as ArduPilot does (GCS_Common.cpp)
                self._send(self.mav.timesync_send, max(1, int(self.sim_t_s * 1e9)), msg.ts1)
            elif self.lockstep is not None:
                self.lockstep.answered(msg.tc1, msg.ts1, time.monotonic())

    def _command(self, cmd: int, p: list, position) -> int:
        cmd = int(cmd)
        if cmd == 400:
            return self._arm(p[0] >= 0.5, abs(p[1] - FORCE_DISARM) < 0.5)
        if cmd == 176:
            return self._set_mode(int(p[1]))
        if cmd == 300:
            return self._set_mode(PLANE_MODES["AUTO"])
        if cmd == 20:
            return self._set_mode(PLANE_MODES["RTL"])
        if cmd == 178:
            if self.flight is None:
                self._build_flight()
            if self.flight is None:
                return FAILED
            ok = self.flight.change_speed(float(p[1]), float(p[0]))
            if not ok:
                self._statustext(4, f"Airspeed {p[1]:g} m/s ignored: outside [AIRSPEED_MIN, AIRSPEED_MAX]")
            return ACCEPTED if ok else FAILED
        if cmd == 224:
            return self._set_current(int(p[0]))
        if cmd == 192 and position is not None:
            f = self.flight
            if f is None or not self.armed or self.landed:
                return TEMPORARILY_REJECTED
            e, n, u = self.frame.geodetic_to_local(position[0], position[1], self.home[2] + position[2])
            self.mode = "GUIDED"
            f.loiter((float(n), float(e), float(u)))
            return ACCEPTED
        if cmd == 410:
            self._send_home()
            return ACCEPTED
        if cmd == 511:
            return self._set_interval(int(p[0]), float(p[1]))
        if cmd == 512:
            return self._request_message(int(p[0]))
        if cmd == 520:
            self._send_version()
            return ACCEPTED
        return UNSUPPORTED

    def _request_message(self, msg_id: int) -> int:
        senders = {148: self._send_version, 242: self._send_home, 0: self._send_heartbeat, **self._senders}
        fn = senders.get(msg_id)
        if fn is None:
            return UNSUPPORTED
        fn()
        return ACCEPTED

    def _set_current(self, seq: int) -> int:
        if not 0 <= seq < len(self.protocol.mission):
            return DENIED
        if self.flight is not None and self.armed and self.mode == "AUTO":
            if not self.flight.resume(max(seq, 1), mode_change=False):
                return FAILED
        self._send_mission_current()
        return ACCEPTED

    # -- parameters ------------------------------------------------------------------------
    def _param_names(self) -> list[str]:
        """The names served, as ArduPilot's: the model's ArduPilot parameters, not its ``PERF_*`` airframe
        performance (no vehicle has those); SITL's SIM_ARSPD_RATIO (= PERF_ARSPD_RATIO) when the simulated
        pitot is SITL's (PERF_ARSPD_EAS2TAS = 1), as real SITL has it."""
        names = [f.name for f in fields(AutopilotParams) if not f.name.startswith("PERF_") and len(f.name) <= 16]
        if self.params.PERF_ARSPD_EAS2TAS == 1.0:
            names += list(SITL_ALIASES)
        return names

    def _send_param(self, k: int, *, index: int | None = None) -> None:
        """PARAM_VALUE of parameter ``k``; ``index`` is the param_index sent (ArduPilot echoes the request's:
        65535, i.e. -1, for a request by name)."""
        names = self._param_names()
        name = names[k]
        value = float(getattr(self.params, SITL_ALIASES.get(name, name)))
        self._send(self.mav.param_value_send, name.encode(), value, 9, len(names), k if index is None else index)

    def _param_request_read(self, name: str, index: int) -> None:
        """By index (``index`` >= 0) or by name; a name the vehicle does not have gets no answer (ArduPilot
        before 4.7)."""
        names = self._param_names()
        if index >= 0:
            if index < len(names):
                self._send_param(index)
        elif name in names:
            self._send_param(names.index(name), index=PARAM_INDEX_BY_NAME)

    def _param_set(self, name: str, value: float) -> None:
        names = self._param_names()
        if name not in names:
            return
        field = SITL_ALIASES.get(name, name)
        lo, hi, lo_open = PARAM_RANGES.get(field, (-math.inf, math.inf, False))
        if math.isfinite(value) and (lo < value or (not lo_open and value == lo)) and value <= hi:
            try:
                self.params = replace(self.params, **{field: value})
            except InputError as exc:
                self._statustext(4, str(exc)[:50])
            else:
                self.battery.params = self.params
                if self.flight is not None:
                    self.flight.p = self.flight.runner.p = self.params
        self._send_param(names.index(name))

    # -- telemetry -------------------------------------------------------------------------
    def _send(self, fn, *args, **kw) -> None:
        self.endpoint.send(fn, *args, **kw)

    def _statustext(self, severity: int, text: str) -> None:
        self.log(text)
        self._send(self.mav.statustext_send, severity, text.encode()[:50])

    def _boot_ms(self) -> int:
        return int(self.sim_t_s * 1000.0) & 0xFFFFFFFF

    def state_neu(self) -> tuple[float, float, float, float, float, float, float, float]:
        """(north, east, up [m], vn, ve, climb [m/s], EAS [m/s], heading [rad]) now."""
        f = self.flight
        if f is None:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(self.launch_heading_deg)
        ac = f.ac
        vn, ve = f.ground_velocity() if (self.armed or ac.speed.airspeed_m_s > 0) else (0.0, 0.0)
        return ac.north_m, ac.east_m, ac.up_m, vn, ve, ac.climb_m_s, ac.reported_airspeed_m_s(self.params), ac.heading_rad

    def position_geo(self) -> tuple[float, float, float]:
        n, e, u = self.state_neu()[:3]
        lat, lon, alt = self.frame.local_to_geodetic(e, n, u)
        return float(lat), float(lon), float(alt)

    def _update_battery(self) -> None:
        """The battery's current now (the energy model at the flight's airspeed, climb and bank; full throttle on
        the takeoff), and its failsafe: past BATT_LOW_MAH / BATT_CRT_MAH the vehicle says so and acts as
        BATT_FS_*_ACT says (RTL; land: RTL, which the simulator flies home)."""
        f = self.flight
        which = self.battery.update_flight(self.sim_t_s, f.ac, drawing=self.armed and not self.landed)
        if which is None:
            return
        self._statustext(2 if which == "critical" else 4, self.battery.status_text(which))
        action = self.battery.action(which)
        if action in ("RTL", "land") and self.mode not in ("RTL",) and not self.on_ground():
            self._statustext(6, f"Battery failsafe: {action}, changing mode to RTL")
            self.mode = "RTL"
            f.return_to_launch()
            self._send_heartbeat()

    def _telemetry(self, now: float) -> None:
        def due(key, period: float) -> bool:
            if now >= self._due.get(key, 0.0):
                self._due[key] = now + period
                return True
            return False

        # free running, no message more than MAX_WALL_HZ a wall second; locked, the ground station paces the clock
        floor_s = 0.0 if self._locked else self.speedup / MAX_WALL_HZ
        if due("hb", max(1.0, floor_s)):
            self._send_heartbeat()
        if not self.armed and due("home", HOME_PERIOD_DISARMED_S):
            self._send_home()            # Plane::update_home while disarmed
        senders = self._senders
        for msg_id, interval in self.interval_s.items():
            if interval > 0.0 and due(msg_id, max(interval, floor_s)):
                senders[msg_id]()

    @functools.cached_property
    def _senders(self) -> dict:
        return {1: self._send_sys_status, 42: self._send_mission_current, 24: self._send_gps,
                62: self._send_nav_controller, 33: self._send_position, 32: self._send_local_position,
                30: self._send_attitude, 74: self._send_vfr_hud, 168: self._send_wind, 2: self._send_system_time,
                147: self._send_battery_status}

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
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

    def _request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        """REQUEST_DATA_STREAM as ``GCS_MAVLINK::handle_request_data_stream``: one stream's rate, or all (0)."""
        if start not in (0, 1):
            return
        hz = float(rate_hz) if start == 1 else 0.0
        for sid, ids in STREAMS.items():
            if stream_id in (0, sid):
                for m in ids:
                    self.interval_s[m] = 1.0 / hz if hz > 0 else 0.0
                    self._due.pop(m, None)

    def _send_wind(self) -> None:
        """WIND (168) as ``GCS_MAVLINK_Plane::send_wind``: direction ``degrees(atan2f(-wind.y, -wind.x))`` of the
        NED wind (where it blows from, -180..180), speed ``wind.length()``, ``speed_z`` = ``wind.z``.  ArduPlane
        sends its AHRS estimate, zero until it flies; the simulator sends the true wind at the aircraft
        (the estimate converged)."""
        airborne = self.flight is not None and self.armed and not self.landed and (
            self.flight.ac.takeoff is None or self.flight.ac.takeoff.airborne)
        east = north = 0.0
        if airborne:
            east, north = self.air.wind_en_m_s(self.home[2] + self.state_neu()[2])
        self._send(self.mav.wind_send, math.degrees(math.atan2(-east, -north)), math.hypot(east, north), 0.0)

    def _send_heartbeat(self) -> None:
        base = 1 | 64                                        # custom mode, manual input enabled
        if self.armed:
            base |= 128
        if self.mode in ("AUTO", "RTL", "LOITER", "GUIDED", "CIRCLE", "TAKEOFF"):
            base |= 4 | 8 | 16
        elif self.mode not in ("MANUAL", "ACRO", "TRAINING"):
            base |= 16
        status = 5 if self.battery.failsafe else (4 if self.armed else 3)   # Plane::send_heartbeat: CRITICAL
        self._send(self.mav.heartbeat_send, 1, 3, base, PLANE_MODES[self.mode], status)

    def _send_position(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        lat, lon, alt = self.position_geo()
        rel = u - (self.flight.home[2] if self.flight else 0.0)
        hdg = int(round(math.degrees(psi) % 360.0 * 100)) % 36000
        self._send(self.mav.global_position_int_send, self._boot_ms(), round(lat * 1e7), round(lon * 1e7),
                   round(alt * 1000), round(rel * 1000), round(vn * 100), round(ve * 100), round(-climb * 100), hdg)

    def _send_local_position(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        h = self.flight.home if self.flight else (0.0, 0.0, 0.0)
        self._send(self.mav.local_position_ned_send, self._boot_ms(), n - h[1], e - h[0], -(u - h[2]), vn, ve, -climb)

    def _send_attitude(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        bank = self.flight.ac.bank_rad if self.flight else 0.0
        v = max(math.hypot(vn, ve), 0.1)
        self._send(self.mav.attitude_send, self._boot_ms(), bank, math.atan2(climb, v), _wrap_pi(psi), 0.0, 0.0, 0.0)

    def _send_vfr_hud(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        alt = self.position_geo()[2]
        throttle = 0 if not self.armed or self.landed else (100 if self.flight and self.flight.ac.takeoff else 50)
        self._send(self.mav.vfr_hud_send, eas, math.hypot(vn, ve), int(round(math.degrees(psi))) % 360, throttle, alt,
                   climb)

    def _send_nav_controller(self) -> None:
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

    def _send_gps(self) -> None:
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        lat, lon, alt = self.position_geo()
        gs = math.hypot(vn, ve)
        cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) % 36000 if gs > 0.1 else 0
        self._send(self.mav.gps_raw_int_send, int(self.sim_t_s * 1e6), 3, round(lat * 1e7), round(lon * 1e7),
                   round(alt * 1000), 121, 200, round(gs * 100), cog, 10)

    def _send_mission_current(self) -> None:
        seq = self.flight.current_seq if self.flight is not None and self.flight.current_seq is not None else 0
        total = len(self.protocol.mission)
        self._send(self.mav.mission_current_send, seq, total)

    def _send_sys_status(self) -> None:
        b = self.battery
        self._send(self.mav.sys_status_send, _SENSORS, _SENSORS, _SENSORS, 100, round(b.voltage_v * 1000),
                   round(b.current_a * 100), b.remaining_pct, 0, 0, 0, 0, 0, 0)

    def _send_battery_status(self) -> None:
        """BATTERY_STATUS as ``GCS_MAVLINK::send_battery_status``: the pack's voltage in the first cell, the
        consumed charge [mAh] and energy [hJ], the remaining %."""
        b = self.battery
        cells = [min(round(b.voltage_v * 1000), 65534)] + [65535] * 9
        self._send(self.mav.battery_status_send, 0, 1, 0, 32767, cells, round(b.current_a * 100),
                   round(b.consumed_mah), round(b.consumed_mah * b.voltage_v * 3.6 / 100), b.remaining_pct)

    def _send_system_time(self) -> None:
        self._send(self.mav.system_time_send, int((self.utc_boot_s + self.sim_t_s) * 1e6), self._boot_ms())

    def _send_home(self) -> None:
        """HOME_POSITION and GPS_GLOBAL_ORIGIN, as ``AP_AHRS::set_home`` sends them together."""
        lat, lon, alt = self.home
        self._send(self.mav.home_position_send, round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0.0, 0.0, 0.0,
                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)
        self._send(self.mav.gps_global_origin_send, round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
                   int(self.sim_t_s * 1e6))

    def _send_version(self) -> None:
        # MISSION_FLOAT | PARAM_FLOAT | MISSION_INT | COMMAND_INT | SET_POSITION_TARGET_GLOBAL_INT | MAVLINK2 |
        # MISSION_FENCE | MISSION_RALLY
        caps = 1 | 2 | 4 | 8 | 256 | 8192 | 16384 | 32768
        version = (4 << 24) | (7 << 16) | (0 << 8) | 255
        self._send(self.mav.autopilot_version_send, caps, version, 0, 0, 0, list(b"uavplan\0"), [0] * 8, [0] * 8,
                   0, 0, struct.unpack("<Q", b"uavplsim")[0])

    def state_text(self) -> str:
        f = self.flight
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        seq = f.current_seq if f is not None else None
        return (f"t {self.sim_t_s:7.1f} s  {self.mode:<6} {'armed' if self.armed else 'disarmed':<8} seq {seq}  "
                f"alt {u:6.1f} m  EAS {eas:4.1f} m/s  GS {math.hypot(vn, ve):4.1f} m/s  "
                f"battery {self.battery.consumed_mah:5.0f} mAh used {self.battery.current_a:4.1f} A")


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi

