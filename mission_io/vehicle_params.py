"""Does the vehicle fly the mission as planned?  Its parameters read over MAVLink, against the plan's.

A plan is made for one set of ArduPilot parameters (``result.json``'s ``flight.parameters``): the
airspeed range its DO_CHANGE_SPEED commands must stay inside (``Plane::do_change_speed`` refuses
an airspeed outside AIRSPEED_MIN/MAX), the TECS and L1 limits its timing and turns assume, the
waypoint radius its arrivals use, and the airspeed sensor its timing assumes (ArduPilot SITL's
simulated pitot, which SITL's SIM_ARSPD_RATIO gives away, or a real, calibrated one).  Before
``upload`` and ``fly`` hand a mission to a vehicle, :func:`check_vehicle_fits` reads those
parameters and names every difference, every speed command the vehicle would refuse, and every
parameter it could not read.

The check exists for radio links that lose messages, so it reads with the upload's patience
(:class:`~mission_io.transfer.TransferSettings`): PARAM_REQUEST_READ by name, pipelined (several
requests out at once, each sent again after ``timeout_s`` without its answer, up to ``retries``
times), the older name ArduPilot used before 4.5 (ARSPD_FBW_MIN, LIM_ROLL_CD, …) asked too once
the current one went unanswered.  ArduPilot before 4.7 does not answer a request for a name it
does not have (4.7 and MAVSDK send PARAM_ERROR), so a name still unanswered is lost *or* absent:
then the vehicle's whole list (PARAM_REQUEST_LIST; the indices the stream lost asked again by
index) tells which — once it is complete, a name not in it is absent.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Mapping

from mission_io.link import MavLink, Target
from mission_io.transfer import TransferSettings
from uavplan.arduplane.mission import MAV_CMD, Mission
from uavplan.errors import InputError
from uavplan.model.vehicle import PARAM_ALIASES, AutopilotParams

__all__ = ["PLAN_PARAMS", "OPTIONAL_PARAMS", "ParamReading", "read_vehicle_params", "vehicle_differences",
           "airspeed_sensor_differences", "check_vehicle_fits"]

PLAN_PARAMS = ("AIRSPEED_MIN", "AIRSPEED_MAX", "AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "WP_RADIUS", "WP_LOITER_RAD",
               "NAVL1_PERIOD", "NAVL1_DAMPING", "TECS_CLMB_MAX", "TECS_SINK_MIN", "TECS_SINK_MAX", "TECS_TIME_CONST",
               "TECS_HDEM_TCONST", "PTCH_LIM_MAX_DEG", "PTCH_LIM_MIN_DEG", "ALT_SLOPE_MIN", "RTL_ALTITUDE",
               "ARSPD_RATIO", "BATT_CAPACITY", "BATT_LOW_MAH", "BATT_CRT_MAH", "BATT_FS_LOW_ACT", "BATT_FS_CRT_ACT")
"""The parameters a plan's timing, speeds, turns and battery budget depend on (AIRSPEED_CRUISE: the transit;
BATT_*: the capacity it was made for and the failsafe its reserve relies on): a vehicle that does not show
one is refused."""
OPTIONAL_PARAMS = ("SIM_ARSPD_RATIO",)
"""Read when there: SITL's simulated pitot (its true ratio); a real vehicle has no SIM_* parameter."""
PARAM_REL_TOL = 1e-3
"""PARAM_VALUE carries float32: values this close are the same parameter."""
PARAM_ABS_TOL = 1e-6
"""The same for values near zero."""
MAX_REQUESTS_IN_FLIGHT = 10
"""PARAM_REQUEST_READs out at once.  ArduPilot queues at most 20 (``GCS_Param.cpp``: ``param_requests(20)``,
shared by every ground station) and drops the rest unanswered; half leaves room for another one."""
SLOT_RTTS = 2.0
"""A request unanswered after this many of the slowest round trips seen is no longer waiting at the vehicle
(it, or its answer, was lost): its place goes to the next one; it is sent again only after ``timeout_s``."""
MIN_SLOT_S = 0.05
"""The shortest such wait [s]: ArduPilot answers from its GCS loop (ArduPlane's 50 Hz: up to 20 ms late)."""
NO_INDEX = 65535
"""PARAM_VALUE's param_index (uint16) in ArduPilot's answer by name: the request's -1."""
MAV_PARAM_ERROR_DOES_NOT_EXIST = 1
"""PARAM_ERROR's error for a name the vehicle does not have (ArduPilot 4.7, MAVSDK's parameter server)."""
SENSOR_MODELS = {"sitl": "ArduPilot SITL's simulated pitot, which reads EAS / EAS2TAS",
                 "calibrated": "a real, calibrated pitot, which reads EAS"}
