"""``uavplan check``: fly a mission, judge feasibility and the rate along the flown path.

The verdict is FAIL, with one reason per problem, when
* a DO_CHANGE_SPEED is outside [AIRSPEED_MIN, AIRSPEED_MAX] (ArduPlane ignores it);
* a waypoint's altitude (before a landing sequence's DO_LAND_START) is outside the scenario's
  [altitude_min_m, altitude_max_m], or the
  flown altitude leaves it by more than ``altitude_tolerance_m`` during the service window;
* the flown airspeed leaves the scenario's [speed_min_m_s, speed_max_m_s] during service;
* a waypoint is passed farther than WP_RADIUS away (``closest_m``), a leg's cross-track error
  exceeds ``xtrack_tolerance_m`` (not the lead-in into the first timed waypoint: it settles the turn
  onto the service's line), or a waypoint's arrival is more than ``timing_tolerance_s``
  off its planned time (planned times come from the power schedule; the arrival is the switch
  time ``reached_t_s`` plus the distance left at the switch over the ground speed, because
  ArduPlane switches to the next leg up to the acceptance radius early);
* the minimum end-to-end rate along the flown path falls more than ``rate_tolerance_bps_hz``
  below the planned minimum, or the interference exceeds I0 by more than
  ``interference_tolerance_db``.  The planned minimum of an ``autopilot``-model mission (T + 1
  timed waypoints) is the one it guarantees along its flown representation, recomputed here
  from the mission and the schedule (:mod:`uavplan.optimise.flown`, with the check's timing tolerance as
  tau); of any other mission, the rate at each slot's waypoint with the slot's power;
* with a wind, a timed leg would need an airspeed outside [AIRSPEED_MIN, AIRSPEED_MAX] to keep
  its planned ground velocity (no speed command could keep the timing);
* the flight does not complete (a waypoint never reached, the time limit hit).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from sim.comms import CommsTrace, comms_along_track, intervals
from uavplan.arduplane.endurance import EnduranceBudget, battery_refusal, flight_endurance
from uavplan.arduplane.envelope import default_timing_margin_s, flight_envelope
from uavplan.arduplane.flight import FlownTrack, fly_mission, mission_points_local
from uavplan.arduplane.mission import MAV_CMD, Mission
from uavplan.arduplane.tecs import eas2tas, reading_of_tas_m_s
from uavplan.arduplane.timing import time_to_waypoint_s
from uavplan.errors import MissionValidationError
from uavplan.frames import LocalFrame
from uavplan.model.airspace import clearance_m
from uavplan.model.channel import link_model
from uavplan.model.rate import ergodic_rate
from uavplan.model.scenario import Scenario, scenario_to_dict
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air
from uavplan.optimise.flown import FlownRepresentation, users_position_at
from uavplan.optimise.result import utc_text
from uavplan.units import lin_to_db, w_to_dbm
from uavplan.voyage.tracks import datetime_text

__all__ = ["CheckOptions", "CheckResult", "match_inputs", "run_check", "write_track_csv",
           "SCHEMA"]

SCHEMA = "uavplan.check/1"
PREDICTION_SHARE = 0.05
"""A recorded flight's airspeed may leave the flight model's prediction by more than the tolerance for this share of
the service (SITL's plane at its 14 m/s floor: 1-3 % of the service, TECS's dips in the steepest turns)."""

NAV_COMMANDS = (MAV_CMD["NAV_TAKEOFF"], MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_RETURN_TO_LAUNCH"], MAV_CMD["NAV_LAND"])


@dataclass(frozen=True, kw_only=True)
class CheckOptions:
    """Tolerances and simulation settings of a check (None = derived, see each)."""

    rate_tolerance_bps_hz: float = 0.05
    interference_tolerance_db: float = 0.5
    timing_tolerance_s: float | None = None     # default max(5 s, 10 % of a slot)
    xtrack_tolerance_m: float | None = None     # default 2 x WP_RADIUS
    altitude_tolerance_m: float = 25.0
    speed_tolerance_m_s: float = 0.5            # the flown airspeed (EAS) beyond AIRSPEED_MIN / AIRSPEED_MAX
    airspeed_prediction_m_s: float = 1.5        # a recorded flight's airspeed beyond the flight model's prediction
    recorded_position_tolerance_m: float = 2.0  # a recorded flight: its logged positions against its navigation's
    comm_step_s: float = 1.0
    dt_s: float = 0.02
    wind_en_m_s: tuple[float, float] | None = None   # a constant true wind instead of the scenario's forecast
    wind_error_en_m_s: tuple[float, float] = (0.0, 0.0)  # the true wind's difference from the forecast
    launch_heading_deg: float = 0.0
    max_flight_s: float = 6 * 3600.0            # a flight not finished by then FAILs ("did not finish")


@dataclass
class CheckResult:
    doc: dict[str, Any]
    track: FlownTrack
    comms: CommsTrace
    mission_t_s: np.ndarray
    planned_local_m: np.ndarray
    reasons: list[str] = field(default_factory=list)
    start_unix_s: float | None = None   # the scenario's [time] start_utc
    endurance: EnduranceBudget | None = None   # the battery budget of the flight judged

    @property
    def passed(self) -> bool:
        return self.doc["verdict"] == "PASS"


def flown_air(scenario: Scenario, options: "CheckOptions") -> Air:
    """The air a check flies in: the scenario's forecast (``[weather]``), or ``options.wind_en_m_s`` as a
    constant wind with the forecast's temperature, plus ``options.wind_error_en_m_s``."""
    air = scenario.weather.air()
    if options.wind_en_m_s is not None:
        air = air.with_constant_wind(*options.wind_en_m_s, source="--wind")
    return air.with_wind_error(*options.wind_error_en_m_s)


