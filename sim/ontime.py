"""``fly --on-time``'s cores, without I/O: the mission on the plan's clock, the wind from the telemetry, and the
required-time-of-arrival speed law.

* :class:`TimedMission` — the mission's navigation items, the schedule's planned times, the whole mission flown
  in the forecast air from a launch on time (the exporter's own timing), when each item is due after the launch,
  and the airspeed the mission itself commands on the leg into each item.
* :class:`WindEstimate` — ground minus air velocity (the EAS as TAS along the heading), low-pass filtered.
* :class:`OnTimeLaw` — :meth:`~OnTimeLaw.step` ``(telemetry, t_launch_s) -> SpeedCommand | None``: the mission's
  own leg speed, corrected by the difference between the EAS that reaches a waypoint ``horizon_s`` ahead at its
  planned time from here, now, in the estimated wind, and the EAS that would if the aircraft were on time here
  in the forecast wind the mission's commands were made for.  On time in the forecast wind the mission's
  commands stand (a ``deadband_s``); the command is clamped to [AIRSPEED_MIN, AIRSPEED_MAX], and during the
  service inside the scenario's speed band by TECS's overshoot of a step; a command pinned at a limit for 10 s
  while 2 s or more off is said once per target.  Its state (the last command, the last decision, how long
  it has been pinned) is explicit, and :meth:`~OnTimeLaw.refused` forgets a command the vehicle refused.

:class:`sim.monitor.FlightMonitor` decodes the telemetry, calls these and encodes the DO_CHANGE_SPEED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uavplan.arduplane.flight import FlownTrack, fly_mission, mission_points_local
from uavplan.arduplane.mission import MAV_CMD, Mission, is_nav_command
from uavplan.arduplane.tecs import eas2tas
from uavplan.arduplane.timing import eas_for_time_m_s, ground_speed_m_s
from uavplan.errors import UploadError
from uavplan.model.vehicle import AutopilotParams
from uavplan.model.weather import Air

__all__ = ["TimedMission", "timed_mission", "WindEstimate", "Telemetry", "SpeedCommand", "OnTimeLaw",
           "ON_TIME_OVERSHOOT_M_S", "WIND_FILTER"]

ON_TIME_OVERSHOOT_M_S = 1.5
"""The on-time speed law commands this far below the scenario's speed ceiling, and this far above the vehicle's
AIRSPEED_MIN: ArduPlane SITL's TECS overshot a 4 m/s step to the band's top by 1.4 m/s (and undershoots a step
down as far)."""
WIND_FILTER = 0.03
"""The wind estimate's low-pass gain per position report (5 Hz: a 7 s time constant): the wind is steady, the
estimate from one sample is not (sideslip and heading lag in turns)."""


@dataclass
class TimedMission:
    """A mission on the plan's clock (see the module docstring); times in seconds after a launch on time."""

    items: list                              # (seq, item, local position) of the mission's wire items
    nav: list                                # (seq, local position) of its NAV_WAYPOINT / NAV_LAND items
    nav_index: dict                          # seq -> index in ``nav``
    planned: dict                            # seq -> the schedule's planned time [s, mission time]
    timed: list                              # the timed seqs, in planned order
    calm: FlownTrack                         # the mission flown in the forecast air from a launch on time
    lead_s: float                            # launch -> service start
    calm_arrival_s: dict                     # seq -> the calm flight's arrival after launch
    after_launch_s: dict                     # seq -> when it is due after launch (timed: the schedule's)
    leg_eas: dict                            # seq -> the airspeed the mission commands on the leg into it

    def planned_time_here_s(self, seq: int, dist_to_wp_m: float) -> float | None:
        """Seconds after launch at which the calm flight, flying command ``seq``, was ``dist_to_wp_m`` from its
        waypoint (interpolated; the nearest end outside the range)."""
        calm = self.calm
        mask = calm.seq == seq
        if not np.any(mask):
            return None
        wp = self.nav[self.nav_index[seq]][1]
        d = np.linalg.norm(calm.pos_local_m[mask, :2] - wp[:2], axis=1)
        order = np.argsort(d)
        return float(np.interp(dist_to_wp_m, d[order], calm.t_s[mask][order]))

    def legs_left(self, seq_now: int, pos_m: np.ndarray, seq_target: int) -> list[np.ndarray]:
        """The horizontal legs (east, north vectors) from ``pos_m``, flying ``seq_now``, to ``seq_target``."""
        k0, k1 = self.nav_index[seq_now], self.nav_index[seq_target]
        legs = [self.nav[k0][1][:2] - pos_m[:2]]
        legs += [self.nav[k + 1][1][:2] - self.nav[k][1][:2] for k in range(k0, k1)]
        return [leg for leg in legs if float(np.linalg.norm(leg)) > 1e-3]