"""The airspeed sensors a plan's timing can assume (PERF_ARSPD_EAS2TAS in ``uavplan/arduplane/tecs.py``)."""
_OLD_NAMES = {new: (old, scale) for old, (new, scale) in PARAM_ALIASES.items()}
_REPLIES = ["PARAM_VALUE", "PARAM_ERROR"]


def _param_id(msg) -> str:
    pid = msg.param_id
    return (pid.decode(errors="replace") if isinstance(pid, bytes) else pid).rstrip("\x00")


def _candidates(name: str) -> tuple[str, ...]:
    """The names ``name`` has had on ArduPilot: the current one first."""
    return (name, _OLD_NAMES[name][0]) if name in _OLD_NAMES else (name,)


class _ParamSession:
    """One conversation of the parameter protocol with ``target``: every answer it sends is kept,
    whichever request it answers (a late answer to a resent request is as good as the first)."""

    def __init__(self, link: MavLink, target: Target, settings: TransferSettings):
        self.link, self.target, self.settings = link, target, settings
        self.values: dict[str, float] = {}       # by the vehicle's names
        self.refused: set[str] = set()           # PARAM_ERROR DOES_NOT_EXIST
        self.index_names: dict[int, str] = {}    # from answers that carry their index (the list, by index)
        self.count: int | None = None            # the vehicle's param_count
        self.answered = False                    # any PARAM_VALUE from the target
        self.sent: dict = {}                     # request (name or index) -> times sent
        self.rtt_s: float | None = None          # the slowest answer's round trip yet
        self.list_asked = self.list_started = False

    def take(self, msg) -> bool:
        """Keep ``msg`` if the target sent it (other systems' and components' parameters are not its)."""
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (self.target.system, self.target.component):
            return False
        name = _param_id(msg)
        if msg.get_type() == "PARAM_ERROR":
            if msg.error == MAV_PARAM_ERROR_DOES_NOT_EXIST and name:
                self.refused.add(name)
            return True
        self.answered = True
        self.values[name] = float(msg.param_value)
        if msg.param_count > 0:
            self.count = int(msg.param_count)
        if 0 <= msg.param_index < msg.param_count and msg.param_index != NO_INDEX:
            self.index_names[int(msg.param_index)] = name
        return True

    def request_name(self, name: str) -> None:
        self.link.mav.param_request_read_send(self.target.system, self.target.component, name.encode(), -1)

    def request_index(self, index: int) -> None:
        self.link.mav.param_request_read_send(self.target.system, self.target.component, b"", index)

    def list_complete(self) -> bool:
        return self.count is not None and len(self.index_names) >= self.count \
            and all(k in self.index_names for k in range(self.count))

    def pipeline(self, outstanding, send) -> set:
        """Requests for what ``outstanding()`` still wants (in order), each sent again after ``timeout_s``
        without its answer, ``retries`` times; the ones given up are returned.  At most
        :data:`MAX_REQUESTS_IN_FLIGHT` wait at the vehicle: a request unanswered after :meth:`slot_s` (a few
        of the slowest answer's round trips) no longer does — it or its answer was lost — so a lossy link
        does not stall the pipeline on dead requests.  A vehicle that sent no PARAM_VALUE over one request's
        whole patience serves none: it is not asked for the rest."""
        tries, timeout_s = self.settings.retries + 1, self.settings.timeout_s
        sent_at: dict = {}                # request -> when it was last sent, while unanswered
        given_up: set = set()
        while True:
            wanted = [k for k in outstanding() if k not in given_up]
            now = time.monotonic()
            still = set(wanted)
            for k in [k for k in sent_at if k not in still]:                # answered
                self.rtt_s = max(self.rtt_s or 0.0, now - sent_at.pop(k))
            for k in [k for k, t in sent_at.items() if now - t >= timeout_s]:
                del sent_at[k]
                if self.sent[k] >= tries:
                    given_up.add(k)
            if given_up and not self.answered:
                return given_up | set(wanted)
            queue = [k for k in wanted if k not in sent_at and k not in given_up]
            if not queue and not sent_at:
                return given_up
            slot_s = self.slot_s()
            waiting = [t + slot_s for t in sent_at.values() if now - t < slot_s]
            for k in queue[:max(0, MAX_REQUESTS_IN_FLIGHT - len(waiting))]:
                send(k)
                self.sent[k] = self.sent.get(k, 0) + 1
                sent_at[k] = now
                waiting.append(now + slot_s)
            wake = min([t + timeout_s for t in sent_at.values()] + (waiting if len(queue) > len(waiting) else []))
            msg = self.link.recv(_REPLIES, max(wake - time.monotonic(), 0.0))
            if msg is not None:
                self.take(msg)

    def slot_s(self) -> float:
        """How long an unanswered request is taken to wait at the vehicle: :data:`SLOT_RTTS` times the slowest
        round trip seen (at least :data:`MIN_SLOT_S`), at most ``timeout_s`` (before any answer: ``timeout_s``)."""
        if self.rtt_s is None:
            return self.settings.timeout_s
        return min(self.settings.timeout_s, max(SLOT_RTTS * self.rtt_s, MIN_SLOT_S))

    def _drain(self, needed) -> None:
        """The list's stream, until ``timeout_s`` without a new index, or until ``needed()`` is False.  Only the
        list's progress counts: ArduPilot also sends a PARAM_VALUE of each parameter it changes itself
        (BARO1_GND_PRESS, STAT_RUNTIME, … about every second), which never ends."""
        deadline = time.monotonic() + self.settings.timeout_s
        while not self.list_complete() and needed():
            msg = self.link.recv(_REPLIES, deadline - time.monotonic())
            if msg is None:
                return
            before = len(self.index_names)
            if self.take(msg) and len(self.index_names) > before:
                deadline = time.monotonic() + self.settings.timeout_s
                self.list_started = True

    def read_list(self, needed) -> bool:
        """PARAM_REQUEST_LIST (sent again while no stream starts), its stream, then every index the stream lost
        by index (PARAM_REQUEST_READ with an empty name), for as long as ``needed()`` (a name still neither read
        nor known absent: one found in the stream ends it early); True when the vehicle's whole list is in."""
        self.list_asked = True
        for _ in range(self.settings.retries + 1):
            self.link.mav.param_request_list_send(self.target.system, self.target.component)
            self._drain(needed)
            if self.list_started or self.list_complete() or not needed():
                break
        if not self.list_started or self.count is None:
            return self.list_complete()
        self.pipeline(lambda: [k for k in range(self.count) if k not in self.index_names] if needed() else [],
                      self.request_index)
        return self.list_complete()


