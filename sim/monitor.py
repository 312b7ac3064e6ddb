"""``uavplan fly``: follow a flight on the plan's clock, and keep the slot waypoints on time.

ArduPilot missions have no time on target: a waypoint is reached when it is reached.  The
monitor watches the vehicle's telemetry against the plan and, with ``on_time``, commands the
airspeed (``MAV_CMD_DO_CHANGE_SPEED``) so that each timed waypoint is reached at its planned
time — the required-time-of-arrival function of an airliner's flight management system.

Clock.  Vehicle time is ``time_boot_ms`` of its telemetry (simulated time in SITL and
``uavplan sim-vehicle``, at any speed-up).  The launch the plan assumes is, in order: the given
``launch_utc``, the given ``start_utc`` minus the plan's launch lead, else the arming itself.
UTC is mapped to vehicle time with the vehicle's SYSTEM_TIME (its GPS clock), else the host's.
A timed waypoint's planned arrival is ``launch + lead + t_plan`` with ``t_plan`` from the power
schedule and ``lead`` = seconds from arming to service start of the same simulator the
exporter timed the mission with (:func:`uavplan.arduplane.timing.time_to_waypoint_s`).

Arrival.  When MISSION_CURRENT (the NAV command in progress, ``AP_Mission::get_current_nav_index``)
moves on from a timed waypoint — or, earlier, when MISSION_ITEM_REACHED names it — the last
position sample projected along the leg: ``t + (along-track distance left) / ground speed``, the
check's definition (the switch time plus the distance left over the ground speed).
MISSION_ITEM_REACHED alone cannot be trusted: ArduPilot keeps one reached index per channel and
defers the message, so the DO_CHANGE_SPEED that completes right after a waypoint overwrites it and
the ground station hears the DO item's seq; MISSION_CURRENT cannot be overwritten.

Required time of arrival (``on_time``).  Every ``control_period_s`` of vehicle time in AUTO after
the takeoff, until the last timed waypoint: the plan's time *here* — when the calm flight of the
same mission command (the model's own flight, the exporter's timing) was as far from that
command's waypoint as the aircraft is now — gives the lateness.  The correction is aimed at the
first waypoint at least ``horizon_s`` (12 s) ahead, of planned time ``T``, at path length ``D``
along the mission's legs: the EAS that covers ``D`` by ``T`` from now minus the EAS that would
from the plan's time here, both in the estimated wind (ground minus air velocity, air = EAS x
the model's EAS2TAS along the ATTITUDE heading, low-pass over 10 samples), added to the airspeed the
mission itself commands on this leg.  On time, the mission's own commands stand (errors below
``deadband_s`` send nothing).  The command is clamped to [AIRSPEED_MIN, AIRSPEED_MAX] and, in
service, to the legs' command band, ON_TIME_OVERSHOOT_M_S kept from the ceiling and AIRSPEED_MIN (real TECS
overshoots a step:
SITL flew 27.4 m/s for a 26 m/s ceiling in a wind off the forecast); it is sent when it differs by 0.25 m/s from the
last, or after a waypoint (the mission's next DO_CHANGE_SPEED replaced it).  When the clamp binds for
10 s with 2 s or more to recover, the monitor says so and flies the bound.

Faults.  Silence for ``link_lost_s`` (wall) is reported as a lost link; the vehicle keeps
flying its mission and the monitor resumes when telemetry returns.  A vehicle leaving AUTO is
reported and gets no speed commands until it is back in AUTO.  The run ends when the service's
last timed waypoint is passed (``until = "service"``) or the vehicle disarms.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol, TypeGuard

import numpy as np

from mission_io.qgc_plan import write_qgc_plan
from mission_io.schedule import write_schedule
from sim.bingo import BatteryFollower, watch_for_plan
from sim.comms import comms_at
from sim.ontime import OnTimeLaw, Telemetry, TimedMission, WindEstimate, timed_mission
from uavplan.arduplane.envelope import command_band_m_s, flight_envelope
from uavplan.arduplane.mission import MAV_CMD, Mission
from uavplan.errors import UploadError
from uavplan.frames import LocalFrame
from uavplan.model.channel import LinkModel, link_model
from uavplan.model.vehicle import AutopilotParams
from uavplan.output import dump_json
from uavplan.voyage.tracks import datetime_text

__all__ = ["FlyOptions", "FlightMonitor", "PlanView", "AUTO_MODE", "FLY_CSV_COLUMNS", "write_fly_log"]

FLY_CSV_COLUMNS = ["t_vehicle_s", "t_s", "lat_deg", "lon_deg", "alt_amsl_m", "east_m", "north_m", "up_m", "eas_m_s",
                   "groundspeed_m_s", "heading_deg", "roll_deg", "vz_up_m_s", "seq", "mode", "armed", "rate_bps_hz",
                   "rate_planned_bps_hz", "snr_db", "interference_dbm", "eas_command_m_s", "consumed_mah",
                   "consumed_planned_mah", "bingo_in_s"]
"""``fly.csv``: one row per GLOBAL_POSITION_INT; ``t_s`` is mission time on the plan's clock (0 =
planned service start), east/north/up in the scenario's local frame [m]; ``consumed_mah`` the charge the vehicle
reports consumed since arming (BATTERY_STATUS), ``consumed_planned_mah`` the plan's by then, ``bingo_in_s`` the
time left before it must turn home to land with its reserve (:mod:`sim.bingo`)."""

AUTO_MODE = 10
STREAMS = ((33, 5.0), (74, 5.0), (30, 5.0), (42, 5.0), (2, 1.0), (147, 1.0))
"""SET_MESSAGE_INTERVAL requests: GLOBAL_POSITION_INT, VFR_HUD, ATTITUDE and MISSION_CURRENT (whose
transitions time the arrivals) at 5 Hz, SYSTEM_TIME and BATTERY_STATUS at 1 Hz (the shared SITL flights were
logged at 5 Hz)."""
RTL_MODE = 11
MAV_RESULT = {0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED", 5: "IN_PROGRESS"}


class LiveFollower(Protocol):
    """What the flight and its outputs ask of the live AIS follower (``fly --ais``: :class:`sim.live_ship.LiveShip`,
    which imports this module)."""

    first_model: LinkModel
    track: list[dict[str, Any]]
    replans: list[dict[str, Any]]
    plans: list[tuple[int, np.ndarray, float | None]]

    def tick(self, wall_s: float) -> None: ...
    def status(self) -> str: ...
    def report(self) -> dict: ...


@dataclass
class FlyOptions:
    arm: bool = False                  # set AUTO and arm (SITL, tests); else wait for the pilot
    on_time: bool = False              # command airspeed to keep the timed waypoints on time
    launch_utc_s: float | None = None  # the planned launch [UNIX s]
    start_utc_s: float | None = None   # the planned service start [UNIX s]
    arm_late_s: float = 0.0            # with arm: arm this long after the planned launch (a late-launch rehearsal)
    link_lost_s: float = 5.0           # wall seconds of silence reported as a lost link
    max_wall_s: float = 6 * 3600.0     # give up monitoring after this long
    control_period_s: float = 1.0      # vehicle seconds between speed decisions
    arm_timeout_s: float = 120.0       # vehicle seconds of arming retries while pre-arm checks fail
    launch_heading_deg: float = 0.0
    until: str = "service"             # "service": end after the last timed waypoint; "home"; "disarm"
    stop_at_mission_s: float | None = None   # end at this mission time (vehicle clock, from the service start)
    bingo_rtl: bool = False            # command RTL at the bingo point (sim/bingo.py)


@dataclass
class _Vehicle:
    t_s: float | None = None           # vehicle time [s] of the newest message
    pos_m: np.ndarray | None = None    # local east, north, up
    pos_t_s: float | None = None
    vel_ne_m_s: tuple[float, float] = (0.0, 0.0)
    eas_m_s: float | None = None
    yaw_rad: float | None = None
    roll_rad: float | None = None
    alt_amsl_m: float | None = None
    armed: bool = False
    mode: int | None = None
    seq: int | None = None
    utc_offset_s: float | None = None  # UTC - vehicle time, from SYSTEM_TIME
    consumed_mah: float | None = None  # BATTERY_STATUS.current_consumed (since boot)
    battery_remaining_pct: int | None = None
    climb_m_s: float = 0.0
    wall_last: float = field(default_factory=time.monotonic)
    clock: list = field(default_factory=list)    # (host monotonic, vehicle time) of the last 10 s of samples

    def stamp(self, t_boot_s: float, host_s: float) -> None:
        """A message's ``time_boot_ms``: the vehicle's clock moves on (never back)."""
        if self.t_s is None or t_boot_s > self.t_s:
            self.t_s = t_boot_s
            self.clock.append((host_s, t_boot_s))
            while len(self.clock) > 2 and host_s - self.clock[0][0] > 10.0:
                self.clock.pop(0)

    def clock_rate(self) -> float:
        """Vehicle seconds per host second over the last 10 s (1 before two samples; SITL and sim-vehicle may run
        faster)."""
        if len(self.clock) < 2:
            return 1.0
        (w0, t0), (w1, t1) = self.clock[0], self.clock[-1]
        return (t1 - t0) / (w1 - w0) if w1 > w0 else 1.0

    def now_precise(self, host_s: float) -> float:
        """Vehicle time now, between telemetry samples: the newest sample advanced at the vehicle clock's rate
        against the host's over the last 10 s (SITL and sim-vehicle may run faster than real time), at most one
        sample interval ahead."""
        now = self.t_s if self.t_s is not None else 0.0
        if len(self.clock) < 2:
            return now
        w1, t1 = self.clock[-1]
        return t1 + min(max(host_s - w1, 0.0) * self.clock_rate(), t1 - self.clock[-2][1])

    def utc_now_s(self, host_s: float) -> float:
        """UTC now [UNIX s]: the vehicle's clock through its SYSTEM_TIME (simulated UTC at a speed-up), else the
        host's."""
        if self.utc_offset_s is None or self.t_s is None:
            return time.time()
        return self.now_precise(host_s) + self.utc_offset_s

    def vehicle_time_of_utc(self, utc_s: float) -> float:
        """A UTC instant on the vehicle's clock (SYSTEM_TIME's offset, else the host's clock now)."""
        if self.utc_offset_s is not None:
            return utc_s - self.utc_offset_s
        return utc_s - (time.time() - (self.t_s if self.t_s is not None else 0.0))

    def launch_reference(self, opt: "FlyOptions", lead_s: float, *, default: float) -> float:
        """The planned launch on the vehicle's clock: ``--launch-utc``, or ``--start-utc`` less the lead, else
        ``default``."""
        if opt.launch_utc_s is not None:
            return self.vehicle_time_of_utc(opt.launch_utc_s)
        if opt.start_utc_s is not None:
            return self.vehicle_time_of_utc(opt.start_utc_s) - lead_s
        return default

    def row(self, frame: LocalFrame) -> dict:
        """fly.csv's row of the newest position report (the state's columns)."""
        assert self.pos_m is not None and self.pos_t_s is not None      # (a position report came in)
        lat, lon, alt = frame.local_to_geodetic(*self.pos_m)
        return {"t_vehicle_s": round(self.pos_t_s, 3), "lat_deg": round(float(lat), 8), "lon_deg": round(float(lon), 8),
                "alt_amsl_m": round(float(alt), 2), "east_m": round(float(self.pos_m[0]), 2),
                "north_m": round(float(self.pos_m[1]), 2), "up_m": round(float(self.pos_m[2]), 2),
                "eas_m_s": self.eas_m_s,
                "groundspeed_m_s": round(math.hypot(*self.vel_ne_m_s), 2), "seq": self.seq, "mode": self.mode,
                "armed": int(self.armed),
                "roll_deg": None if self.roll_rad is None else round(math.degrees(self.roll_rad), 2),
                "heading_deg": None if self.yaw_rad is None else round(math.degrees(self.yaw_rad) % 360.0, 2),
                "vz_up_m_s": round(self.climb_m_s, 3)}

    def take(self, msg, frame: LocalFrame) -> None:
        """The state the vehicle's message reports (HEARTBEAT, SYSTEM_TIME, GLOBAL_POSITION_INT, VFR_HUD,
        BATTERY_STATUS, ATTITUDE); the others leave it as it was."""
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.autopilot != 8:
            self.armed, self.mode = bool(msg.base_mode & 128), msg.custom_mode
        elif kind == "SYSTEM_TIME" and msg.time_unix_usec > 0:
            self.utc_offset_s = msg.time_unix_usec / 1e6 - msg.time_boot_ms / 1000.0
        elif kind == "GLOBAL_POSITION_INT":
            e, n, u = frame.geodetic_to_local(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0)
            self.pos_m, self.pos_t_s = np.array([float(e), float(n), float(u)]), msg.time_boot_ms / 1000.0
            self.vel_ne_m_s, self.climb_m_s = (msg.vx / 100.0, msg.vy / 100.0), -msg.vz / 100.0
            self.alt_amsl_m = msg.alt / 1000.0
        elif kind == "VFR_HUD":
            self.eas_m_s = float(msg.airspeed)
        elif kind == "BATTERY_STATUS" and msg.id == 0 and msg.current_consumed >= 0:
            self.consumed_mah, self.battery_remaining_pct = float(msg.current_consumed), int(msg.battery_remaining)
        elif kind == "ATTITUDE":
            self.yaw_rad, self.roll_rad = float(msg.yaw), float(msg.roll)