def _planned_lead_s(mission: Mission, frame: LocalFrame, params: AutopilotParams, planned_of_seq: dict,
                    track: FlownTrack, options: "CheckOptions", forecast: Air, flown: Air) -> float:
    """Seconds from launch to service start (t = 0) for a launch on time, in the forecast air (the
    exporter's own timing)."""
    if planned_of_seq:
        seq, t_plan = min(planned_of_seq.items(), key=lambda kv: kv[1])
    else:
        first = next((w for w in track.waypoints), None)
        if first is None:
            return 0.0
        seq, t_plan = first.seq, 0.0
    as_forecast = flown.layers == forecast.layers
    event = next((w for w in track.waypoints if w.seq == seq), None)
    if as_forecast and event is not None and event.arrival_t_s is not None:
        return event.arrival_t_s - t_plan
    try:
        return time_to_waypoint_s(mission, frame, params, seq, launch_heading_deg=options.launch_heading_deg,
                                  dt_s=options.dt_s, air=forecast) - t_plan
    except MissionValidationError:
        return 0.0


HOME_MISMATCH_M = 1000.0


def match_inputs(mission: Mission, scenario: Scenario, schedule: list | None) -> list[str]:
    """Check that the mission, the power schedule and the scenario belong together.

    Errors (:class:`MissionValidationError`, exit 2): a schedule row whose seq is no NAV_WAYPOINT
    of the mission (named: numbered for the other autopilot's seq convention — ArduPilot's home is
    seq 0, PX4 has none — or for another mission), a row count other than the scenario's T slots
    (T + 1 with the end row), slot times off the scenario's slot grid, and a home more than
    1 km from the scenario's (the ground below the TBS) when a schedule claims the mission is a
    plan of this scenario.  Returns warnings that say what is not checked."""
    warnings: list[str] = []
    sc = scenario
    frame = sc.frame
    wire = mission.wire_items()
    waypoint_seqs = {seq for seq, it in enumerate(wire) if it.command == MAV_CMD["NAV_WAYPOINT"]
                     and seq >= mission.seq_offset}
    home = mission.home if mission.flavour == "ardupilot" else None
    if home is None:
        home = next((it for it in wire
                     if it.command == MAV_CMD["NAV_TAKEOFF"] and (it.latitude_deg or it.longitude_deg)), None)
    home_off_m = None
    if home is not None and (home.latitude_deg or home.longitude_deg):
        # (one of latitude and longitude may be unset: None reaches numpy as NaN, as it always has)
        hx, hy, _ = frame.geodetic_to_local(home.latitude_deg, home.longitude_deg,  # type: ignore[arg-type]
                                            sc.origin.alt_amsl_m)
        site = sc.launch_site_m
        home_off_m = float(math.hypot(hx - site[0], hy - site[1]))
    if not schedule:
        if home_off_m is not None and home_off_m > HOME_MISMATCH_M:
            warnings.append(f"the mission's home is {home_off_m / 1000:.1f} km from the scenario's launch site; a "
                            "plan of this scenario starts there")
        return warnings
    seqs = [r.seq for r in schedule]
    missing = [q for q in seqs if q not in waypoint_seqs]
    if missing:
        hint = "another mission"
        for shift, other in ((-1, "ardupilot"), (1, "px4")):
            if all(q + shift in waypoint_seqs for q in seqs):
                why = "ArduPilot keeps home at seq 0" if other == "ardupilot" else "PX4 has no home item"
                hint = (f"a {other}-numbered mission ({why}) "
                        f"while this mission is {mission.flavour}-numbered; export the mission and the schedule "
                        "together with the same --autopilot")
        raise MissionValidationError(
            f"power schedule: {len(missing)} of {len(seqs)} rows name a seq that is no NAV_WAYPOINT of the mission "
            f"(first: seq {missing[0]}): the schedule is for {hint}")
    slots, slot_s = sc.time.slots, sc.time.slot_s
    if len(schedule) not in (slots, slots + 1):
        raise MissionValidationError(
            f"power schedule: {len(schedule)} rows, but the scenario has T = {slots} slots ({slots} rows, or "
            f"{slots + 1} with the end row, expected): the schedule is of another scenario")
    off = max(abs(r.t_s - k * slot_s) for k, r in enumerate(schedule))
    if off > 1e-3:
        k = max(range(len(schedule)), key=lambda k: abs(schedule[k].t_s - k * slot_s))
        raise MissionValidationError(
            f"power schedule: row {k + 1} starts at t = {schedule[k].t_s:g} s, but the scenario's slot "
            f"{k + 1} starts at {k * slot_s:g} s (slot_s = {slot_s:g} s): the schedule is of another scenario")
    if home_off_m is not None and home_off_m > HOME_MISMATCH_M:
        raise MissionValidationError(
            f"the mission's home is {home_off_m / 1000:.1f} km from the scenario's launch site (the ground below "
            "the TBS unless [launch] position_m), where a plan of this scenario starts: the mission and its "
            "schedule are of another scenario (check against that one)")
    return warnings


def _shifted(flown: FlownTrack, lead_s: float) -> FlownTrack:
    """A recorded track in mission time as seconds from the planned launch."""
    events = [replace(w, reached_t_s=None if w.reached_t_s is None else w.reached_t_s + lead_s,
                      closest_t_s=None if w.closest_t_s is None else w.closest_t_s + lead_s) for w in flown.waypoints]
    return replace(flown, t_s=flown.t_s + lead_s, waypoints=events)