@dataclass(frozen=True)
class ParamReading:
    """What the vehicle showed of the parameters asked for.

    values : current name -> value in the current unit (an older name's value converted)
    absent : name -> how it is known that the vehicle does not have it
    unknown : name -> why it is neither read nor known absent (the link lost it beyond the patience)
    answered : the vehicle sent a PARAM_VALUE (False: a mission server without parameters)
    list_count : the number of parameters of the vehicle's complete list, when it was read whole
    """

    values: dict[str, float]
    absent: dict[str, str]
    unknown: dict[str, str]
    answered: bool
    list_count: int | None = None

    def unread(self, names=PLAN_PARAMS) -> dict[str, str]:
        """Of ``names``, each one not read, with the reason."""
        return {n: self.absent.get(n) or self.unknown[n] for n in names if n not in self.values}


def _resolved(s: _ParamSession, name: str) -> bool:
    """Read, or said absent (PARAM_ERROR) under each of its names."""
    names = _candidates(name)
    return any(c in s.values for c in names) or all(c in s.refused for c in names)


def _by_name_outstanding(s: _ParamSession, wanted: tuple[str, ...]) -> list[str]:
    """The names still to ask for: each unresolved current name, then its older name once the current one
    went unanswered for a timeout (sent again: a vehicle older than ArduPilot 4.5 does not have it)."""
    out = []
    for name in wanted:
        if _resolved(s, name):
            continue
        current, *older = _candidates(name)
        tried = current in s.refused or s.sent.get(current, 0) >= 2
        out += [c for c in (current, *(older if tried else ())) if c not in s.values and c not in s.refused]
    return out