def timed_mission(mission: Mission, frame, params, schedule, air, *, launch_heading_deg: float = 0.0,
                  need_times: bool = False) -> TimedMission:
    """The :class:`TimedMission` of ``mission`` with the power ``schedule``'s planned times (rows with ``seq`` and
    ``t_s``), flown in ``air`` (the forecast).  ``need_times``: refuse a mission without timed waypoints."""
    _, items = mission_points_local(mission, frame)
    nav = [(seq, np.asarray(pos, dtype=float)) for seq, it, pos in items
           if it.command in (MAV_CMD["NAV_WAYPOINT"], MAV_CMD["NAV_LAND"]) and pos is not None]
    nav_index = {seq: k for k, (seq, _) in enumerate(nav)}
    planned: dict[int, float] = {}
    for r in schedule or []:
        planned.setdefault(r.seq, r.t_s)
    planned = {s: t for s, t in planned.items() if s in nav_index}
    if need_times and not planned:
        raise UploadError("--on-time needs the plan's waypoint times: give --power-schedule (power_schedule.csv "
                          "of the plan)")
    timed = sorted(planned, key=lambda s: planned[s])
    calm = fly_mission(mission, frame, params, launch_heading_deg=launch_heading_deg, record_every=10, air=air)
    arrivals = {w.seq: w.arrival_t_s for w in calm.waypoints if w.arrival_t_s is not None}
    lead_s = 0.0
    if timed:
        if timed[0] not in arrivals:
            raise UploadError(f"mission item {timed[0]} is never reached in calm air ({calm.ended}): the mission "
                              "cannot be timed")
        lead_s = arrivals[timed[0]] - planned[timed[0]]
    calm_arrival_s = {seq: arrivals[seq] for seq, _ in nav if seq in arrivals}
    after_launch_s = {**calm_arrival_s, **{seq: lead_s + t for seq, t in planned.items()}}
    leg_eas: dict[int, float] = {}
    eas = params.AIRSPEED_CRUISE
    for seq, it, _ in items:
        if it.command == MAV_CMD["DO_CHANGE_SPEED"] and it.param2 is not None and it.param2 > 0 \
                and (it.param1 or 0.0) == 0.0:
            eas = float(it.param2)
        elif is_nav_command(it.command):
            leg_eas[seq] = eas
    return TimedMission(items=items, nav=nav, nav_index=nav_index, planned=planned, timed=timed, calm=calm,
                        lead_s=lead_s, calm_arrival_s=calm_arrival_s, after_launch_s=after_launch_s, leg_eas=leg_eas)


@dataclass
class WindEstimate:
    """The wind [east, north, m/s] from the telemetry: ground velocity minus the air velocity (TAS along the
    heading; without a heading along the course, which gets the along-track wind right), low-pass filtered."""

    params: AutopilotParams
    air: Air | None = None                  # the forecast Air (its temperature, for EAS -> TAS)
    wind_en_m_s: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def update(self, eas_m_s: float | None, alt_amsl_m: float | None, vel_ne_m_s, yaw_rad: float | None) -> None:
        if eas_m_s is None or alt_amsl_m is None or eas_m_s < 3.0:
            return
        tas = eas_m_s * eas2tas(self.params, alt_amsl_m, self.air)
        vn, ve = vel_ne_m_s
        gs = math.hypot(vn, ve)
        if gs < 1.0:
            return
        if yaw_rad is not None:
            air = np.array([math.sin(yaw_rad), math.cos(yaw_rad)]) * tas
        else:
            air = np.array([ve, vn]) / gs * tas
        self.wind_en_m_s = self.wind_en_m_s + (np.array([ve, vn]) - air - self.wind_en_m_s) * WIND_FILTER