@dataclass
class _Judged:
    """A mission flown (or recorded) against a scenario: what the check's rules look at, and what they
    find (``reasons`` fail the check, ``notes`` inform; both in the order the rules run)."""

    scenario: Scenario
    model: Any                      # the scenario's LinkModel
    params: AutopilotParams
    options: CheckOptions
    track: FlownTrack               # times from the planned launch
    lead_s: float                   # planned launch -> service start
    items: list                     # (seq, item, local position) of the mission's positional items
    schedule: list | None
    sched_t_s: np.ndarray
    sched_p_w: np.ndarray
    planned_of_seq: dict            # seq -> planned arrival [s, mission time]
    timing_tol_s: float
    xtrack_tol_m: float
    recorded: bool                  # a recorded flight, not a simulated one
    forecast: Air                   # the scenario's weather: what the plan was made for
    air: Air                        # the air flown
    reasons: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    waypoints: list[dict] = field(default_factory=list)
    planned_local_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    service_altitude_m: tuple[float, float] = (math.nan, math.nan)
    comms: CommsTrace | None = None
    rates: dict[str, Any] = field(default_factory=dict)
    endurance: EnduranceBudget | None = None
    battery_record: dict | None = None         # a recorded flight's own battery record against the model
    airspace: list | None = None               # [airspace]: the least clearance from every zone (check.json)
    predicted: FlownTrack | None = None        # a recorded flight's prediction: the flight model's flight of it

    @property
    def mission_t_s(self) -> np.ndarray:
        return self.track.t_s - self.lead_s

    @property
    def home_waypoints(self) -> set[int]:
        """The flight home — recovery, not service: neither the service's altitude band nor its cross-track
        tolerance (the leg starts with the turn home) applies.  In AUTO before an RTL (the battery's economy,
        ``VehicleProfile.return_speed_m_s``) a NAV_WAYPOINT above home followed by the NAV_RETURN_TO_LAUNCH; in a
        landing sequence the waypoints after its DO_LAND_START before the NAV_LAND (the NAV_LAND's own leg, the
        final approach, is judged)."""
        home = np.asarray(self.track.home_local_m, dtype=float)
        navs = [(seq, it, pos) for seq, it, pos in self.items if it.command in NAV_COMMANDS]
        out = {a[0] for a, b in zip(navs[:-1], navs[1:])
               if a[1].command == MAV_CMD["NAV_WAYPOINT"] and b[1].command == MAV_CMD["NAV_RETURN_TO_LAUNCH"]
               and a[2] is not None and math.hypot(a[2][0] - home[0], a[2][1] - home[1]) < 1.0}
        landing = False
        for seq, it, _ in self.items:
            landing = (landing or it.command == MAV_CMD["DO_LAND_START"]) and it.command != MAV_CMD["NAV_LAND"]
            if landing and it.command == MAV_CMD["NAV_WAYPOINT"]:
                out.add(seq)
        return out


def _planned_schedule(model, schedule: list | None, notes: list[str]):
    """(times [s], powers [W], seq -> planned time) of the power schedule; without one, a constant power
    min(P_max, E0/(T dt)) and no timed waypoints (and a note saying so)."""
    if schedule:
        planned_of_seq: dict[int, float] = {}
        for r in schedule:
            planned_of_seq.setdefault(r.seq, r.t_s)
        return np.array([r.t_s for r in schedule]), np.array([r.power_w for r in schedule]), planned_of_seq
    const_w = min(model.max_power_w, model.energy_budget_j / (model.slots * model.slot_s))
    notes.append(f"no power schedule: a constant {const_w:.3g} W = min(P_max, E0/(T*dt)) is assumed and "
                 "waypoint times are not checked")
    return np.array([0.0]), np.array([const_w]), {}


def _fly(mission: Mission, scenario: Scenario, params: AutopilotParams, schedule: list | None,
         options: CheckOptions, flown: FlownTrack | None, simulated: FlownTrack | None = None) -> _Judged:
    """Simulate the flight (or take the recorded one onto the plan's clock) and gather what the rules need."""
    sc = scenario
    notes = list(match_inputs(mission, sc, schedule))
    frame = sc.frame
    model = link_model(sc)
    forecast, air = sc.weather.air(), flown_air(sc, options)
    track = simulated if simulated is not None else fly_mission(
        mission, frame, params, air=air, dt_s=options.dt_s, launch_heading_deg=options.launch_heading_deg,
        max_time_s=options.max_flight_s)
    sched_t, sched_p, planned_of_seq = _planned_schedule(model, schedule, notes)
    # The planned launch lead: when the mission, launched on time in calm air, reaches its first timed
    # waypoint (the exporter's own timing, from the same model).
    lead = _planned_lead_s(mission, frame, params, planned_of_seq, track, options, forecast, air)
    predicted = track if flown is not None else None
    if flown is not None:
        track = _shifted(flown, lead if flown.clock == "mission" else 0.0)
        notes.append(f"the flight judged is the recorded one ({flown.notes[0] if flown.notes else 'a log'}), on the "
                     "plan's clock; feasibility statistics from its samples")
    _, items = mission_points_local(mission, frame)
    return _Judged(scenario=sc, model=model, params=params, options=options, track=track, lead_s=lead, items=items,
                   schedule=schedule, sched_t_s=sched_t, sched_p_w=sched_p, planned_of_seq=planned_of_seq,
                   timing_tol_s=(options.timing_tolerance_s if options.timing_tolerance_s is not None
                                 else default_timing_margin_s(model.slot_s)),
                   xtrack_tol_m=(options.xtrack_tolerance_m if options.xtrack_tolerance_m is not None
                                 else 2.0 * params.WP_RADIUS),
                   recorded=flown is not None, notes=notes, forecast=forecast, air=air, predicted=predicted)


def _rule_schedule_power(j: _Judged) -> None:
    """The schedule's power within [uav] max_tx_power_dbm, its energy within the budget."""
    if not j.schedule:
        return
    model = j.model
    served = j.sched_p_w[: model.slots]
    if np.max(served) > model.max_power_w * (1 + 1e-6):
        k = int(np.argmax(served))
        j.reasons.append(f"power schedule slot {k + 1}: {w_to_dbm(served[k]):.2f} dBm is above [uav] "
                         f"max_tx_power_dbm = {j.scenario.uav.max_tx_power_dbm:g} dBm")
    energy_j = float(np.sum(served) * model.slot_s)
    if energy_j > model.energy_budget_j * (1 + 1e-6):
        j.reasons.append(f"power schedule: transmit energy {energy_j:.1f} J is above [uav] energy_budget_j = "
                         f"{model.energy_budget_j:g} J")


