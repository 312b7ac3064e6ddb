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

What the vehicle does — modes, arming, the mission runner, parameters, battery — is
:class:`sim.vehicle_core.PlaneCore`, with no I/O; this module is its shell: the MAVLink endpoint, the clock
(free, or in lock-step), decoding a ground station's messages (:func:`sim.vehicle_codec.handle_message`) and
encoding what the core says and its telemetry (:class:`sim.vehicle_codec.VehicleTelemetry`).

The flight is :class:`uavplan.arduplane.flight.Flight` — the same model ``uavplan check`` flies — started at
arming.  Uploading a new mission while armed takes effect at the next disarm (said by
STATUSTEXT).  After the last command the aircraft circles where it is; RTL circles home at
RTL_ALTITUDE; NAV_LAND disarms on the ground, and a landed vehicle armed again flies a fresh battery (a
campaign's turnaround swaps it).
"""

from __future__ import annotations

import time

from mission_io.vehicle_side import HANDLED, VehicleEndpoint
from sim.lockstep import LockStep
from sim.vehicle_codec import DEFAULT_STREAM_HZ, ParamServer, VehicleTelemetry, handle_message
from sim.vehicle_core import ACCEPTED, MODE_NAMES, PLANE_MODES, Event, PlaneCore, mission_from_rows
from uavplan.arduplane.flight import flight_air
from uavplan.arduplane.mission import MAV_CMD
from uavplan.errors import InputError
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["SimVehicle", "PLANE_MODES", "MODE_NAMES", "SITL_HOME", "mission_from_rows"]

SITL_HOME = (-35.363262, 149.165237, 584.0)
"""ArduPilot SITL's default home (CMAC): latitude, longitude [deg], altitude AMSL [m]."""


class SimVehicle:
    """A simulated ArduPlane (:class:`PlaneCore`) on a MAVLink link; ``run()`` serves it until ``stop()`` or
    ``duration_s``.  The core's state reads through (``vehicle.mode``, ``.armed``, ``.flight``, ``.battery``, ...)."""

    def __init__(self, url: str, params: AutopilotParams, *, home: tuple[float, float, float] = SITL_HOME,
                 speedup: float = 1.0, wind_en_m_s=None, air: Air | None = None, launch_heading_deg: float = 0.0,
                 system_id: int = 1, telemetry_hz: float = DEFAULT_STREAM_HZ, dt_s: float = 0.02, log=None,
                 lockstep: bool = False, lockstep_patience_s: float = 3.0, battery_drain: float = 1.0):
        if not 0.01 <= speedup <= 1000.0:
            raise InputError(f"--speedup {speedup!r}: must be within [0.01, 1000]")
        # the true air: the scenario's weather, or a constant wind
        self.core = PlaneCore(params, home=home, air=flight_air(air, wind_en_m_s),
                              launch_heading_deg=launch_heading_deg, dt_s=dt_s, battery_drain=battery_drain)
        self.endpoint = VehicleEndpoint(url, self.core.protocol, system_id=system_id,
                                        others={1: self.core.fence, 2: self.core.rally})
        self.mav = self.endpoint.mav
        self.speedup = float(speedup)
        self.tx = VehicleTelemetry(self, telemetry_hz)         # the telemetry streams (sim/vehicle_codec.py)
        self.param_server = ParamServer(self)
        self.log = log or (lambda text: None)
        self.utc_boot_s = time.time()
        self._stop = False
        # simulated time held by the ground station's answers; ``lockstep_patience_s`` of wall time without one (at the
        # start, and whenever the station is busy: a re-plan computed on a loaded machine) before the clock runs free
        self.lockstep = None if not lockstep else LockStep(
            patience_wall_s=lockstep_patience_s, hold_wall_s=lockstep_patience_s,
            ground_patience_wall_s=max(LockStep.ground_patience_wall_s, lockstep_patience_s))
        self._locked = False

    def __getattr__(self, name: str):
        if name == "core":
            raise AttributeError(name)
        return getattr(self.core, name)        # the vehicle's state: mode, armed, flight, battery, params, sim_t_s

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
                    self.lockstep.on_ground = not self.core.armed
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

    def _step(self) -> None:
        self.core.step()
        self._flush()

    # -- the core's events, encoded ----------------------------------------------------------
    def _flush(self) -> None:
        for event in self.core.drain():
            self._encode(event)

    def _encode(self, event: Event) -> None:
        if event.kind == "text":
            self.log(event.text)
            self._send(self.mav.statustext_send, event.severity, event.text.encode()[:50])
        elif event.kind == "heartbeat":
            self.tx.send_heartbeat()
        elif event.kind == "home":
            self.tx.send_home()
        elif event.kind == "reached":
            self._send(self.mav.mission_item_reached_send, event.seq)
        elif event.kind == "mission_current":
            self.tx.send_mission_current()

    # -- messages (decoded by sim/vehicle_codec.py) -------------------------------------------
    def _handle(self, msg) -> None:
        handle_message(self, msg)

    def _set_mode(self, number: int) -> int:
        """SET_MODE."""
        result = self.core.set_mode(number)
        self._flush()
        return result

    def _set_current(self, seq: int) -> int:
        """MISSION_SET_CURRENT."""
        result = self.core.set_current(seq)
        self._flush()
        return result

    def _command(self, cmd: int, p: list, position) -> int:
        """COMMAND_LONG / _INT: the link's own (telemetry) answered here, the vehicle's by the core."""
        cmd = int(cmd)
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
        result = self.core.command(cmd, p, position)
        self._flush()
        return result

    # -- telemetry -------------------------------------------------------------------------
    def _send(self, fn, *args, **kw) -> None:
        self.endpoint.send(fn, *args, **kw)

    def _statustext(self, severity: int, text: str) -> None:
        self.core.say(severity, text)
        self._flush()

    def _boot_ms(self) -> int:
        return int(self.sim_t_s * 1000.0) & 0xFFFFFFFF

    def _param_names(self) -> list[str]:
        return self.param_server.names()