@dataclass(frozen=True)
class Telemetry:
    """What the law needs of the vehicle now."""

    t_s: float                       # vehicle time of the position report [s]
    pos_m: np.ndarray                # local east, north, up
    eas_m_s: float
    alt_amsl_m: float
    seq: int | None                  # the NAV command in progress
    auto_armed: bool                 # armed and in AUTO
    wind_en_m_s: np.ndarray          # the estimated wind


@dataclass(frozen=True)
class SpeedCommand:
    """A DO_CHANGE_SPEED to send, with why (fly.json's ``speed_commands``)."""

    eas_m_s: float
    target_seq: int
    late_s: float
    plan_eas_m_s: float
    required_eas_m_s: float
    time_left_s: float
    path_left_m: float

    def record(self, t_s: float) -> dict:
        return {"t_vehicle_s": round(t_s, 3), "target_seq": self.target_seq, "late_s": round(self.late_s, 3),
                "eas_m_s": round(self.eas_m_s, 3), "plan_eas_m_s": round(self.plan_eas_m_s, 3),
                "required_eas_m_s": round(self.required_eas_m_s, 3), "time_left_s": round(self.time_left_s, 3),
                "path_left_m": round(self.path_left_m, 1), "result": None}


def _eas_for(legs: list[np.ndarray], tau_s: float, ratio: float, wind: np.ndarray) -> float:
    """The EAS that flies ``legs`` in ``tau_s`` in ``wind`` (bisection over 1-150 m/s; the time falls with EAS),
    each leg with its own head/crosswind."""
    we, wn = float(wind[0]), float(wind[1])
    parts = []
    for leg in legs:
        length = math.hypot(float(leg[0]), float(leg[1]))
        ue, un = float(leg[0]) / length, float(leg[1]) / length
        parts.append((length, we * ue + wn * un, ue * wn - un * we))

    def time_at_eas(eas: float) -> float:
        tas = eas * ratio
        return sum(length / max(ground_speed_m_s(tas, w_a, w_c), 0.1) for length, w_a, w_c in parts)

    return eas_for_time_m_s(time_at_eas, tau_s, 1.0, 150.0)