def _rule_speed_commands(j: _Judged) -> None:
    """Every DO_CHANGE_SPEED inside [AIRSPEED_MIN, AIRSPEED_MAX] (ArduPlane ignores the others)."""
    p = j.params
    for seq, speed in j.track.ignored_speed_commands:
        j.reasons.append(f"DO_CHANGE_SPEED seq {seq}: {speed:g} m/s is outside [AIRSPEED_MIN, AIRSPEED_MAX] = "
                         f"[{p.AIRSPEED_MIN:g}, {p.AIRSPEED_MAX:g}] m/s; ArduPlane ignores it")


def _rule_commanded_altitudes(j: _Judged) -> None:
    """Every waypoint before a landing sequence inside the scenario's altitude band."""
    z_lo, z_hi = j.scenario.uav.altitude_min_m, j.scenario.uav.altitude_max_m
    planned = []
    landing = False   # a landing sequence (from DO_LAND_START on) is recovery, not service: no altitude band
    for seq, it, pos in j.items:
        landing = landing or it.command == MAV_CMD["DO_LAND_START"]
        if it.command != MAV_CMD["NAV_WAYPOINT"] or landing or seq in j.home_waypoints:
            continue
        planned.append(pos)
        if pos[2] > z_hi + 1e-6:
            j.reasons.append(f"waypoint seq {seq}: altitude {pos[2]:.1f} m is above [uav] altitude_max_m = {z_hi:g} m")
        elif pos[2] < z_lo - 1e-6:
            j.reasons.append(f"waypoint seq {seq}: altitude {pos[2]:.1f} m is below [uav] altitude_min_m = {z_lo:g} m")
    j.planned_local_m = np.array(planned, dtype=float).reshape(-1, 3)


def _waypoint_row(j: _Judged, w) -> dict:
    planned = j.planned_of_seq.get(w.seq)
    reached = None if w.reached_t_s is None else w.reached_t_s - j.lead_s
    arrival = None if w.arrival_t_s is None else w.arrival_t_s - j.lead_s
    err = None if (planned is None or arrival is None) else arrival - planned
    sc = j.scenario
    return {"seq": w.seq, "planned_t_s": planned, "reached_t_s": None if reached is None else round(reached, 3),
            "arrival_t_s": None if arrival is None else round(arrival, 3),
            "planned_utc": utc_text(sc, planned), "arrival_utc": utc_text(sc, arrival),
            "error_s": None if err is None else round(err, 3), "closest_m": round(w.closest_m, 3),
            "xtrack_max_m": round(w.xtrack_max_m, 3), "xtrack_rms_m": round(w.xtrack_rms_m, 3),
            "reached_by": w.how or None, "_err": err, "_reached": reached}


def _rule_waypoints(j: _Judged) -> None:
    """Every waypoint reached, passed within WP_RADIUS, its leg within the cross-track tolerance and its
    arrival within the timing tolerance (one reason per kind, naming the worst)."""
    late, missed, wide = [], [], []
    track, p, opt = j.track, j.params, j.options
    # the first timed waypoint's leg is the lead-in: the approach that settles the turn onto the service's
    # line and the speed; its cross-track is the turn itself, not a flown service leg (the arrival at the
    # first timed waypoint and its timing are judged as every other)
    first_timed = min(j.planned_of_seq, key=j.planned_of_seq.__getitem__) if j.planned_of_seq else None
    home = j.home_waypoints
    for w in track.waypoints:
        row = _waypoint_row(j, w)
        err, reached = row.pop("_err"), row.pop("_reached")
        j.waypoints.append(row)
        if reached is None:
            if j.recorded and row["planned_t_s"] is None and track.seq.size and w.seq >= int(np.max(track.seq)):
                j.notes.append(f"waypoint seq {w.seq} (untimed) is beyond the recorded flight")
                continue
            j.reasons.append(f"waypoint seq {w.seq} was never reached ({track.ended})")
            continue
        # a recorded position is the autopilot's estimate logged at its own instants: in ArduPlane SITL's logs
        # up to 1 m farther than the distance its navigation switched the waypoint at ("Reached waypoint #3
        # dist 49m", 50.7 m from the logged track)
        if w.closest_m > p.WP_RADIUS + (opt.recorded_position_tolerance_m if j.recorded else 0.0):
            missed.append((w.closest_m, w.seq))
        # with an [airspace], the transit and the flight home bend round the keep-out zones: those untimed legs
        # are judged by their clearance (the airspace rule), not by the service's cross-track tolerance
        detour = j.scenario.airspace.fenced and w.seq not in j.planned_of_seq
        if w.xtrack_max_m > j.xtrack_tol_m and w.seq != first_timed and w.seq not in home and not detour:
            wide.append((w.xtrack_max_m, w.seq))
        if err is not None and abs(err) > j.timing_tol_s:
            late.append((abs(err), w.seq, err, row["planned_t_s"]))
    n_wp = len(track.waypoints)
    if missed:
        d, seq = max(missed)
        j.reasons.append(f"{len(missed)} of {n_wp} waypoints passed farther than WP_RADIUS {p.WP_RADIUS:g} m "
                         f"(worst: seq {seq}, {d:.0f} m away): the turn is too tight for the bank limit at this speed")
    if wide:
        d, seq = max(wide)
        j.reasons.append(f"{len(wide)} legs with cross-track error above {j.xtrack_tol_m:g} m (worst: into seq {seq}, "
                         f"{d:.0f} m)")
    if late:
        a, seq, err, planned = max(late)
        j.reasons.append(f"{len(late)} of {n_wp} waypoints reached more than {j.timing_tol_s:g} s off plan (worst: "
                         f"seq {seq} {a:.1f} s {'late' if err > 0 else 'early'}, planned t = {planned:g} s)")


def _rule_finished(j: _Judged) -> None:
    """The flight ends before the check's time limit."""
    if j.track.ended.startswith("time limit"):
        j.reasons.append(f"the flight did not finish: {j.track.ended}")


