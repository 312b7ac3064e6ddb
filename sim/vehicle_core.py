"""What the simulated ArduPlane *does*, with no MAVLink and no socket: the pure core ``sim-vehicle`` serves.

:class:`PlaneCore` holds the vehicle's state — its stored mission (ArduPilot's mission protocol state,
:class:`mission_io.ardupilot_protocol.ArduPilotMissionProtocol`), mode, arming, parameters, battery, and the
flight (:class:`uavplan.arduplane.flight.Flight`, the model ``uavplan check`` flies) — and changes it on a
command or a simulated time step.  What the vehicle *says* as a result is queued in :attr:`PlaneCore.outbox`
as :class:`Event` s in the order ArduPlane sends them (STATUSTEXT, a heartbeat at a mode or arming change,
HOME_POSITION at arming, MISSION_ITEM_REACHED, MISSION_CURRENT); the shell (:class:`sim.vehicle.SimVehicle`)
decodes a ground station's messages, calls the core, and encodes the events.  A test drives a core in
microseconds (no port, no clock); a fleet runs several in one process.

ArduPlane's behaviour modelled, with its sources: arming refused (``PreArm:``) when the stored mission
cannot be flown; a vehicle armed again after it landed flies on a fresh battery (the turnaround's swap); disarming
in flight only with the force code 21196 (``AP_Arming``); the mode changes of
``mode.cpp`` (AUTO resumes the current command in flight, RTL flies home, any other mode circles where it
is); ``DO_CHANGE_SPEED`` ignored outside [AIRSPEED_MIN, AIRSPEED_MAX] (ACK FAILED); the mission's end
switching to RTL (``Plane::exit_mission_callback``); the "Mission: N WP", "Reached waypoint", "Takeoff
complete" texts (``AP_Mission``, ``commands_logic.cpp``); the battery failsafe at BATT_LOW_MAH /
BATT_CRT_MAH with its BATT_FS_*_ACT action (``AP_BattMonitor``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission_io.ardupilot_protocol import ArduPilotMissionProtocol
from mission_io.link import Target
from mission_io.transfer import item_message
from sim.battery import SimBattery
from uavplan.arduplane.flight import SUPPORTED_COMMANDS, Flight
from uavplan.arduplane.mission import MAV_CMD, Mission, MissionItem, home_item, is_nav_command
from uavplan.errors import InputError
from uavplan.frames import LocalFrame
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["PlaneCore", "Event", "PLANE_MODES", "MODE_NAMES", "mission_from_rows", "reached_index",
           "ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED", "FORCE_DISARM"]

PLANE_MODES = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "TRAINING": 3, "ACRO": 4, "FBWA": 5, "FBWB": 6,
               "CRUISE": 7, "AUTOTUNE": 8, "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15}
"""ArduPlane's custom mode numbers (``ArduPlane/mode.h``)."""
MODE_NAMES = {v: k for k, v in PLANE_MODES.items()}
FORCE_DISARM = 21196.0
"""``COMPONENT_ARM_DISARM`` param2 that disarms in flight (``AP_Arming``'s magic force code)."""
BATTERY_PERIOD_S = 0.2
"""How often [s, simulated] the battery integrates the energy model's current (ArduPlane's monitor reads at
10 Hz; the current changes with the flight's seconds-long manoeuvres)."""
ACCEPTED, TEMPORARILY_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4
"""MAV_RESULT values."""
COMMAND_NAMES = {16: "WP", 20: "RTL", 21: "Land", 22: "Takeoff", 178: "ChangeSpeed", 189: "LandStart"}
"""``AP_Mission::Mission_Command::type()`` of the commands simulated: the "Mission: N WP" STATUSTEXT."""


@dataclass(frozen=True)
class Event:
    """Something the vehicle sends: ``kind`` is "text" (STATUSTEXT: ``severity``, ``text``), "heartbeat" (a mode
    or arming change, sent at once), "home" (HOME_POSITION and GPS_GLOBAL_ORIGIN), "reached" (MISSION_ITEM_REACHED
    of ``seq``) or "mission_current"."""

    kind: str
    severity: int = 6
    text: str = ""
    seq: int = 0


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