@dataclass
class OnTimeLaw:
    """The required-time-of-arrival speed law (see the module docstring); ``notes`` collects what it says."""

    mission: TimedMission
    params: AutopilotParams
    air: Air                                      # the forecast Air the mission's commands were made for
    speed_band_m_s: tuple[float, float]           # the timed legs' command band (true; envelope.command_band_m_s)
    service_s: float                              # the service's length: the band applies inside it
    control_period_s: float = 1.0                 # vehicle seconds between decisions
    horizon_s: float = 12.0                       # correct the timing over this much flight ahead
    deadband_s: float = 0.5                       # errors below this leave the mission's own speed commands alone
    last_cmd_m_s: float | None = None             # the last command sent (until the vehicle refuses it)
    last_decision_s: float = -math.inf
    bound_since_s: float | None = None
    bound_said: set = field(default_factory=set)
    notes: list = field(default_factory=list)

    def refused(self) -> None:
        """The vehicle refused the last command: the mission's own speed is in force again."""
        self.last_cmd_m_s = None

    def _target(self, seq: int, t: float, t_launch_s: float) -> int | None:
        m = self.mission
        last_timed = m.timed[-1]
        if m.nav_index[seq] > m.nav_index[last_timed]:
            return None                                   # the service is over
        ahead = [s for s, _ in m.nav[m.nav_index[seq]:] if s in m.after_launch_s
                 and m.nav_index[s] <= m.nav_index[last_timed]]
        return next((s for s in ahead if t_launch_s + m.after_launch_s[s] - t >= self.horizon_s), ahead[-1])

    def _band(self, t_mission_s: float, ratio: float) -> tuple[float, float]:
        lo, hi = self.params.AIRSPEED_MIN, self.params.AIRSPEED_MAX
        if 0.0 <= t_mission_s <= self.service_s:
            # the legs' command band — down to the floor the plan's legs keep ON_TIME_HEADROOM_M_S above, for a floor
            # leg to slow down with — and TECS's overshoot of a commanded step kept from the ceiling and AIRSPEED_MIN
            lo2 = max(lo + ON_TIME_OVERSHOOT_M_S, self.speed_band_m_s[0] / ratio)
            hi2 = min(hi, (self.speed_band_m_s[1] - ON_TIME_OVERSHOOT_M_S) / ratio)
            if lo2 <= hi2:
                return lo2, hi2
        return lo, hi

    def step(self, tel: Telemetry, t_launch_s: float) -> SpeedCommand | None:
        """The speed command to send now, or None (not due, not flying AUTO, the takeoff, the service over, on
        time inside the deadband, or a change under 0.25 m/s)."""
        m, t = self.mission, tel.t_s
        if t - self.last_decision_s < self.control_period_s or not tel.auto_armed:
            return None
        if tel.seq is None or tel.seq not in m.nav_index or tel.seq not in m.after_launch_s or not m.timed:
            return None                                   # takeoff: full throttle, nothing to command
        self.last_decision_s = t
        target = self._target(tel.seq, t, t_launch_s)
        if target is None:
            return None
        tau = t_launch_s + m.after_launch_s[target] - t
        legs = m.legs_left(tel.seq, tel.pos_m, target)
        wp = m.nav[m.nav_index[tel.seq]][1]
        t_here = m.planned_time_here_s(tel.seq, float(np.linalg.norm(wp[:2] - tel.pos_m[:2])))
        if not legs or t_here is None:
            return None
        # on the schedule's clock: the calm flight's own error at this waypoint is lateness too
        t_here += m.after_launch_s[tel.seq] - m.calm_arrival_s.get(tel.seq, m.after_launch_s[tel.seq])
        late = (t - t_launch_s) - t_here
        ratio = eas2tas(self.params, tel.alt_amsl_m, self.air)
        plan_eas = m.leg_eas.get(tel.seq, self.params.AIRSPEED_CRUISE)
        forecast = np.array(self.air.wind_en_m_s(tel.alt_amsl_m))
        eas_req = (plan_eas + _eas_for(legs, max(tau, 0.5), ratio, tel.wind_en_m_s)
                   - _eas_for(legs, max(m.after_launch_s[target] - t_here, 0.5), ratio, forecast))
        lo, hi = self._band(t - t_launch_s - m.lead_s, ratio)
        eas = min(max(eas_req, lo), hi)
        if abs(late) < self.deadband_s and self.last_cmd_m_s is None:
            return None                                   # on time: the mission's own command stands
        self._pinned(t, eas != eas_req and abs(late) >= 2.0, late, target, eas_req, eas, lo, hi)
        if self.last_cmd_m_s is not None and abs(eas - self.last_cmd_m_s) < 0.25:
            return None
        self.last_cmd_m_s = eas            # until the vehicle says otherwise (its ACK arrives with the telemetry)
        return SpeedCommand(eas_m_s=eas, target_seq=target, late_s=late, plan_eas_m_s=plan_eas,
                            required_eas_m_s=eas_req, time_left_s=tau,
                            path_left_m=sum(float(np.linalg.norm(leg)) for leg in legs))

    def _pinned(self, t: float, pinned: bool, late: float, target: int, eas_req: float, eas: float, lo: float,
                hi: float) -> None:
        """Say once per target when the command has been pinned at a limit for 10 s while 2 s or more off."""
        if not pinned:
            self.bound_since_s = None
            return
        if self.bound_since_s is None:
            self.bound_since_s = t
        elif t - self.bound_since_s >= 10.0 and target not in self.bound_said:
            self.bound_said.add(target)
            self.notes.append(f"{abs(late):.0f} s {'late' if late > 0 else 'early'}: beyond what the speed range "
                              f"recovers before seq {target} — needs EAS {eas_req:.1f} m/s, flying {eas:.1f} m/s "
                              f"({lo:.1f}-{hi:.1f})")