def _rule_wind(j: _Judged) -> None:
    """With a wind, every timed leg's planned ground velocity needs an airspeed inside
    [AIRSPEED_MIN, AIRSPEED_MAX] (else no speed command can keep the timing)."""
    p, air = j.params, j.air
    datum = j.scenario.origin.alt_amsl_m
    timed = sorted((j.planned_of_seq[seq], np.asarray(pos)) for seq, it, pos in j.items
                   if it.command == MAV_CMD["NAV_WAYPOINT"] and seq in j.planned_of_seq)
    bad = []
    if not air.calm and len(timed) > 1:
        for (t0, p0), (t1, p1) in zip(timed[:-1], timed[1:]):
            if t1 > t0:
                wind = np.array([*air.wind_en_m_s(datum + 0.5 * (p0[2] + p1[2])), 0.0])
                need = float(np.linalg.norm((p1 - p0) / (t1 - t0) - wind))
                if not p.AIRSPEED_MIN <= need <= p.AIRSPEED_MAX:
                    bad.append((need, t1))
    if bad:
        need, t1 = max(bad, key=lambda x: abs(x[0] - 0.5 * (p.AIRSPEED_MIN + p.AIRSPEED_MAX)))
        j.reasons.append(f"in the wind flown ({air.describe()}), {len(bad)} timed legs need an airspeed outside "
                         f"[AIRSPEED_MIN, AIRSPEED_MAX] (worst: {need:.1f} m/s on the leg ending at t = {t1:g} s): "
                         "no speed command can keep the plan's timing")


def _eas_m_s(j: _Judged, track: FlownTrack) -> np.ndarray:
    """The airspeed the aircraft's sensor reads along ``track`` [m/s, EAS]: what AIRSPEED_MIN and AIRSPEED_MAX bound."""
    datum = j.scenario.frame.alt_amsl_m
    return np.array([reading_of_tas_m_s(j.params, float(v), eas2tas(j.params, datum + float(z), j.air))
                     for v, z in zip(track.airspeed_m_s, track.pos_local_m[:, 2])])


def _rule_service_limits(j: _Judged) -> None:
    """During service: the airspeed the autopilot holds (EAS) inside [AIRSPEED_MIN, AIRSPEED_MAX] (within the
    tolerance: the stall margin the vehicle keeps, and its structural limit); a recorded flight's airspeed inside the
    flight model's own prediction of that mission (within ``airspeed_prediction_m_s``: TECS's dips in the banked turns
    at the floor are the model's too); the flown altitude inside [uav] altitude limits (within the tolerance).  The
    scenario's [uav] speed limits bound the planned legs: what the flight shows of them is a note, not a verdict (a
    leg planned at the floor dips below it in a turn, as TECS flies it).  A flight that never reaches the service
    fails."""
    sc, opt, track, p = j.scenario, j.options, j.track, j.params
    mt = j.mission_t_s
    service = (mt >= 0) & (mt <= j.model.slots * j.model.slot_s)
    if not np.any(service):
        j.reasons.append("the flight never reaches the service window")
        return
    tol = opt.speed_tolerance_m_s
    eas = _eas_m_s(j, track)[service]
    e_min, e_max = float(np.min(eas)), float(np.max(eas))
    if e_min < p.AIRSPEED_MIN - tol:
        j.reasons.append(f"flown airspeed during service down to {e_min:.1f} m/s (EAS): below AIRSPEED_MIN = "
                         f"{p.AIRSPEED_MIN:g} m/s, the stall margin the autopilot keeps, by more than {tol:g} m/s")
    if e_max > p.AIRSPEED_MAX + tol:
        j.reasons.append(f"flown airspeed during service up to {e_max:.1f} m/s (EAS): above AIRSPEED_MAX = "
                         f"{p.AIRSPEED_MAX:g} m/s by more than {tol:g} m/s")
    if j.predicted is not None and len(j.predicted.t_s) > 1:
        # the model's airspeed at the same mission time: beyond the tolerance for more than a short share of the
        # service (TECS's dips in the turns at the floor last seconds, a wrong model or vehicle the whole service)
        pred = np.interp(mt[service], j.predicted.t_s - j.lead_s, _eas_m_s(j, j.predicted))
        off = eas - pred
        ptol, share = opt.airspeed_prediction_m_s, float(np.mean(np.abs(eas - pred) > opt.airspeed_prediction_m_s))
        if share > PREDICTION_SHARE:
            k = int(np.argmax(np.abs(off)))
            j.reasons.append(f"flown airspeed during service more than {ptol:g} m/s off the flight model's prediction "
                             f"of this mission for {share:.0%} of the service (at most {PREDICTION_SHARE:.0%}; "
                             f"worst {off[k]:+.1f} m/s at t = {mt[service][k]:.0f} s): not the vehicle the plan was "
                             "made for, or not its mission")
    sv_min, sv_max = float(np.min(track.airspeed_m_s[service])), float(np.max(track.airspeed_m_s[service]))
    j.notes.append(f"flown airspeed during service {sv_min:.1f}-{sv_max:.1f} m/s (true), {e_min:.1f}-{e_max:.1f} m/s "
                   f"(EAS); the legs were planned inside [uav] speed limits [{sc.uav.speed_min_m_s:g}, "
                   f"{sc.uav.speed_max_m_s:g}] m/s (true)")
    z_lo, z_hi = sc.uav.altitude_min_m, sc.uav.altitude_max_m
    z = track.pos_local_m[service, 2]
    alt_min, alt_max = float(np.min(z)), float(np.max(z))
    j.service_altitude_m = (alt_min, alt_max)
    if alt_max > z_hi + opt.altitude_tolerance_m or alt_min < z_lo - opt.altitude_tolerance_m:
        j.reasons.append(f"flown altitude during service {alt_min:.0f}-{alt_max:.0f} m leaves [uav] altitude limits "
                         f"[{z_lo:g}, {z_hi:g}] m by more than {opt.altitude_tolerance_m:g} m")