def reached_index(rows: list[tuple], nav_seq: int) -> int:
    """The seq MISSION_ITEM_REACHED carries when NAV item ``nav_seq`` completes, as ArduPilot sends it:
    ``GCS::send_mission_item_reached_message`` keeps *one* index per channel and defers the message, and
    ``Plane::verify_command_callback`` calls it for every completed command — so the DO items that run (and
    complete at once) right after the waypoint overwrite it: the ground station hears the last of them, e.g.
    the leg's DO_CHANGE_SPEED, not the waypoint."""
    last = nav_seq
    k = nav_seq + 1
    while 0 < k < len(rows) and not is_nav_command(int(rows[k][1])):
        last = k
        k += 1
    return last


def _fence_and_rally() -> tuple[ArduPilotMissionProtocol, ArduPilotMissionProtocol, dict[str, float]]:
    """The fence and the rally points, stored by the same protocol (mission types 1 and 2) — kept, not flown — and
    ArduPlane's fence parameters at their defaults (FENCE_ACTION 1: RTL on a breach)."""
    return (ArduPilotMissionProtocol(mission_type=1), ArduPilotMissionProtocol(mission_type=2),
            {"FENCE_ENABLE": 0.0, "FENCE_ACTION": 1.0})


class PlaneCore:
    """One simulated ArduPlane's behaviour and state; every method is pure computation (no I/O, no clock but
    :attr:`sim_t_s`, which :meth:`step` advances by ``dt_s``)."""

    def __init__(self, params: AutopilotParams, *, home: tuple[float, float, float], air: Air,
                 launch_heading_deg: float = 0.0, dt_s: float = 0.02, battery_drain: float = 1.0,
                 protocol: ArduPilotMissionProtocol | None = None) -> None:
        self.params = params
        lat, lon, alt = home
        self.home = (float(lat), float(lon), float(alt))
        self.frame = LocalFrame(*self.home)
        self.protocol = protocol if protocol is not None else ArduPilotMissionProtocol(
            home=(round(self.home[0] * 1e7), round(self.home[1] * 1e7), self.home[2]))
        self.fence, self.rally, self.fence_params = _fence_and_rally()
        self.air = air
        self.launch_heading_deg = float(launch_heading_deg)
        self.dt_s = float(dt_s)
        self.mode = "MANUAL"
        self.armed = False
        self.flight: Flight | None = None
        self.sim_t_s = 0.0             # since boot
        self.arm_t_s: float | None = None
        self.landed = False
        self.prearm_failure: str | None = None      # a pre-arm check that never passes (a fault to fly a campaign on)
        try:
            self.battery = SimBattery(params, drain=battery_drain)  # consumed from the energy model, x drain
        except ValueError as exc:
            raise InputError(f"--battery-drain: {exc}") from None
        self._battery_due_s = 0.0
        self._uploads_seen = self.protocol.uploads
        self.outbox: list[Event] = []

    # -- what it says ----------------------------------------------------------------------
    def say(self, severity: int, text: str) -> None:
        self.outbox.append(Event("text", severity=severity, text=text))

    def _emit(self, kind: str, seq: int = 0) -> None:
        self.outbox.append(Event(kind, seq=seq))

    def drain(self) -> list[Event]:
        """The events since the last drain, oldest first (and an empty outbox)."""
        out, self.outbox = self.outbox, []
        return out

    # -- state -----------------------------------------------------------------------------
    @property
    def mission_rows(self) -> list[tuple]:
        """The stored mission as the protocol keeps it (row 0 is home)."""
        return self.protocol.mission

    @property
    def mode_number(self) -> int:
        """The mode's number, as ArduPlane's (HEARTBEAT.custom_mode)."""
        return PLANE_MODES[self.mode]

    def on_ground(self) -> bool:
        """Before the takeoff roll lifts off, or after landing."""
        f = self.flight
        return f is None or self.landed or (f.ac.takeoff is not None and not f.ac.takeoff.airborne)

    def airborne(self) -> bool:
        return self.flight is not None and self.armed and not self.landed and (
            self.flight.ac.takeoff is None or self.flight.ac.takeoff.airborne)

    def state_neu(self) -> tuple[float, float, float, float, float, float, float, float]:
        """(north, east, up [m], vn, ve, climb [m/s], EAS [m/s], heading [rad]) now."""
        f = self.flight
        if f is None:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(self.launch_heading_deg)
        ac = f.ac
        vn, ve = f.ground_velocity() if (self.armed or ac.speed.airspeed_m_s > 0) else (0.0, 0.0)
        return (ac.north_m, ac.east_m, ac.up_m, vn, ve, ac.climb_m_s, ac.reported_airspeed_m_s(self.params),
                ac.heading_rad)

    def position_geo(self) -> tuple[float, float, float]:
        n, e, u = self.state_neu()[:3]
        lat, lon, alt = self.frame.local_to_geodetic(e, n, u)
        return float(lat), float(lon), float(alt)

    def load_mission(self, mission: Mission, *, gcs: tuple[int, int] = (255, 190)) -> None:
        """Store ``mission`` as an upload over MAVLink would: each item encoded as uavplan's upload encodes it
        (:func:`mission_io.transfer.item_message`) and stored by the vehicle's own mission protocol (ArduPilot
        keeps its home at seq 0); no socket.  Raises ValueError when the protocol refuses it."""
        mav = mavlink.MAVLink(None, srcSystem=gcs[0], srcComponent=gcs[1])
        target = Target(1, 1, 3, 1)
        items = [mission.home or home_item(*self.home), *mission.items]
        replies = self.protocol.handle("MISSION_COUNT", gcs, mav.mission_count_encode(1, 1, len(items), 0),
                                       self.sim_t_s)
        for seq, item in enumerate(items):
            replies = self.protocol.handle("MISSION_ITEM_INT", gcs, item_message(mav, target, seq, item),
                                           self.sim_t_s)
        if not replies or replies[-1].kind != "MISSION_ACK" or replies[-1].fields[0] != ACCEPTED:
            raise ValueError(f"the vehicle's mission protocol refused the mission: {replies}")

    def set_params(self, params: AutopilotParams) -> None:
        """New parameters (a PARAM_SET): the flight, its runner and the battery fly with them from now."""
        self.params = self.battery.params = params
        if self.flight is not None:
            self.flight.params = self.flight.runner.params = params

    # -- time ------------------------------------------------------------------------------
    def step(self) -> None:
        """``dt_s`` of simulated time: the flight flies (armed, and in AUTO or off the ground), the battery
        drains, a completed command says so and starts the next; the mission's end switches to RTL."""
        self.sim_t_s += self.dt_s
        f = self.flight
        if self.protocol.uploads != self._uploads_seen and f is not None and self.armed and f.active:
            f.replace_items(mission_from_rows(self.mission_rows, self.home))   # flying: read at the next advance
        self._uploads_seen = self.protocol.uploads
        if f is None or not self.armed or not f.active:
            return
        if self.mode != "AUTO" and self.on_ground():
            return                  # on the runway outside AUTO: nothing moves
        done = f.step()
        if self.sim_t_s >= self._battery_due_s:
            self._battery_due_s = self.sim_t_s + BATTERY_PERIOD_S
            _update_battery(self)
        if f.ended == "landed":
            self.landed = True
            self.armed = False
            self.say(6, "Landed; disarmed")
            self._emit("heartbeat")
            return
        if done:
            seq = f.current_seq
            assert seq is not None         # a command completed: it was in progress
            self._say_completed(seq)
            self._emit("reached", reached_index(self.mission_rows, seq))
            f.complete()
            self._say_started(seq + 1, f.current_seq)
            if not f.active:
                # Plane::exit_mission_callback
                self.say(6, "Mission complete, changing mode to RTL")
                self.mode = "RTL"
                f.return_to_launch()

    # -- commands --------------------------------------------------------------------------
    def _build_flight(self) -> str | None:
        """A new flight from the stored mission; the reason when the simulator cannot fly it."""
        mission = mission_from_rows(self.mission_rows, self.home)
        bad = [i for i, it in enumerate(mission.items, start=1) if it.command not in SUPPORTED_COMMANDS]
        if bad:
            return f"mission item {bad[0]}: command {mission.items[bad[0] - 1].command} is not simulated"
        try:
            self.flight = Flight(mission, self.frame, self.params, air=self.air, dt_s=self.dt_s,
                                 launch_heading_deg=self.launch_heading_deg, live=True)
        except InputError as exc:
            return str(exc)
        self.landed = False
        return None

    def arm(self, arm: bool, force: bool = False) -> int:
        """COMPONENT_ARM_DISARM: arming builds the flight from the stored mission (a mission uploaded while armed
        flies from the next arming); the MAV_RESULT."""
        if arm:
            if self.armed:
                return ACCEPTED
            if self.landed:              # a landed vehicle armed again: the turnaround swapped its battery
                self.battery = SimBattery(self.params, drain=self.battery.drain)
            reason = self.prearm_failure or self._build_flight()
            if reason is not None:
                self.say(3, f"PreArm: {reason}")
                return FAILED
            self.armed = True
            self.arm_t_s = self.sim_t_s
            self.say(6, "Throttle armed")      # AP_Arming_Plane::arm
            self._emit("home")                   # update_home at arming
            self._emit("heartbeat")
            return ACCEPTED
        if self.armed and not self.on_ground() and not force:
            self.say(3, "Arm: cannot disarm in flight (force with 21196)")
            return FAILED
        self.armed = False
        self.say(6, "Throttle disarmed")
        self._emit("heartbeat")
        return ACCEPTED

    def set_mode(self, number: int) -> int:
        """DO_SET_MODE / SET_MODE by ArduPlane's number; the MAV_RESULT."""
        name = MODE_NAMES.get(int(number))
        if name is None:
            return FAILED
        f = self.flight
        airborne = self.armed and not self.on_ground()
        if name == "AUTO" and f is not None and self.armed and self.mode != "AUTO" and airborne:
            if not f.resume():
                f.loiter()
        elif name == "RTL" and airborne and f is not None:      # (airborne: there is a flight)
            f.return_to_launch()
        elif name not in ("AUTO", "RTL") and airborne and f is not None:
            f.loiter()
        if name == "AUTO" and self.mode != "AUTO":
            self._say_auto_start(airborne)
        self.mode = name
        self._emit("heartbeat")
        return ACCEPTED

    def change_speed(self, airspeed_m_s: float, speed_type: float = 0.0) -> int:
        """DO_CHANGE_SPEED as a command: ignored outside [AIRSPEED_MIN, AIRSPEED_MAX] (FAILED, said)."""
        if self.flight is None:
            self._build_flight()
        if self.flight is None:
            return FAILED
        ok = self.flight.change_speed(float(airspeed_m_s), float(speed_type))
        if not ok:
            self.say(4, f"Airspeed {airspeed_m_s:g} m/s ignored: outside [AIRSPEED_MIN, AIRSPEED_MAX]")
        return ACCEPTED if ok else FAILED

    def reposition(self, lat_deg: float, lon_deg: float, alt_rel_m: float) -> int:
        """DO_REPOSITION: GUIDED, circling the point (altitude above home)."""
        f = self.flight
        if f is None or not self.armed or self.landed:
            return TEMPORARILY_REJECTED
        e, n, u = self.frame.geodetic_to_local(lat_deg, lon_deg, self.home[2] + alt_rel_m)
        self.mode = "GUIDED"
        f.loiter((float(n), float(e), float(u)))
        return ACCEPTED

    def set_current(self, seq: int) -> int:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: in AUTO the flight continues at ``seq`` (no mode change)."""
        if not 0 <= seq < len(self.mission_rows):
            return DENIED
        if self.flight is not None and self.armed and self.mode == "AUTO":
            if not self.flight.resume(max(seq, 1), mode_change=False):
                return FAILED
        self._emit("mission_current")
        return ACCEPTED

    def command(self, cmd: int, p: list, position) -> int:
        """A COMMAND_LONG / COMMAND_INT the core acts on (``position`` = (lat, lon, alt) of a COMMAND_INT); the
        MAV_RESULT, UNSUPPORTED for a command that is the shell's (telemetry) or nobody's."""
        cmd = int(cmd)
        if cmd == MAV_CMD["COMPONENT_ARM_DISARM"]:
            return self.arm(p[0] >= 0.5, abs(p[1] - FORCE_DISARM) < 0.5)
        if cmd == MAV_CMD["DO_SET_MODE"]:
            return self.set_mode(int(p[1]))
        if cmd == MAV_CMD["MISSION_START"]:
            return self.set_mode(PLANE_MODES["AUTO"])
        if cmd == MAV_CMD["NAV_RETURN_TO_LAUNCH"]:
            return self.set_mode(PLANE_MODES["RTL"])
        if cmd == MAV_CMD["DO_CHANGE_SPEED"]:
            return self.change_speed(float(p[1]), float(p[0]))
        if cmd == MAV_CMD["DO_SET_MISSION_CURRENT"]:
            return self.set_current(int(p[0]))
        if cmd == MAV_CMD["DO_REPOSITION"] and position is not None:
            return self.reposition(*position)
        return UNSUPPORTED

    # -- what ArduPilot says (STATUSTEXT) ----------------------------------------------------
    def _say_completed(self, seq: int) -> None:
        """ArduPlane's STATUSTEXT as a NAV command completes (``commands_logic.cpp``)."""
        f = self.flight
        assert f is not None               # step() says it, for its flight
        cmd = int(self.mission_rows[seq][1])
        if cmd == MAV_CMD["NAV_TAKEOFF"]:
            self.say(6, f"Takeoff complete at {f.ac.up_m - f.home[2]:.2f}m")
        elif cmd == MAV_CMD["NAV_WAYPOINT"] and seq in f.waypoints:
            wp = f.waypoints[seq]
            tn, te, _ = f.runner.next
            dist = int(math.hypot(tn - f.ac.north_m, te - f.ac.east_m))
            self.say(6, f"{'Reached' if wp.how == 'radius' else 'Passed'} waypoint #{seq} dist {dist}m")

    def _say_auto_start(self, airborne: bool) -> None:
        """Entering AUTO starts the mission's current command (on the ground: its first)."""
        rows = self.mission_rows
        seq = self.flight.current_seq if self.flight is not None and airborne else None
        if seq is None:
            seq = next((k for k in range(1, len(rows)) if is_nav_command(int(rows[k][1]))), None)
        if seq is not None:
            self.say(6, f"Mission: {seq} {COMMAND_NAMES.get(int(rows[seq][1]), str(int(rows[seq][1])))}")

    def _say_started(self, first: int, nav_seq: int | None) -> None:
        """``AP_Mission::start_command``'s "Mission: N Type" for the DO items from ``first`` and the NAV item
        ``nav_seq`` started after them; an accepted DO_CHANGE_SPEED also says "Set airspeed N m/s"."""
        rows = self.mission_rows
        last = nav_seq if nav_seq is not None else len(rows) - 1
        for k in range(max(first, 1), last + 1):
            cmd, p1, p2 = int(rows[k][1]), rows[k][3], rows[k][4]
            self.say(6, f"Mission: {k} {COMMAND_NAMES.get(cmd, str(cmd))}")
            if cmd == MAV_CMD["DO_CHANGE_SPEED"] and int(p1) == 0 and \
                    self.params.AIRSPEED_MIN <= p2 <= self.params.AIRSPEED_MAX:
                self.say(6, f"Set airspeed {int(p2)} m/s")

    def state_text(self) -> str:
        f = self.flight
        n, e, u, vn, ve, climb, eas, psi = self.state_neu()
        seq = f.current_seq if f is not None else None
        return (f"t {self.sim_t_s:7.1f} s  {self.mode:<6} {'armed' if self.armed else 'disarmed':<8} seq {seq}  "
                f"alt {u:6.1f} m  EAS {eas:4.1f} m/s  GS {math.hypot(vn, ve):4.1f} m/s  "
                f"battery {self.battery.consumed_mah:5.0f} mAh used {self.battery.current_a:4.1f} A")


def _update_battery(core: "PlaneCore") -> None:
    """The battery's current now (the energy model at the flight's airspeed, climb and bank; full throttle on
    the takeoff), and its failsafe: past BATT_LOW_MAH / BATT_CRT_MAH the vehicle says so and acts as
    BATT_FS_*_ACT says (RTL; land: RTL, which the simulator flies home)."""
    f = core.flight
    assert f is not None                   # PlaneCore.step() calls it while its flight flies
    which = core.battery.update_flight(core.sim_t_s, f.ac, drawing=core.armed and not core.landed)
    if which is None:
        return
    core.say(2 if which == "critical" else 4, core.battery.status_text(which))
    action = core.battery.action(which)
    if action in ("RTL", "land") and core.mode != "RTL" and not core.on_ground():
        core.say(6, f"Battery failsafe: {action}, changing mode to RTL")
        core.mode = "RTL"
        f.return_to_launch()
        core._emit("heartbeat")