def _value(s: _ParamSession, name: str) -> float | None:
    if name in s.values:
        return s.values[name]
    if name in _OLD_NAMES and _OLD_NAMES[name][0] in s.values:
        old, scale = _OLD_NAMES[name]
        return s.values[old] * scale
    return None


def _reading(s: _ParamSession, wanted: tuple[str, ...], listed: set[str] | None) -> ParamReading:
    values, absent, unknown = {}, {}, {}
    tries = s.settings.retries + 1
    for name in wanted:
        value = _value(s, name)
        also = f" nor {_OLD_NAMES[name][0]}" if name in _OLD_NAMES else ""
        if value is not None:
            values[name] = value
        elif all(c in s.refused for c in _candidates(name)):
            absent[name] = f"the vehicle does not have it{also} (PARAM_ERROR: does not exist)"
        elif listed is not None:
            absent[name] = f"the vehicle does not have it{also} (not in its complete list of {s.count} parameters)"
        elif not s.list_asked:
            unknown[name] = (f"no answer to {tries} requests by name of {s.settings.timeout_s:g} s each (its "
                             "parameter list was not asked for)")
        elif not s.list_started:
            unknown[name] = (f"no answer to {tries} requests by name of {s.settings.timeout_s:g} s each, and no "
                             "parameter list (PARAM_REQUEST_LIST) came to tell whether it has it")
        else:
            missing = (s.count or 0) - len(s.index_names)
            unknown[name] = (f"no answer to {tries} requests by name of {s.settings.timeout_s:g} s each, and "
                             f"{missing} of its {s.count} parameters never came in its list")
    return ParamReading(values, absent, unknown, s.answered, len(listed) if listed is not None else None)


def read_vehicle_params(link: MavLink, target: Target, names=PLAN_PARAMS, *, optional=(),
                        list_for_optional: bool = True, settings: TransferSettings | None = None) -> ParamReading:
    """The vehicle's values of ``names`` and ``optional`` (ArduPilot's current names and units), with the
    upload's patience ``settings``.

    A name unanswered by name is looked for in the vehicle's complete list (a real ArduPilot does not
    answer a name it does not have: only the list tells lost from absent) — for an ``optional`` name only
    when ``list_for_optional``: a whole list is long over a telemetry radio, so the caller says whether
    knowing that an optional name is absent is worth it.  A vehicle that sends no PARAM_VALUE is asked
    no more (``answered`` False)."""
    s = _ParamSession(link, target, settings or TransferSettings())
    wanted = tuple(names) + tuple(optional)
    s.pipeline(lambda: _by_name_outstanding(s, wanted), s.request_name)
    listed_for = [n for n in wanted if n in names or list_for_optional]

    def needed() -> bool:
        return any(not _resolved(s, n) for n in listed_for)

    listed = set(s.index_names.values()) if s.answered and needed() and s.read_list(needed) else None
    return _reading(s, wanted, listed)


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=PARAM_REL_TOL, abs_tol=PARAM_ABS_TOL)