def _rule_communication(j: _Judged) -> None:
    """Along the flown path, the rate at or above the planned minimum (within the tolerance) and the
    interference at or below I0 (within the tolerance)."""
    opt, model = j.options, j.model
    comms = comms_along_track(model, j.mission_t_s, j.track.pos_local_m, j.sched_t_s, j.sched_p_w,
                              step_s=opt.comm_step_s)
    j.comms = comms
    relief = j.scenario.fleet.relief_slots           # a campaign's relief: its handover slots are silent
    sample_rate = _planned_min_rate(model, j.items, j.schedule, from_slot=relief)
    guaranteed = _guaranteed_min_rate(j.scenario, model, j.params, j.items, j.schedule, j.timing_tol_s,
                                      from_slot=relief)
    planned_rate = sample_rate if guaranteed is None else guaranteed["min_rate_bps_hz"]
    if guaranteed is not None:
        j.notes.append(f"planned minimum = the rate the plan guarantees along the flown representation (every "
                       f"instant, arrivals within {j.timing_tol_s:g} s, path within "
                       f"{guaranteed['position_margin_m']:.1f} m of the legs): {planned_rate:.3f} bit/s/Hz; at the "
                       f"slot waypoints {sample_rate:.3f} bit/s/Hz")
    if relief:
        j.notes.append(f"a relief: on station from the service start, silent through its {relief} handover slot(s); "
                       f"its rate is judged from t = {relief * model.slot_s:g} s")
    serving = comms.t_s >= relief * model.slot_s - 1e-9
    flown_rate = float(np.min(comms.rate_bps_hz[serving])) if np.any(serving) else math.nan
    limit_dbm = j.scenario.channel.interference_limit_dbm
    over_iv = intervals(comms.t_s, comms.interference_dbm > limit_dbm + opt.interference_tolerance_db, opt.comm_step_s)
    below_iv = intervals(comms.t_s, serving & (comms.rate_bps_hz < planned_rate - opt.rate_tolerance_bps_hz),
                         opt.comm_step_s)
    j.rates = {"flown": flown_rate, "planned": planned_rate, "samples": sample_rate, "guarantee": guaranteed,
               "over_iv": over_iv, "below_iv": below_iv}
    if np.any(serving) and flown_rate < planned_rate - opt.rate_tolerance_bps_hz:
        k = int(np.argmin(np.where(serving, comms.rate_bps_hz, np.inf)))
        j.reasons.append(f"min rate along the flown path {flown_rate:.3f} bit/s/Hz (t = {comms.t_s[k]:g} s) is below "
                         f"the planned minimum {planned_rate:.3f} bit/s/Hz by more than {opt.rate_tolerance_bps_hz:g} "
                         f"({sum(b - a for a, b in below_iv):.0f} s below)")
    if over_iv:
        worst = float(np.max(comms.interference_dbm))
        j.reasons.append(f"interference at the protected user reaches {worst:.2f} dBm (> I0 = {limit_dbm:g} dBm + "
                         f"{opt.interference_tolerance_db:g} dB) for {sum(b - a for a, b in over_iv):.0f} s")


def _rule_endurance(j: _Judged) -> None:
    """Home with the battery's reserve: the energy model's current integrated along the flight judged (the charge
    drawn at each waypoint's arrival goes on its row of ``waypoints``)."""
    sc = j.scenario
    radio = (j.sched_t_s, j.sched_p_w) if j.schedule else (None, None)
    budget = flight_endurance(j.track, j.items, j.params, lead_s=j.lead_s,
                              service_s=j.model.slots * j.model.slot_s, datum_amsl_m=sc.origin.alt_amsl_m,
                              radio_t_s=radio[0], radio_w=radio[1], reserve_mah=sc.battery.reserve_mah,
                              capacity_mah=sc.battery.capacity_mah)
    j.endurance = budget
    for row in j.waypoints:
        if row["reached_t_s"] is not None:
            used = budget.consumed_at(row["reached_t_s"] + j.lead_s)
            row["consumed_mah"] = round(used, 1)
            row["remaining_mah"] = round(budget.capacity_mah - used, 1)
    measured = j.track.battery_consumed_mah if j.recorded else None
    if measured is not None and np.any(np.isfinite(measured)):
        logged = np.isfinite(measured)
        t_end = float(np.asarray(j.track.t_s)[logged][-1])
        used, model = float(measured[logged][-1]), budget.consumed_at(t_end) - budget.consumed_at(
            float(np.asarray(j.track.t_s)[logged][0]))
        j.battery_record = {"measured_consumed_mah": round(used, 1), "model_consumed_mah": round(model, 1),
                            "measured_over_model": round(used / model, 4) if model > 0 else None,
                            "measured_remaining_mah": round(budget.capacity_mah - used, 1)}
        j.notes.append(f"battery: the log's own record says {used:.0f} mAh consumed by its end, the energy model "
                       f"along the flown path {model:.0f} mAh ({used / model:.3f} x)" if model > 0 else
                       f"battery: the log's own record says {used:.0f} mAh consumed")
        if budget.capacity_mah - used < budget.reserve_mah:
            j.reasons.append(f"battery: the log's own record says {used:.0f} mAh consumed, "
                             f"{budget.capacity_mah - used:.0f} mAh left, below the {budget.reserve_mah:.0f} mAh "
                             f"reserve ({budget.reserve_source})")
            return
    if not j.track.ended.startswith("time limit"):
        refusal = battery_refusal(budget, wind=f"the air flown ({j.air.describe()})" if not j.air.calm else "still air")
        if refusal is not None:
            j.reasons.append(refusal.split(". Shorten")[0].replace("the flight needs", "the flight flown draws", 1))