@dataclass
class PlanView:
    """What the plan says at an instant of mission time (pure): where the flown representation is (straight legs
    between the timed waypoints at their times), and the rate and interference with the UAV at given positions
    (the check's evaluation, ``sim.comms.comms_at``, with the schedule's power)."""

    tm: TimedMission
    model: LinkModel                     # the scenario's
    sched_t: np.ndarray | None           # the power schedule [s, mission time] and power [W]
    sched_p: np.ndarray | None

    @property
    def service_s(self) -> float:
        return self.model.slots * self.model.slot_s

    def in_service(self, t_mission_s: float | None) -> TypeGuard[float]:
        """Whether ``t_mission_s`` is a time of the service (False for None) and the plan's schedule is known."""
        return (t_mission_s is not None and self.sched_t is not None and bool(self.tm.timed)
                and 0.0 <= t_mission_s <= self.service_s)

    def planned_position_m(self, t_mission_s: float) -> np.ndarray:
        ts = np.array([self.tm.planned[s] for s in self.tm.timed])
        ps = np.array([self.tm.nav[self.tm.nav_index[s]][1] for s in self.tm.timed]).reshape(-1, 3)
        return np.array([np.interp(t_mission_s, ts, ps[:, k]) for k in range(3)])

    def rates_now(self, t_mission_s: float, *pos_m: np.ndarray) -> list[tuple[float, float, float]]:
        """(rate [bit/s/Hz], SNR [dB], interference [dBm]) with the UAV at each of ``pos_m`` (one evaluation)."""
        assert self.sched_t is not None and self.sched_p is not None     # in service (see in_service)
        c = comms_at(self.model, [t_mission_s] * len(pos_m), np.array(pos_m, dtype=float).reshape(-1, 3),
                     self.sched_t, self.sched_p)
        return [(float(c.rate_bps_hz[k]), float(c.snr_db[k]), float(c.interference_dbm[k])) for k in range(len(pos_m))]

    def arrival_s(self, seq: int, pos_m: np.ndarray, pos_t_s: float, vel_ne_m_s) -> float:
        """When the aircraft reaching ``seq``'s waypoint at this report arrives there [vehicle s]: the along-leg
        distance left over its ground speed (ArduPlane switches up to the acceptance radius early)."""
        k = self.tm.nav_index[seq]
        wp = self.tm.nav[k][1]
        d = wp[:2] - (self.tm.nav[k - 1][1] if k > 0 else pos_m)[:2]
        u = d / max(float(np.linalg.norm(d)), 1e-6)
        return pos_t_s + float(np.dot(wp[:2] - pos_m[:2], u)) / max(math.hypot(*vel_ne_m_s), 1.0)