def vehicle_differences(mission: Mission, vehicle: Mapping[str, float | None],
                        planned: AutopilotParams | None) -> list[str]:
    """Why the vehicle will not fly ``mission`` as planned: each speed command it refuses, and each
    parameter (of :data:`PLAN_PARAMS`) that differs from the one the plan was made for.  Only the
    parameters in ``vehicle`` are compared: one that could not be read is the caller's to refuse
    (:func:`check_vehicle_fits` does)."""
    out = []
    lo, hi = vehicle.get("AIRSPEED_MIN"), vehicle.get("AIRSPEED_MAX")
    if lo is not None and hi is not None:
        refused = [(seq, it.param2) for seq, it in enumerate(mission.wire_items())
                   # (a DO_CHANGE_SPEED without its speed type, None, fails here: TypeError, as it always has)
                   if it.command == MAV_CMD["DO_CHANGE_SPEED"] and int(it.param1) in (0, 1)  # type: ignore[arg-type]
                   and it.param2 is not None and it.param2 > 0 and not lo <= it.param2 <= hi]
        if refused:
            seq, speed = max(refused, key=lambda r: max(lo - r[1], r[1] - hi))
            out.append(f"{len(refused)} of the mission's airspeed commands are outside the vehicle's AIRSPEED_MIN/MAX "
                       f"[{lo:g}, {hi:g}] m/s, which ArduPlane refuses (worst: seq {seq}, {speed:g} m/s)")
    if planned is not None:
        for name in PLAN_PARAMS:
            have = vehicle.get(name)
            want = float(getattr(planned, name))
            if have is not None and not _same(have, want):
                out.append(f"{name}: the plan was made for {want:g}, the vehicle has {have:g}"
                           + (" (another battery: plan it for this one, --params or [battery] capacity_mah)"
                              if name == "BATT_CAPACITY" else ""))
        out += _failsafe_differences(vehicle, planned)
    return out


def _failsafe_differences(vehicle: Mapping[str, float | None], planned: AutopilotParams) -> list[str]:
    """A plan whose reserve is a battery failsafe's threshold (BATT_LOW_MAH / BATT_CRT_MAH) relies on the vehicle
    acting there: a vehicle with that failsafe's action off (0) would fly on into the reserve."""
    out = []
    for mah, act in (("BATT_LOW_MAH", "BATT_FS_LOW_ACT"), ("BATT_CRT_MAH", "BATT_FS_CRT_ACT")):
        threshold, action = float(getattr(planned, mah)), vehicle.get(act)
        if threshold > 0 and action is not None and action == 0:
            out.append(f"{act}: 0, the battery failsafe is off, while the plan's reserve is {mah} = {threshold:g} mAh: "
                       f"set {act} (1 RTL, 2 land) so the vehicle acts there")
    return out


def _planned_sensor(planned: AutopilotParams) -> str | None:
    """The sensor model of the plan: "sitl", "calibrated", or None for an exponent between (neither)."""
    if _same(planned.PERF_ARSPD_EAS2TAS, 1.0):
        return "sitl"
    return "calibrated" if planned.PERF_ARSPD_EAS2TAS == 0.0 else None


def _airspeed_sensor(reading: ParamReading) -> str | None:
    """"sitl" when the vehicle shows SIM_ARSPD_RATIO, "calibrated" when it is known not to have it, else None."""
    if "SIM_ARSPD_RATIO" in reading.values:
        return "sitl"
    return "calibrated" if "SIM_ARSPD_RATIO" in reading.absent else None