# The check's rules, in the order their reasons are reported (ArduPilot's pre-arm checks are the model:
# one small function per check, a list that runs them, one place that reports).
def _rule_airspace(j: _Judged) -> None:
    """[airspace]: the least clearance of the whole flight (takeoff to landing) from every zone's boundary —
    positive on the allowed side — and from each protected vessel's stand-off circle during the service (the vessel
    where it is at that instant); a breach (negative) FAILs, as does a climb through the fence's ceiling."""
    sc = j.scenario
    a = sc.airspace
    if not (a.fenced or a.ceiling_m):
        return
    pos, t = j.track.pos_local_m, j.mission_t_s
    out = []
    for z in sc.zones():
        c = clearance_m(z, pos)
        k = int(np.argmin(c))
        out.append({"zone": z.name, "inclusion": z.inclusion, "least_clearance_m": round(float(c[k]), 2),
                    "t_s": round(float(t[k]), 2)})
    if a.standoff_m > 0:
        service = (t >= 0.0) & (t <= sc.duration_s)
        if np.any(service):
            users = users_position_at(j.model, t[service])
            for u in range(users.shape[1]):
                d = np.linalg.norm(pos[service, :2] - users[:, u, :2], axis=1) - a.standoff_m
                k = int(np.argmin(d))
                out.append({"zone": f"stand-off of protected vessel {u + 1}", "inclusion": False,
                            "least_clearance_m": round(float(d[k]), 2), "t_s": round(float(t[service][k]), 2)})
    for z in out:
        if z["least_clearance_m"] < 0.0:
            how = "leaves the operating area" if z["inclusion"] else f"enters {z['zone']}"
            j.reasons.append(f"airspace: the flown path {how} by {-z['least_clearance_m']:.0f} m at t = "
                             f"{z['t_s']:.0f} s (mission time)")
    if a.ceiling_m:
        k = int(np.argmax(pos[:, 2]))
        out.append({"zone": "ceiling", "inclusion": True, "least_clearance_m": round(float(a.ceiling_m - pos[k, 2]), 2),
                    "t_s": round(float(t[k]), 2)})
        if pos[k, 2] > a.ceiling_m:
            j.reasons.append(f"airspace: the flown path climbs {pos[k, 2] - a.ceiling_m:.0f} m above the fence's "
                             f"ceiling ({a.ceiling_m:g} m) at t = {t[k]:.0f} s")
    j.airspace = out


RULES = (_rule_schedule_power, _rule_speed_commands, _rule_commanded_altitudes, _rule_waypoints, _rule_finished,
         _rule_wind, _rule_service_limits, _rule_communication, _rule_endurance, _rule_airspace)


def _rounded(x: float, digits: int):
    return None if math.isnan(x) else round(x, digits)


def _check_doc(j: _Judged) -> dict[str, Any]:
    """The ``check.json`` document (schema ``uavplan.check/1``)."""
    st, track, comms, opt, sc = j.track.stats, j.track, j.comms, j.options, j.scenario
    assert comms is not None            # _rule_communication's
    alt_min, alt_max = j.service_altitude_m
    feas = {
        "airspeed_min_m_s": round(st["v_min"], 3), "airspeed_max_m_s": round(st["v_max"], 3),
        "dvdt_max_m_s2": round(st["dvdt_max"], 4), "bank_max_deg": round(st["bank_max_deg"], 3),
        "bank_at_limit_s": round(st["bank_saturated_s"], 2), "turn_rate_max_deg_s": round(st["turn_rate_max_deg_s"], 3),
        "load_factor_max": round(st["load_factor_max"], 4), "climb_max_m_s": round(st["climb_max"], 3),
        "sink_max_m_s": round(st["sink_max"], 3), "service_altitude_min_m": round(alt_min, 2),
        "service_altitude_max_m": round(alt_max, 2),
    }
    return {
        "schema": SCHEMA,
        "verdict": "FAIL" if j.reasons else "PASS",
        "reasons": j.reasons,
        "notes": j.notes,
        "waypoints": j.waypoints,
        "min_rate_flown_bps_hz": _rounded(j.rates["flown"], 6),
        "min_rate_planned_bps_hz": _rounded(j.rates["planned"], 6),
        "min_rate_planned_at_samples_bps_hz": _rounded(j.rates["samples"], 6),
        "guarantee": j.rates["guarantee"],
        "min_snr_flown_db": round(float(np.min(comms.snr_db)), 4) if comms.t_s.size else None,
        "intervals": {"interference_above_limit_s": j.rates["over_iv"], "rate_below_planned_s": j.rates["below_iv"]},
        "feasibility": feas,
        "launch_lead_s": round(j.lead_s, 3),
        "endurance": _endurance_doc(j),
        **({} if j.airspace is None else {"airspace": j.airspace}),
        "start_utc": utc_text(sc, 0.0),
        "launch_utc": utc_text(sc, -j.lead_s),
        "flight": {"ended": track.ended, "duration_s": round(float(track.t_s[-1]) if track.t_s.size else 0.0, 3),
                   "steps": track.steps, "dt_s": track.dt_s},
        "parameters": j.params.as_dict(),
        "tolerances": {"rate_bps_hz": opt.rate_tolerance_bps_hz,
                       "interference_db": opt.interference_tolerance_db, "timing_s": j.timing_tol_s,
                       "xtrack_m": j.xtrack_tol_m, "altitude_m": opt.altitude_tolerance_m,
                       "speed_m_s": opt.speed_tolerance_m_s, "airspeed_prediction_m_s": opt.airspeed_prediction_m_s,
                       "miss_m": j.params.WP_RADIUS},
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opt).items()},
        "weather": {"forecast": j.forecast.as_dict(), "flown": j.air.as_dict()},
        "scenario": scenario_to_dict(sc),
    }