class FlightMonitor:
    """Watch (and with ``on_time`` steer the airspeed of) one flight of ``mission``."""

    def __init__(self, mission: Mission, scenario, params: AutopilotParams, schedule, link, target,
                 options: FlyOptions, *, say: Callable[[str], None] = print):

        self.mission, self.scenario, self.params = mission, scenario, params
        self.link, self.target, self.options = link, target, options
        self.say = say
        sc = scenario
        self.frame = sc.frame
        self.model = link_model(sc)
        # the whole mission on the model's clock: seconds after a launch on time, in the forecast air (the
        # exporter's own timing); the timed waypoints at the schedule's times after the lead
        self.air = scenario.weather.air()
        self.wind = WindEstimate(params=params, air=self.air)
        self._adopt(mission, schedule, self.model)
        self._rtl_commanded = False
        self.live: LiveFollower | None = None    # the live AIS follower, fly --ais
        self.vehicle = _Vehicle()
        self.t_launch_s: float | None = None    # planned launch, vehicle time
        self.t_arm_s: float | None = None
        self.arrivals: dict[int, dict] = {}
        self.rows: list[dict] = []
        self.commands: list[dict] = []
        self.events: list[str] = []
        self._link_lost = False
        self._commanding = False       # waiting for a COMMAND_ACK (see _command)
        self._left_auto_said = False
        self._last_reached: int | None = None
        self._pending: list[int] = []   # speed commands awaiting their COMMAND_ACK
        self._service_end: float | None = None
        self._last_status = -math.inf
        self.status_every_s = 30.0

    def _adopt(self, mission: Mission, schedule, model, timing: tuple | None = None) -> None:
        """Fly ``mission`` with its power ``schedule`` from now (at the start, or after a re-plan put a new mission
        on the vehicle): its timing on the model's clock, the plan's view with the ship of ``model``, the on-time
        law and the battery's watch of it (``timing``: :func:`timing_of`'s, when already made)."""
        sc, params, options = self.scenario, self.params, self.options
        self.mission, self.schedule = mission, schedule
        tm, watch = timing or timing_of(sc, params, options, self.air, mission, schedule)
        self.tm, items, self.nav, self.nav_index, self.planned, self.timed, self.lead_s, self.leg_eas = (
            tm, tm.items, tm.nav, tm.nav_index, tm.planned, tm.timed, tm.lead_s, tm.leg_eas)
        self.view = PlanView(tm, model, np.array([r.t_s for r in schedule]) if schedule else None,
                             np.array([r.power_w for r in schedule]) if schedule else None)
        self.law = OnTimeLaw(mission=tm, params=params, air=self.air, speed_band_m_s=_command_band(sc, params),
                             service_s=self.model.slots * self.model.slot_s, control_period_s=options.control_period_s)
        takeoffs = frozenset(seq for seq, it, _ in items if it.command == MAV_CMD["NAV_TAKEOFF"])
        if getattr(self, "battery", None) is None:
            self.battery = BatteryFollower(watch, takeoffs)
        else:                       # the same battery, watched against the new mission's budget from here
            self.battery.watch, self.battery.takeoff_seqs = watch, takeoffs

    def utc_now_s(self) -> float:
        """UTC now on the flight's clock (the vehicle's SYSTEM_TIME, else the host's) [UNIX s]."""
        return self.vehicle.utc_now_s(time.monotonic())

    # -- messages --------------------------------------------------------------------
    def _from_target(self, msg) -> bool:
        return msg.get_srcSystem() == self.target.system

    def _note(self, text: str) -> None:
        self.events.append(text)
        self.say(text)

    def _receive(self, timeout_s: float):
        msg = self.link.recv(None, timeout_s)
        now = time.monotonic()
        if self.live is not None and not self._commanding:    # no re-plan's upload inside a command's ACK wait
            self.live.tick(now)
        if msg is None:
            if not self._link_lost and now - self.vehicle.wall_last > self.options.link_lost_s:
                self._link_lost = True
                self._note(f"link lost: no telemetry for {self.options.link_lost_s:g} s; the vehicle keeps flying its "
                           "mission as uploaded")
            return None
        if not self._from_target(msg):
            return msg
        self.vehicle.wall_last = now
        if self._link_lost:
            self._link_lost = False
            self._note("link back")
        t_boot = getattr(msg, "time_boot_ms", None)
        if t_boot is not None:
            self.vehicle.stamp(t_boot / 1000.0, now)
        kind = msg.get_type()
        self.vehicle.take(msg, self.frame)
        if kind == "GLOBAL_POSITION_INT":
            self._on_position()
        elif kind == "COMMAND_ACK" and msg.command == MAV_CMD["DO_CHANGE_SPEED"]:
            if self._pending:
                self.commands[self._pending.pop(0)]["result"] = MAV_RESULT.get(msg.result, msg.result)
            if msg.result != 0:
                self.law.refused()
                self._note(f"the vehicle refused the airspeed command ({MAV_RESULT.get(msg.result, msg.result)})")
        elif kind == "MISSION_CURRENT":
            if self.vehicle.seq is not None and msg.seq != self.vehicle.seq and self.vehicle.seq in self.nav_index \
                    and msg.seq in self.nav_index and self.nav_index[msg.seq] > self.nav_index[self.vehicle.seq]:
                self._on_reached(self.vehicle.seq)      # the NAV command in progress moved on: its waypoint is reached
            self.vehicle.seq = msg.seq
        elif kind == "MISSION_ITEM_REACHED":
            if msg.seq in self.nav_index:         # a hint, when it names a NAV item (not overwritten by a DO)
                self._on_reached(msg.seq)
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.say(f"vehicle: {text.rstrip(chr(0))}")
        return msg

    def _now(self) -> float:
        return self.vehicle.t_s if self.vehicle.t_s is not None else 0.0

    def _now_precise(self) -> float:
        return self.vehicle.now_precise(time.monotonic())

    def _wait(self, until: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not until():
            if time.monotonic() > deadline:
                raise UploadError(f"{self.link.url}: {what}")
            self._receive(0.2)

    def _command(self, command: int, *params: float, attempts: int = 3) -> int:
        """COMMAND_LONG, resent (confirmation 1, 2, ...) until its COMMAND_ACK; the result."""
        p = list(params) + [0.0] * (7 - len(params))
        self._commanding = True       # (a re-plan's upload here would take the ACK's place in the backlog of messages)
        try:
            for confirmation in range(attempts):
                self.link.mav.command_long_send(self.target.system, self.target.component, command, confirmation, *p)
                deadline = time.monotonic() + 1.0
                while time.monotonic() < deadline:
                    msg = self._receive(0.1)
                    if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == command \
                            and self._from_target(msg):
                        return msg.result
        finally:
            self._commanding = False
        raise UploadError(f"{self.link.url}: no COMMAND_ACK for command {command} after {attempts} attempts")

    # -- planned quantities ------------------------------------------------------------
    def mission_time_s(self, t_vehicle_s: float) -> float | None:
        """Seconds from the planned service start (mission time of result.json and the check)."""
        if self.t_launch_s is None:
            return None
        return t_vehicle_s - self.t_launch_s - self.lead_s

    # -- events --------------------------------------------------------------------------
    def _on_reached(self, seq: int) -> None:
        if seq == self._last_reached or seq in self.arrivals:
            return
        self._last_reached = seq
        self.law.refused()              # the mission's DO_CHANGE_SPEED after this waypoint replaces ours
        if seq not in self.planned or self.t_launch_s is None or self.vehicle.pos_m is None \
                or self.vehicle.pos_t_s is None:
            return
        arrival = self.view.arrival_s(seq, self.vehicle.pos_m, self.vehicle.pos_t_s, self.vehicle.vel_ne_m_s)
        err = arrival - (self.t_launch_s + self.lead_s + self.planned[seq])
        t_m = arrival - self.t_launch_s - self.lead_s
        slot = self.timed.index(seq)
        line = (f"seq {seq} (timed waypoint {slot + 1}/{len(self.timed)}): "
                f"{abs(err):.1f} s {'late' if err > 0 else 'early'}")
        entry = {"seq": seq, "index": slot, "planned_t_s": self.planned[seq], "arrival_t_s": round(t_m, 3),
                 "error_s": round(err, 3)}
        if self.view.in_service(t_m) and t_m < self.view.service_s:
            (r_now, _, _), (r_plan, _, _) = self.view.rates_now(t_m, self.vehicle.pos_m,
                                                                self.view.planned_position_m(t_m))
            entry.update(rate_now_bps_hz=round(r_now, 4), rate_planned_bps_hz=round(r_plan, 4))
            line += f"; rate now {r_now:.2f} vs planned {r_plan:.2f} bit/s/Hz"
        if self.commands:
            line += f"; EAS command {self.commands[-1]['eas_m_s']:.1f} m/s"
        self.arrivals[seq] = entry
        self.say(line)

    def _on_position(self) -> None:
        v = self.vehicle
        t = v.pos_t_s
        assert t is not None and v.pos_m is not None      # called for a position report
        row = v.row(self.frame)
        t_m = self.mission_time_s(t)
        row["t_s"] = None if t_m is None else round(t_m, 3)
        if self.view.in_service(t_m):
            (r, snr, interf), (r_plan, _, _) = self.view.rates_now(t_m, v.pos_m, self.view.planned_position_m(t_m))
            row.update(rate_bps_hz=round(r, 4), rate_planned_bps_hz=round(r_plan, 4), snr_db=round(snr, 3),
                       interference_dbm=round(interf, 3))
        self.wind.update(v.eas_m_s, v.alt_amsl_m, v.vel_ne_m_s, v.yaw_rad)
        if self.options.on_time and self.t_launch_s is not None:
            self._control(t)
        row["eas_command_m_s"] = self._last_cmd
        _watch_battery(self, row)
        self.rows.append(row)
        if t - self._last_status >= self.status_every_s:
            self._last_status = t
            self.say(_status_line(t, v, row) + ("" if self.live is None else self.live.status()))

    def _control(self, t: float) -> None:
        """The on-time law's decision at this position report (:class:`sim.ontime.OnTimeLaw`), sent as a
        DO_CHANGE_SPEED; what it says goes to the events."""
        v = self.vehicle
        if v.pos_m is None or v.eas_m_s is None or v.alt_amsl_m is None:
            return
        tel = Telemetry(t_s=t, pos_m=v.pos_m, eas_m_s=v.eas_m_s, alt_amsl_m=v.alt_amsl_m, seq=v.seq,
                        auto_armed=v.armed and v.mode == AUTO_MODE, wind_en_m_s=self.wind.wind_en_m_s)
        assert self.t_launch_s is not None      # _on_position calls it after the launch
        cmd = self.law.step(tel, self.t_launch_s)
        while self.law.notes:
            self._note(self.law.notes.pop(0))
        if cmd is not None:
            self._send_speed(cmd.eas_m_s)
            self._pending.append(len(self.commands))
            self.commands.append(cmd.record(t))

    @property
    def _last_cmd(self) -> float | None:
        return self.law.last_cmd_m_s

    def _send_speed(self, eas: float) -> None:
        """DO_CHANGE_SPEED (airspeed, no throttle change); its COMMAND_ACK is read with the telemetry."""
        self.link.mav.command_long_send(self.target.system, self.target.component, MAV_CMD["DO_CHANGE_SPEED"], 0,
                                        0.0, float(eas), -1.0, 0.0, 0.0, 0.0, 0.0)

    # -- the flight --------------------------------------------------------------------------
    def run(self) -> dict:
        opt = self.options
        wall0 = time.monotonic()
        # ArduPilot streams position at 1 Hz by default (MAVn_POSITION): ask for what the monitor needs
        for msg_id, hz in STREAMS:
            self.link.mav.command_long_send(self.target.system, self.target.component,
                                            MAV_CMD["SET_MESSAGE_INTERVAL"], 0, float(msg_id), 1e6 / hz, 0, 0, 0, 0, 0)
        self._wait(lambda: self.vehicle.t_s is not None and self.vehicle.mode is not None, 10.0,
                   "no telemetry from the vehicle (GLOBAL_POSITION_INT, HEARTBEAT) within 10 s")
        t_launch, t_arm = _launch(self)
        late = t_arm - t_launch
        self._note(f"launch {abs(late):.1f} s {'late' if late >= 0 else 'early'} on the plan's clock; service starts "
                   f"{self.lead_s:.1f} s after a launch on time")
        last = self.timed[-1] if self.timed else None
        armed_seen = False
        while time.monotonic() - wall0 < opt.max_wall_s:
            self._receive(0.2)
            v = self.vehicle
            if v.armed and v.mode is not None and v.mode != AUTO_MODE and not self._left_auto_said:
                self._left_auto_said = True
                self._note(f"the vehicle left AUTO (mode {v.mode}) at {datetime_text(self.utc_now_s(), millis=True)}: "
                           "no speed commands until it is back in AUTO")
            elif v.mode == AUTO_MODE and self._left_auto_said:
                self._left_auto_said = False
                self._note("the vehicle is back in AUTO")
            armed_seen = armed_seen or v.armed
            if armed_seen and not v.armed:
                self._note("the vehicle disarmed")
                break
            if opt.until in ("home", "service") and v.mode == RTL_MODE and v.pos_m is not None \
                    and np.hypot(*(v.pos_m[:2] - self.battery.watch.home_m[:2])) <= 1.5 * self.params.WP_LOITER_RAD:
                early = opt.until == "service" and last not in self.arrivals    # home before its service ended
                self._note("the vehicle is home (RTL)" + (" before the end of its service" if early else ""))
                break
            if opt.stop_at_mission_s is not None and v.t_s is not None \
                    and (self.mission_time_s(v.t_s) or -math.inf) >= opt.stop_at_mission_s:
                self._note(f"stopped following at mission t = {opt.stop_at_mission_s:g} s (--stop-at-mission-s); "
                           "the vehicle flies on")
                break
            if opt.until == "service" and last is not None and last in self.arrivals:
                if self._service_end is None:
                    self._service_end = self._now()
                elif self._now() - self._service_end > 10.0:   # a little of the lead-out, for the log
                    break
        return self.report(late)

    def report(self, late_s: float) -> dict:
        errs = [a["error_s"] for a in sorted(self.arrivals.values(), key=lambda a: a["index"])]
        from4 = [abs(e) for e in errs[3:]]
        launch_utc = (None if self.t_launch_s is None or self.vehicle.utc_offset_s is None else
                      datetime_text(self.t_launch_s + self.vehicle.utc_offset_s, millis=True))
        return {"status": "ok", "system_id": self.target.system, "launch_late_s": round(late_s, 3),
                "launch_lead_s": round(self.lead_s, 3), "planned_launch_utc": launch_utc,
                "on_time": self.options.on_time, "timed_waypoints": len(self.timed), "reached": len(self.arrivals),
                "max_abs_error_s": round(max(map(abs, errs)), 3) if errs else None,
                "max_abs_error_from_4th_s": round(max(from4), 3) if from4 else None,
                "waypoints": sorted(self.arrivals.values(), key=lambda a: a["index"]),
                "speed_commands": self.commands, "events": self.events,
                "battery": self.battery.report(),
                **({} if self.live is None else {"ais": self.live.report(), "ais_track": self.live.track,
                                                 "replans": self.live.replans})}


def _launch(m: "FlightMonitor") -> tuple[float, float]:
    """The plan's clock and the arming: with ``--arm`` AUTO set, armed at the planned launch (retried each second of
    the vehicle's clock while its pre-arm checks fail, for ``arm_timeout_s`` of it); else the pilot's arming awaited.
    Sets ``m.t_launch_s`` (before the wait: the live ship places its clock by it) and ``m.t_arm_s``; both, vehicle
    time."""
    opt = m.options
    if opt.arm:
        res = m._command(MAV_CMD["DO_SET_MODE"], 1.0, float(AUTO_MODE))
        if res != 0:
            raise UploadError(f"{m.link.url}: the vehicle refused AUTO ({MAV_RESULT.get(res, res)})")
        t_ready = m._now_precise()
        m.t_launch_s = m.vehicle.launch_reference(m.options, m.lead_s, default=t_ready)
        arm_at = m.t_launch_s + opt.arm_late_s
        if arm_at > m._now():
            m.say(f"arming in {arm_at - m._now():.1f} s (vehicle time)")
        # (a whole re-plan on the ground may move the launch meanwhile: the wait follows it)
        m._wait(lambda: m._now_precise() >= (m.t_launch_s or 0.0) + opt.arm_late_s, opt.max_wall_s,
                "vehicle time stopped before the launch")
        t_sent = m._now_precise()
        res = m._command(MAV_CMD["COMPONENT_ARM_DISARM"], 1.0)
        t_acked = m._now_precise()
        # the grace on the vehicle's clock (a lock-stepped fleet's clocks agree); a stopped clock: the wall's
        give_up, give_up_wall = t_sent + opt.arm_timeout_s, time.monotonic() + opt.arm_timeout_s
        while res != 0 and m._now_precise() < give_up and time.monotonic() < give_up_wall:
            # ArduPilot refuses while its pre-arm checks fail (EKF, GPS settling after boot): retry each second
            pause, pause_wall = m._now_precise() + 1.0, time.monotonic() + 1.0
            while m._now_precise() < pause and time.monotonic() < pause_wall:
                m._receive(0.1)
            t_sent = m._now_precise()
            res = m._command(MAV_CMD["COMPONENT_ARM_DISARM"], 1.0)
            t_acked = m._now_precise()
        if res != 0:
            raise UploadError(f"{m.link.url}: the vehicle refused to arm for {opt.arm_timeout_s:g} s, to "
                              f"{datetime_text(m.utc_now_s(), millis=True)} ({MAV_RESULT.get(res, res)}); "
                              "see its PreArm messages above")
        m.t_arm_s = 0.5 * (t_sent + t_acked)      # the vehicle armed between our command and its ACK
        if opt.launch_utc_s is None and opt.start_utc_s is None and opt.arm_late_s == 0.0:
            m.t_launch_s = m.t_arm_s      # no clock given: the plan's clock starts at the arming
    else:
        m.say("waiting for the pilot to arm in AUTO")
        m._wait(lambda: m.vehicle.armed, opt.max_wall_s, "the vehicle was not armed")
        m.t_arm_s = m._now()
        m.t_launch_s = m.vehicle.launch_reference(m.options, m.lead_s, default=m.t_arm_s)
    return m.t_launch_s, m.t_arm_s


def _watch_battery(m: "FlightMonitor", row: dict) -> None:
    """The battery against the plan at this position report (:class:`sim.bingo.BatteryFollower`): warnings,
    the bingo point, RTL there with ``--bingo-rtl``."""
    got = m.battery.step(m.vehicle, m.t_arm_s)
    if got is None:
        return
    row.update(got[0])
    for line in got[1]:
        m._note(line)
    if m.battery.watch.bingo and m.options.bingo_rtl and not m._rtl_commanded:
        m._rtl_commanded = True
        res = m._command(MAV_CMD["NAV_RETURN_TO_LAUNCH"])
        m._note(f"--bingo-rtl: RTL commanded ({MAV_RESULT.get(res, res)}) with "
                   f"{m.battery.summary['remaining_mah']:.0f} mAh left")
        m.battery.summary["rtl_at_s"] = round(m.battery.summary["t_since_arm_s"], 1)


def timing_of(scenario, params: AutopilotParams, options: FlyOptions, air, mission: Mission, schedule):
    """(``mission`` on the model's clock — its :class:`TimedMission` —, the battery's watch of it)."""
    tm = timed_mission(mission, scenario.frame, params, schedule, air, need_times=options.on_time,
                       launch_heading_deg=options.launch_heading_deg)
    sched_t = np.array([r.t_s for r in schedule]) if schedule else None
    sched_p = np.array([r.power_w for r in schedule]) if schedule else None
    return tm, watch_for_plan(scenario, params, tm.calm, tm.items, lead_s=tm.lead_s, sched_t=sched_t, sched_p=sched_p,
                              air=air)


def _command_band(scenario, params: AutopilotParams) -> tuple[float, float]:
    """The true airspeeds the plan's timed legs may be commanded at
    (:func:`~uavplan.arduplane.envelope.command_band_m_s`: down to its floor less the corner cut, up to the scenario's
    ceiling); the scenario's band where the scenario has no autopilot envelope (a paper-model plan)."""
    try:
        return command_band_m_s(scenario, flight_envelope(scenario, params))
    except ValueError:
        return scenario.uav.speed_min_m_s, scenario.uav.speed_max_m_s


def write_fly_log(out_dir: Path, monitor: FlightMonitor) -> list[Path]:
    """``fly.csv`` (one row per position report) and ``fly.json`` (the report) of ``monitor``'s flight in
    ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out_dir / "fly.csv", out_dir / "fly.json"
    with open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FLY_CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in monitor.rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in FLY_CSV_COLUMNS})
    # (the launch is set with the arming)
    late = (monitor.t_arm_s - monitor.t_launch_s
            if monitor.t_arm_s is not None and monitor.t_launch_s is not None else 0.0)
    json_path.write_text(dump_json(monitor.report(late)) + "\n")
    out = [csv_path, json_path]
    joined = getattr(monitor.live, "joined", None)
    if joined is not None:          # a re-plan was put on the vehicle: the mission it flew, and its power schedule
        out += [out_dir / "replanned.plan", out_dir / "replanned_power_schedule.csv"]
        write_qgc_plan(joined[0], out[2])
        out[3].write_text(write_schedule(joined[1]), encoding="utf-8")
    return out


def _status_line(t: float, v: _Vehicle, row: dict) -> str:
    """fly's line every ``status_every_s``: where it is on the plan's clock, the rate and the battery."""
    text = f"t {t:8.1f} s  seq {v.seq}  EAS {v.eas_m_s or 0:4.1f}  GS {row['groundspeed_m_s']:4.1f} m/s"
    if row.get("t_s") is not None:
        text += f"  mission t {row['t_s']:7.1f} s"
    if row.get("rate_bps_hz") is not None:
        text += f"  rate {row['rate_bps_hz']:.2f} (planned {row['rate_planned_bps_hz']:.2f}) bit/s/Hz"
    if row.get("consumed_mah") is not None:
        text += f"  battery {row['consumed_mah']:.0f} mAh (plan {row['consumed_planned_mah']:.0f})"
        if row.get("bingo_in_s") is not None:
            text += f", bingo in {max(row['bingo_in_s'], 0):.0f} s"
    return text