def airspeed_sensor_differences(sensor: str | None, vehicle: dict[str, float], planned: AutopilotParams | None) \
        -> list[str]:
    """The plan's airspeed sensor (PERF_ARSPD_EAS2TAS, PERF_ARSPD_RATIO) against the vehicle's: ``sensor``
    "sitl" (it shows SIM_ARSPD_RATIO, in ``vehicle``), "calibrated" (it has none) or None (unknown: no verdict).
    A plan for SITL's pitot flown by a real vehicle (or the other way round) mistimes every leg by the
    EAS2TAS the sensor divides by or not — 3 % at 600 m."""
    if planned is None or sensor is None:
        return []
    out = []
    assumed = _planned_sensor(planned)
    if assumed != sensor:
        why = (f"it shows SIM_ARSPD_RATIO = {vehicle['SIM_ARSPD_RATIO']:g}" if sensor == "sitl"
               else "it has no SIM_ARSPD_RATIO")
        made_for = SENSOR_MODELS.get(assumed or "", "a sensor between the two")
        out.append(f"airspeed sensor: the plan was made for {made_for} "
                   f"(PERF_ARSPD_EAS2TAS = {planned.PERF_ARSPD_EAS2TAS:g}), the vehicle has "
                   f"{SENSOR_MODELS[sensor]} ({why})")
    if sensor == "sitl" and not _same(vehicle["SIM_ARSPD_RATIO"], planned.PERF_ARSPD_RATIO):
        out.append(f"SIM_ARSPD_RATIO: the plan was made for a pitot of true ratio PERF_ARSPD_RATIO = "
                   f"{planned.PERF_ARSPD_RATIO:g}, the vehicle (SITL) has {vehicle['SIM_ARSPD_RATIO']:g}")
    return out


def _refusal(url: str, diffs: list[str], unread: dict[str, str]) -> InputError:
    parts = []
    if diffs:
        parts.append("the vehicle will not fly this mission as planned — " + "; ".join(diffs))
    if unread:
        parts.append("the vehicle's parameters could not all be checked against the plan's — "
                     + "; ".join(f"{name}: {why}" for name, why in unread.items()))
    fixes = ["plan with the vehicle's own parameter file (uavplan plan --params FILE)",
             "set the plan's parameters on the vehicle"] if diffs else []
    if unread:
        fixes.append("check the link (a longer --timeout, more --retries) and that the vehicle runs ArduPlane 4.x")
    fix = ", ".join(fixes)
    return InputError(f"{url}: " + ". ".join(parts) + ". " + fix[0].upper() + fix[1:] + ", or add --force to go on")


def check_vehicle_fits(link: MavLink, target: Target, mission: Mission, planned: AutopilotParams | None, *,
                       force: bool, settings: TransferSettings | None = None, say=print) -> dict:
    """Read the vehicle's parameters with the upload's patience ``settings`` and refuse
    (:class:`~uavplan.errors.InputError`) a mission it will not fly as planned — naming each difference,
    and each parameter of :data:`PLAN_PARAMS` it did not show (lost beyond the patience, or absent):
    unchecked is not the same as fitting — unless ``force`` (a warning line for each).  A vehicle that
    sends no PARAM_VALUE at all (a mission server without parameters) is noted, not refused.

    Returns ``checked``, ``differences``, ``unread`` (name -> why), ``parameters`` (as read, with
    SIM_ARSPD_RATIO when the vehicle has it) and ``airspeed_sensor`` ("sitl", "calibrated", None: unknown —
    also when the plan is for a calibrated pitot, whose verdict SIM_ARSPD_RATIO's absence does not change, and
    the vehicle's whole list was not read just to prove it absent).
    """
    settings = settings or TransferSettings()
    reading = read_vehicle_params(link, target, PLAN_PARAMS, optional=OPTIONAL_PARAMS, settings=settings,
                                  list_for_optional=planned is not None and _planned_sensor(planned) != "calibrated")
    if not reading.answered:
        say(f"note: system {target.system} sent no parameter (PARAM_VALUE; each request sent up to "
            f"{settings.retries + 1} times, {settings.timeout_s:g} s apart): a mission server without parameters; "
            "its parameters were not checked against the plan's")
        return {"checked": False, "differences": [], "unread": {}, "airspeed_sensor": None}
    sensor = _airspeed_sensor(reading)
    diffs = vehicle_differences(mission, reading.values, planned) \
        + airspeed_sensor_differences(sensor, reading.values, planned)
    unread = reading.unread(PLAN_PARAMS)
    if (diffs or unread) and not force:
        raise _refusal(link.url, diffs, unread)
    for name, why in unread.items():
        say(f"warning (--force): {name} not checked: {why}")
    for d in diffs:
        say(f"warning (--force): {d}")
    return {"checked": True, "differences": diffs, "unread": unread, "parameters": dict(reading.values),
            "airspeed_sensor": sensor}