def _endurance_doc(j: _Judged) -> dict[str, Any] | None:
    """check.json's ``endurance``: the budget of the flight judged, and what is left at the service's start, at
    the start of the return and at home."""
    b = j.endurance
    if b is None:
        return None
    doc = b.as_dict()
    left = lambda t: round(b.capacity_mah - b.consumed_at(t), 1)   # noqa: E731
    doc["remaining_at_service_start_mah"] = left(b.phases_s["service"][0])
    doc["remaining_at_return_start_mah"] = left(b.phases_s["return"][0])
    doc["remaining_at_landing_mah"] = left(b.phases_s["landing"][0])
    doc["flight"] = "recorded" if j.recorded else "simulated"
    if j.battery_record is not None:
        doc["battery_record"] = j.battery_record
    return doc


def run_check(mission: Mission, scenario: Scenario, params: AutopilotParams, *,
              schedule: list | None = None, options: CheckOptions = CheckOptions(),
              flown: FlownTrack | None = None, simulated: FlownTrack | None = None) -> CheckResult:
    """Fly ``mission`` against ``scenario``, run every rule of :data:`RULES` and produce the check document.

    ``flown`` (times in mission time, e.g. :func:`sim.flight_log.read_fly_log` of a ``fly.csv``)
    replaces the simulated flight: the check then judges what was really flown, on the plan's clock.
    ``simulated`` is the simulator's flight of this mission in the air the check flies, already flown (the
    pipeline's endurance flight): it is not flown again.
    """
    j = _fly(mission, scenario, params, schedule, options, flown, simulated)
    for rule in RULES:
        rule(j)
    assert j.comms is not None          # _rule_communication's
    return CheckResult(doc=_check_doc(j), track=j.track, comms=j.comms, mission_t_s=j.mission_t_s,
                       planned_local_m=j.planned_local_m, reasons=j.reasons, start_unix_s=scenario.start_unix_s,
                       endurance=j.endurance)


def _guaranteed_min_rate(sc: Scenario, model, params: AutopilotParams, items, schedule, timing_tol: float, *,
                         from_slot: int = 0):
    """The minimum an ``autopilot``-model mission guarantees on its flown representation
    (:mod:`uavplan.optimise.flown`) over its slots from ``from_slot`` on, recomputed from the mission's timed
    waypoints and the schedule's power; None for other missions (a ``paper``-model scenario, or no T + 1 timed
    waypoints)."""
    if sc.flight.model != "autopilot" or not schedule or len(schedule) != model.slots + 1:
        return None

    pos_of_seq = {seq: pos for seq, it, pos in items if it.command == MAV_CMD["NAV_WAYPOINT"]}
    rows = sorted(schedule, key=lambda r: r.t_s)
    if any(r.seq not in pos_of_seq for r in rows):
        return None
    waypoints = np.array([pos_of_seq[r.seq] for r in rows], dtype=float)
    try:
        envelope = replace(flight_envelope(sc, params), timing_margin_s=timing_tol)
    except ValueError:
        return None
    rep = FlownRepresentation(model, envelope)
    power = np.array([r.power_w for r in rows[: model.slots]])
    q = float(np.min(rep.guaranteed_snr(waypoints, power)[min(from_slot, model.slots - 1):]))
    interference = rep.worst_interference_w(waypoints, power)
    return {"min_rate_bps_hz": round(float(ergodic_rate(q, model.rician_k)), 6),
            "min_snr_db": round(float(lin_to_db(q)), 4),
            "max_interference_dbm": round(float(w_to_dbm(np.max(interference))), 4),
            "timing_margin_s": timing_tol, "position_margin_m": round(envelope.position_margin_m, 3)}


def _planned_min_rate(model, items, schedule, *, from_slot: int = 0) -> float:
    """Min end-to-end rate at the planned waypoint of each slot from ``from_slot`` on, with the planned power."""
    if not schedule:
        return math.nan
    pos_of_seq = {seq: pos for seq, it, pos in items if it.command == MAV_CMD["NAV_WAYPOINT"]}
    rates = []
    for k, r in enumerate(schedule[: model.slots]):
        pos = pos_of_seq.get(r.seq)
        if pos is None or k < from_slot:
            continue
        pos = np.asarray(pos, dtype=float)
        slot = min(int(round(r.t_s / model.slot_s)), model.slots - 1)
        snr = r.power_w * model.access_coef[slot] * np.linalg.norm(pos - model.ship_m[slot]) ** -model.exponent
        if model.backhaul_kind == "tbs":
            bh = model.backhaul_coef[slot] * np.linalg.norm(pos - model.tbs_m) ** -model.exponent
        else:
            bh = model.satellite_backhaul_snr
        rates.append(float(min(ergodic_rate(snr, model.rician_k), ergodic_rate(bh, model.rician_k))))
    return min(rates) if rates else math.nan


def write_track_csv(result: CheckResult, frame: LocalFrame, *, every_s: float = 0.5) -> str:
    """``track.csv``: t_s (mission time), lat_deg, lon_deg, alt_amsl_m, airspeed_m_s, bank_deg, seq
    (and utc, with the scenario's ``[time] start_utc``)."""

    tr = result.track
    if tr.t_s.size == 0:
        return "t_s,lat_deg,lon_deg,alt_amsl_m,airspeed_m_s,bank_deg,seq\n"
    stride = max(1, int(round(every_s / (tr.t_s[1] - tr.t_s[0]))) if tr.t_s.size > 1 else 1)
    idx = np.arange(0, tr.t_s.size, stride)
    geo = frame.pos_local_to_geodetic(tr.pos_local_m[idx])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    start = result.start_unix_s
    w.writerow(["t_s", "lat_deg", "lon_deg", "alt_amsl_m", "airspeed_m_s", "bank_deg", "seq"]
               + (["utc"] if start is not None else []))
    mt = result.mission_t_s[idx]
    for k, i in enumerate(idx):
        w.writerow([f"{mt[k]:.2f}", f"{geo[k, 0]:.8f}", f"{geo[k, 1]:.8f}", f"{geo[k, 2]:.2f}",
                    f"{tr.airspeed_m_s[i]:.3f}", f"{tr.bank_deg[i]:.3f}", int(tr.seq[i])]
                   + ([datetime_text(start + mt[k], millis=True)] if start is not None else []))
    return buf.getvalue()
