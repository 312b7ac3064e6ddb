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

import math
import time

from mission_io.ardupilot_protocol import ArduPilotMissionProtocol
from mission_io.vehicle_side import HANDLED, VehicleEndpoint
from sim.battery import SimBattery
from sim.lockstep import LockStep
from sim.vehicle_codec import DEFAULT_STREAM_HZ, ParamServer, VehicleTelemetry, handle_message
from uavplan.arduplane.flight import SUPPORTED_COMMANDS, Flight, flight_air
from uavplan.arduplane.mission import MAV_CMD, Mission, MissionItem, home_item, is_nav_command
from uavplan.errors import InputError
from uavplan.model.weather import Air
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams

__all__ = ["SimVehicle", "PLANE_MODES", "MODE_NAMES", "SITL_HOME", "mission_from_rows"]

PLANE_MODES = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
               "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
"""ArduPlane's custom mode numbers (``ArduPlane/mode.h``)."""
MODE_NAMES = {v: k for k, v in PLANE_MODES.items()}
SITL_HOME = (-35.363262, 149.165237, 584.0)
"""ArduPilot SITL's default home (CMAC): latitude, longitude [deg], altitude AMSL [m]."""

FORCE_DISARM = 21196.0
BATTERY_PERIOD_S = 0.2
"""How often [s, simulated] the battery integrates the energy model's current (ArduPlane's monitor reads at
10 Hz; the current changes with the flight's seconds-long manoeuvres)."""
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4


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
        self.tx = VehicleTelemetry(self, telemetry_hz)         # the telemetry streams (sim/vehicle_codec.py)
        self.param_server = ParamServer(self)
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
                        self.tx.resume(self.sim_t_s)
                    self._locked = locked
                    held = self.lockstep.limit(target, now)
                    if held < target:      # waiting for the ground station: no burst to catch up afterwards
                        wall0 += (target - held) / self.speedup
                        target = held
                n = 0
                while self.sim_t_s + self.dt_s <= target and n < 2000:
                    self._step()
                    self.tx.tick(self.sim_t_s)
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
            self.tx.send_heartbeat()
            return
        if done:
            seq = f.current_seq
            self.tx.say_completed(seq)
            self._send(self.mav.mission_item_reached_send, self.tx.reached_index(seq))
            f.complete()
            self.tx.say_started(seq + 1, f.current_seq)
            if not f.active:
                # Plane::exit_mission_callback
                self._statustext(6, "Mission complete, changing mode to RTL")
                self.mode = "RTL"
                f.return_to_launch()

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
            self.tx.send_home()                           # update_home at arming
            self.tx.send_heartbeat()      # the armed state at once, also when free running spaces the heartbeats
            return ACCEPTED
        if self.armed and not self.on_ground() and not force:
            self._statustext(3, "Arm: cannot disarm in flight (force with 21196)")
            return FAILED
        self.armed = False
        self._statustext(6, "Throttle disarmed")
        self.tx.send_heartbeat()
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
            self.tx.say_auto_start(airborne)
        self.mode = name
        self.tx.send_heartbeat()
        return ACCEPTED

    # -- messages --------------------------------------------------------------------------
    def _handle(self, msg) -> None:
        handle_message(self, msg)

    def _command(self, cmd: int, p: list, position) -> int:
        cmd = int(cmd)
        if cmd == MAV_CMD["COMPONENT_ARM_DISARM"]:
            return self._arm(p[0] >= 0.5, abs(p[1] - FORCE_DISARM) < 0.5)
        if cmd == MAV_CMD["DO_SET_MODE"]:
            return self._set_mode(int(p[1]))
        if cmd == MAV_CMD["MISSION_START"]:
            return self._set_mode(PLANE_MODES["AUTO"])
        if cmd == MAV_CMD["NAV_RETURN_TO_LAUNCH"]:
            return self._set_mode(PLANE_MODES["RTL"])
        if cmd == MAV_CMD["DO_CHANGE_SPEED"]:
            if self.flight is None:
                self._build_flight()
            if self.flight is None:
                return FAILED
            ok = self.flight.change_speed(float(p[1]), float(p[0]))
            if not ok:
                self._statustext(4, f"Airspeed {p[1]:g} m/s ignored: outside [AIRSPEED_MIN, AIRSPEED_MAX]")
            return ACCEPTED if ok else FAILED
        if cmd == MAV_CMD["DO_SET_MISSION_CURRENT"]:
            return self._set_current(int(p[0]))
        if cmd == MAV_CMD["DO_REPOSITION"] and position is not None:
            f = self.flight
            if f is None or not self.armed or self.landed:
                return TEMPORARILY_REJECTED
            e, n, u = self.frame.geodetic_to_local(position[0], position[1], self.home[2] + position[2])
            self.mode = "GUIDED"
            f.loiter((float(n), float(e), float(u)))
            return ACCEPTED
        if cmd == MAV_CMD["GET_HOME_POSITION"]:
            self.tx.send_home()
            return ACCEPTED
        if cmd == MAV_CMD["SET_MESSAGE_INTERVAL"]:
            return self.tx.set_interval(int(p[0]), float(p[1]))
        if cmd == MAV_CMD["REQUEST_MESSAGE"]:
            return self.tx.request_message(int(p[0]))
        if cmd == MAV_CMD["REQUEST_AUTOPILOT_CAPABILITIES"]:
            self.tx.send_version()
            return ACCEPTED
        return UNSUPPORTED

    def _set_current(self, seq: int) -> int:
        if not 0 <= seq < len(self.protocol.mission):
            return DENIED
        if self.flight is not None and self.armed and self.mode == "AUTO":
            if not self.flight.resume(max(seq, 1), mode_change=False):
                return FAILED
        self.tx.send_mission_current()
        return ACCEPTED

    # -- parameters ------------------------------------------------------------------------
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
            self.tx.send_heartbeat()

    @property
    def mode_number(self) -> int:
        """The mode's number, as ArduPlane's (HEARTBEAT.custom_mode)."""
        return PLANE_MODES[self.mode]

    def set_params(self, params: AutopilotParams) -> None:
        """New parameters (a PARAM_SET): the flight, its runner and the battery fly with them from now."""
        self.params = self.battery.params = params
        if self.flight is not None:
            self.flight.p = self.flight.runner.p = params

    def _param_names(self) -> list[str]:
        return self.param_server.names()

    def state_text(self) -> str:
        return self.tx.state_text()
