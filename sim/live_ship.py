"""``uavplan fly --ais``: follow the served ship live, and re-plan the rest of the service when it leaves the plan.

:class:`LiveShip` is driven by :class:`sim.monitor.FlightMonitor` (``tick`` from its receive loop).  Every
``poll_s`` (wall) it reads the AIS source (:mod:`uavplan.voyage.live`) on the flight's UTC clock; each new report of
the served ship (``--mmsi``) is logged beside the plan's forecast at that instant (``ais_track`` of fly.json, the
deviation in metres) and — from the launch's wait on, in transit and in service — the rest of the plan is tested
against the live forecast
(:func:`forecast_holds`: the planned path and power against the ship's live track, every second, by the check's own
evaluation :func:`sim.comms.comms_at`).  The plan's guarantee holds for the flown path within its margins (eps, tau)
of the planned one with the ship on its forecast, so the nominal path against the forecast it was made for is at or
above the guarantee; when the nominal path against the *live* forecast falls below it (or the interference above
the limit) from the first waypoint a re-plan could still move, the ship has left what the plan's margins tolerate.
The rates fly.csv reports are from then on against the live forecast.

When the test fails the deviation is *detectable*: fly says why, and

* without ``--replan`` advises: it re-plans the remainder (cheap: tens of milliseconds) and says what the new plan
  would guarantee against what the old one now does, once per departure;
* with ``--replan`` re-plans the remainder from the timed waypoint the vehicle is flying to (or the next one when it
  is less than ``guard_s`` away: the upload must land before the vehicle moves on; before the service — on the
  ground before the launch, or in transit — from the second, the first keeping its time; on the ground the whole
  service too, :func:`whole_on_the_ground`, flown instead when it guarantees more), joins it to the mission
  (:func:`mission_io.remainder.join_remainder`), uploads it while the vehicle flies AUTO, verified by read-back
  (:func:`mission_io.vehicle_io.upload_and_verify`), and from then on follows the joined mission (its times, power,
  on-time law, battery budget).  A failed upload leaves the old mission flying, and says so.

Every re-plan goes to ``replans`` (fly.json): mission time and UTC of the detection and of the mission on the
vehicle, why, the slot it starts from, the guarantee before and after, compute and upload times, uploaded, verified.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mission_io.export import make_export
from mission_io.remainder import join_remainder
from mission_io.transfer import compare_missions, download_mission
from mission_io.vehicle_io import upload_and_verify
from sim.comms import comms_at
from sim.monitor import timing_of
from uavplan.arduplane.envelope import flight_envelope
from uavplan.errors import InfeasibleError, UavplanError, UploadError
from uavplan.model.channel import LinkModel, link_model
from uavplan.optimise.flown import ship_position_at
from uavplan.optimise.planner import plan_scenario
from uavplan.optimise.replan import live_scenario, replan_remainder
from uavplan.optimise.result import read_result
from uavplan.voyage.live import LiveShips

if TYPE_CHECKING:       # sim.monitor's FlightMonitor drives this class
    from mission_io.transfer import TransferSettings
    from sim.monitor import FlightMonitor
    from uavplan.arduplane.envelope import FlightEnvelope
    from uavplan.voyage.live import AisSource

__all__ = ["LiveShip", "LiveSettings", "ForecastCheck", "forecast_holds", "warm_up"]


@dataclass(frozen=True)
class ForecastCheck:
    """The rest of the plan as planned, against a forecast: its lowest rate and highest interference."""

    holds: bool
    min_rate_bps_hz: float
    max_interference_dbm: float
    worst_t_s: float            # mission time of the lowest rate
    deviation_m: float          # largest horizontal distance between the forecasts over the rest [m]

    def why(self, guarantee_bps_hz: float, limit_dbm: float) -> str:
        parts = []
        if self.min_rate_bps_hz < guarantee_bps_hz:
            parts.append(f"the rest of the plan would give {self.min_rate_bps_hz:.2f} bit/s/Hz at t = "
                         f"{self.worst_t_s:.0f} s, below its guarantee {guarantee_bps_hz:.2f}")
        if self.max_interference_dbm > limit_dbm:
            parts.append(f"interference {self.max_interference_dbm:.2f} dBm over the limit {limit_dbm:g} dBm")
        return "; ".join(parts) + f" (the ship up to {self.deviation_m:.0f} m off the plan's forecast)"


def forecast_holds(plan_model: LinkModel, live_model: LinkModel, waypoints_t_s: np.ndarray, waypoints_m: np.ndarray,
                   schedule_t_s: np.ndarray, schedule_power_w: np.ndarray, *, from_t_s: float,
                   guarantee_bps_hz: float, interference_limit_dbm: float, step_s: float = 1.0) -> ForecastCheck:
    """Does the rest of the plan (from mission time ``from_t_s``) still keep its guarantee with the ship on the
    live forecast?  (The nominal path: the planned waypoints at their times, straight between.)"""
    end = live_model.slots * live_model.slot_s
    t = np.arange(max(from_t_s, 0.0), end, step_s)
    if t.size == 0:
        return ForecastCheck(True, math.inf, -math.inf, from_t_s, 0.0)
    pos = np.column_stack([np.interp(t, waypoints_t_s, waypoints_m[:, j]) for j in range(3)])
    c = comms_at(live_model, t, pos, schedule_t_s, schedule_power_w)
    dev = np.linalg.norm((ship_position_at(live_model, t) - ship_position_at(plan_model, t))[:, :2], axis=1)
    worst = int(np.argmin(c.rate_bps_hz))
    min_rate, max_i = float(c.rate_bps_hz[worst]), float(np.max(c.interference_dbm))
    holds = min_rate >= guarantee_bps_hz and max_i <= interference_limit_dbm + 1e-6
    return ForecastCheck(holds, min_rate, max_i, float(t[worst]), float(np.max(dev)))


@dataclass
class LiveSettings:
    mmsi: int
    replan: bool = False
    poll_s: float = 0.25              # seconds (wall or vehicle) between reads of the AIS source
    guard_s: float | None = None      # vehicle seconds before a waypoint inside which the re-plan starts after it
    guarantee_bps_hz: float | None = None   # the plan's guaranteed minimum rate (result.json); None: the nominal
    waypoints_m: np.ndarray | None = None   # the plan's T+1 waypoints exactly (result.json); None: the mission's
    steady_cog_deg_s: float = 0.5     # the ship turns faster than this, or
    steady_sog_m_s2: float = 0.05     # changes speed faster than this: it is manoeuvring (its forecast will change)


@dataclass
class LiveShip:
    monitor: FlightMonitor
    source: AisSource
    settings: LiveSettings
    transfer: TransferSettings                     # of the link (a re-plan's upload)
    track: list[dict[str, Any]] = field(default_factory=list)      # fly.json "ais_track"
    replans: list[dict[str, Any]] = field(default_factory=list)    # fly.json "replans"
    # (first slot, waypoints [m], guarantee): the plan, then each re-plan
    plans: list[tuple[int, np.ndarray, float | None]] = field(default_factory=list)
    _last_poll: float = -math.inf
    _last_poll_vehicle: float = -math.inf
    _busy: bool = False
    _departed: bool = False           # the live forecast is outside the current plan's margins (said once)

    def __post_init__(self) -> None:
        m = self.monitor
        self.ships = LiveShips(source=self.source.url)
        self.plan_model = link_model(m.scenario)         # the forecast the plan on the vehicle was made for
        self.first_model = self.plan_model               # ... and the one the flight started with
        self.plan_scenario = m.scenario
        self.first_start_unix_s = m.scenario.start_unix_s   # the plan's own clock (None: the feed is live)
        self.envelope: FlightEnvelope | None = None
        self.warm_up_s: float | None = None         # the re-plan made ready before the flight (warm_up)
        sc = m.scenario
        self.protected = {int(x) for x in sc.satellite_users.mmsi} if sc.satellite_users.pattern == "ais" else set()
        self.guarantee_bps_hz = self.settings.guarantee_bps_hz
        self.guarantee_note = "" if self.guarantee_bps_hz is not None else "nominal"
        self.guard_s = self.settings.guard_s if self.settings.guard_s is not None else 0.5 * sc.time.slot_s
        self.waypoints_m = self.settings.waypoints_m
        self._last_replan_t_s = -math.inf
        self._busy_vehicle_s = 2.0        # vehicle seconds from detection to the mission on the vehicle (measured)
        self._last_failed = False         # the last re-plan was not put on the vehicle

    # -- the loop --------------------------------------------------------------------------
    def tick(self, wall_s: float) -> None:
        """Read the source every ``poll_s`` of wall time or of the vehicle's (a simulator ahead of the wall clock is
        polled on its own clock: every report is judged when it is due)."""
        t_vehicle = self.monitor._now()
        if self._busy or (wall_s - self._last_poll < self.settings.poll_s
                          and t_vehicle - self._last_poll_vehicle < self.settings.poll_s):
            return
        self._last_poll, self._last_poll_vehicle = wall_s, t_vehicle
        self._busy = True
        try:
            utc = self.monitor.utc_now_s()
            shift = self._clock_shift_s()
            if shift is None:            # the recording's timeline is placed once the flight's clock is known
                return
            self.ships.shift_s = shift
            new = self.ships.feed(self.source.poll(utc - shift), utc)
            for line in self.source.drain_notes():
                self.monitor._note(line)
            served = [r for r in new if r.mmsi == self.settings.mmsi]
            if served or any(r.mmsi in self.protected for r in new):
                self._on_reports(served)
        finally:
            self._busy = False

    # -- the ship ----------------------------------------------------------------------------
    def _clock_shift_s(self) -> float | None:
        """The flight's clock minus the reports' [s]: 0 for a scenario without ``[time] start_utc`` (the feed is
        live), else the flight's service start minus the scenario's — a voyage recorded for a plan at 12:00 played
        to a flight that starts its service at 14:30 meets the ship as the plan did (a live feed for a plan flown at
        its own time: 0); None until the flight's clock is known (the launch)."""
        s0 = self.first_start_unix_s
        if s0 is None:
            return 0.0
        s1 = self._service_start_unix_s()
        return None if s1 is None or (self.monitor.t_launch_s is None) else s1 - s0

    def _service_start_unix_s(self) -> float | None:
        """The service start in UTC on the flight's clock (the planned launch plus the lead, through the vehicle's
        SYSTEM_TIME) — where the UAV is at mission time t is where the ship is at this + t — else the scenario's."""
        m = self.monitor
        if m.t_launch_s is not None and m.vehicle.utc_offset_s is not None:
            return m.t_launch_s + m.lead_s + m.vehicle.utc_offset_s
        return m.scenario.start_unix_s

    def _on_reports(self, served: list) -> None:
        m = self.monitor
        start = self._service_start_unix_s()
        for r in served:
            x, y, _ = m.frame.geodetic_to_local(r.lat_deg, r.lon_deg, 0.0)
            row = {"utc": r.t_unix_s, "t_s": None if start is None else round(r.t_unix_s - start, 3),
                   "lat_deg": r.lat_deg, "lon_deg": r.lon_deg, "sog_m_s": r.sog_m_s, "cog_deg": r.cog_deg,
                   "east_m": round(float(x), 2), "north_m": round(float(y), 2)}
            if start is not None and 0.0 <= r.t_unix_s - start <= self.plan_model.slots * self.plan_model.slot_s:
                f = ship_position_at(self.first_model, [r.t_unix_s - start])[0]
                now = ship_position_at(self.plan_model, [r.t_unix_s - start])[0]
                row["forecast_east_m"], row["forecast_north_m"] = round(float(f[0]), 2), round(float(f[1]), 2)
                row["deviation_m"] = round(float(math.hypot(x - f[0], y - f[1])), 2)
                row["deviation_current_m"] = round(float(math.hypot(x - now[0], y - now[1])), 2)
            self.track.append(row)
        reports = self.ships.reports.get(self.settings.mmsi, [])
        if start is None or not reports:
            return
        try:
            live = live_scenario(self.plan_scenario, reports, start_unix_s=start,
                                 protected={k: v for k, v in self.ships.reports.items() if k in self.protected})
            live_model = link_model(live)
        except UavplanError as exc:
            m._note(f"AIS: the live track cannot be used ({exc})")
            return
        m.view.model = live_model          # rates now: against the ship where it is
        t_m = m.mission_time_s(m._now_precise())
        service_s = self.plan_model.slots * self.plan_model.slot_s
        # before the service too — on the ground waiting for the launch, or in transit: the re-plan then starts from
        # the second timed waypoint (the first, where the transit ends, keeps its time: a relief still arrives as
        # planned, before the vehicle it relieves leaves), uploaded before the launch or on the way out
        if t_m is None or not t_m < service_s or len(m.timed) != self.plan_model.slots + 1 or m.view.sched_t is None:
            return
        self._check(live, live_model, t_m)

    def first_plan(self) -> None:
        """The plan as the flight starts (its waypoints and guarantee), for the picture."""
        if not self.plans and self.monitor.timed:
            _, ps = self._waypoints()
            self.plans.append((0, ps.copy(), self.guarantee_bps_hz))

    def _waypoints(self):
        """(times, positions) of the timed waypoints of the mission on the vehicle: the plan's own positions where
        known (the mission's are rounded to 1e-7 deg and 1 cm: a plan on a leg limit would break it by a hair)."""
        m = self.monitor
        ts = np.array([m.planned[s] for s in m.timed])
        if self.waypoints_m is None or len(self.waypoints_m) != len(ts):
            self.waypoints_m = np.array([m.nav[m.nav_index[s]][1] for s in m.timed], dtype=float).reshape(-1, 3)
        return ts, self.waypoints_m

    def manoeuvring(self) -> str:
        """What the served ship is doing that its forecast (dead reckoning on its last course and speed) does not
        follow — "turning 3.0 deg/s", "slowing 0.20 m/s^2" — over its last 10 s of reports; "" when steady."""
        reports = self.ships.reports.get(self.settings.mmsi, [])
        recent = [r for r in reports if r.t_unix_s >= reports[-1].t_unix_s - 10.0] if reports else []
        turn = accel = 0.0
        for a, b in zip(recent, recent[1:]):
            dt = max(b.t_unix_s - a.t_unix_s, 1e-3)
            if a.cog_deg is not None and b.cog_deg is not None:
                turn = max(turn, abs((b.cog_deg - a.cog_deg + 180.0) % 360.0 - 180.0) / dt)
            if a.sog_m_s is not None and b.sog_m_s is not None:
                accel = max(accel, abs(b.sog_m_s - a.sog_m_s) / dt)
        out = []
        if turn > self.settings.steady_cog_deg_s:
            out.append(f"turning {turn:.1f} deg/s")
        if accel > self.settings.steady_sog_m_s2:
            out.append(f"changing speed {accel:.2f} m/s^2")
        return " and ".join(out)

    def _check(self, live, live_model, t_m: float) -> None:
        m = self.monitor
        assert m.view.sched_t is not None and m.view.sched_p is not None    # _on_reports checks before it calls
        ts, ps = self._waypoints()
        limit = m.scenario.channel.interference_limit_dbm
        relief_s = m.scenario.fleet.relief_slots * self.plan_model.slot_s     # a campaign's relief: silent till then
        if self.guarantee_bps_hz is None:          # no result.json: the plan's nominal minimum for its own forecast
            nominal = forecast_holds(self.plan_model, self.plan_model, ts, ps, m.view.sched_t, m.view.sched_p,
                                     from_t_s=relief_s, guarantee_bps_hz=0.0, interference_limit_dbm=limit)
            self.guarantee_bps_hz = nominal.min_rate_bps_hz
        self.first_plan()
        g = self.guarantee_bps_hz
        k = self._from_slot(t_m)
        if k >= len(ts) - 1:
            return
        # judged from the first waypoint a re-plan could still move (before it the vehicle is committed), and where
        # the plan transmits
        check = forecast_holds(self.plan_model, live_model, ts, ps, m.view.sched_t, m.view.sched_p,
                               from_t_s=max(float(ts[k]), relief_s), guarantee_bps_hz=g, interference_limit_dbm=limit)
        if check.holds:
            if self._departed:
                m._note(f"AIS: the ship is back within the plan's margins (the rest of the plan gives "
                        f"{check.min_rate_bps_hz:.2f} >= {g:.2f} bit/s/Hz)")
            self._departed = False
            return
        first = not self._departed
        self._departed = True
        if not (self.settings.replan or first):
            return
        moving = self.manoeuvring()
        if (moving or self._last_failed) and t_m - self._last_replan_t_s < self.plan_model.slot_s:
            return       # a re-plan within the last slot, and the ship still manoeuvring (its next forecast will
            #              differ) or that re-plan not put on the vehicle: at most one a slot
        why = check.why(g, limit) + (f"; the ship is {moving}" if moving else "")
        m._note(f"AIS: t = {t_m:.0f} s, the ship has left the plan's forecast: {why}")
        self._last_replan_t_s = t_m
        self._replan(live, live_model, t_m, k, why, upload=self.settings.replan)
        self._last_failed = bool(self.replans) and not self.replans[-1]["uploaded"]

    # -- the re-plan ------------------------------------------------------------------------
    def guard_vehicle_s(self) -> float:
        """How far ahead (vehicle seconds) the waypoint a re-plan starts from must be: ``guard_s``, and at least twice
        the vehicle time the last re-plan took from its detection to its mission verified on the vehicle (compute,
        upload, read-back; a simulator at a speed-up flies further meanwhile), plus a second."""
        return max(self.guard_s, 1.0 + 2.0 * self._busy_vehicle_s)

    def _eta_s(self, seq_target: int) -> float | None:
        """Vehicle seconds until the vehicle reaches ``seq_target`` along the mission's legs at its ground speed now
        (None when its position or current command is unknown)."""
        m, v = self.monitor, self.monitor.vehicle
        if v.pos_m is None or v.seq not in m.nav_index or m.nav_index[v.seq] > m.nav_index[seq_target]:
            return None
        length = sum(float(np.linalg.norm(leg)) for leg in m.tm.legs_left(v.seq, v.pos_m, seq_target))
        return length / max(math.hypot(*v.vel_ne_m_s), 1.0)

    def _from_slot(self, t_m: float) -> int:
        """The timed waypoint the re-plan starts from: the one the vehicle flies to (the second when it is still
        before the service: the first is where its transit ends), or a later one while it is — by the plan's clock
        or by its own flight, whichever is sooner — less than :meth:`guard_vehicle_s` away."""
        m = self.monitor
        seq = m.vehicle.seq
        if seq in m.timed:
            k = m.timed.index(seq)
        elif seq in m.nav_index and m.nav_index[seq] < m.nav_index[m.timed[0]]:
            k = 1
        else:
            k = next((i for i, s in enumerate(m.timed) if m.planned[s] > t_m), len(m.timed) - 1)
        guard = self.guard_vehicle_s()
        while k < len(m.timed):
            eta = self._eta_s(m.timed[k])
            ahead = m.planned[m.timed[k]] - t_m
            if (ahead if eta is None else min(ahead, eta)) >= guard:
                break
            k += 1
        return max(k, 1)

    def _energy_left_j(self, k: int) -> float:
        m = self.monitor
        dt = self.plan_model.slot_s
        t, p = m.view.sched_t, m.view.sched_p
        assert t is not None and p is not None      # a re-plan is made only for a mission with its schedule
        used = sum(float(p[np.searchsorted(t, j * dt, side="right") - 1]) * dt for j in range(k))
        return max(self.plan_scenario.uav.energy_budget_j - used, 0.0)

    def _replan(self, live, live_model, t_m: float, k: int, why: str, *, upload: bool) -> None:
        m = self.monitor
        assert self.guarantee_bps_hz is not None    # _check sets it first
        entry: dict[str, Any] = {"detected_t_s": round(t_m, 3), "detected_utc": round(m.utc_now_s(), 3), "why": why,
                                 "from_slot": k, "vehicle_seq": m.vehicle.seq,
                                 "previous_guarantee_bps_hz": round(self.guarantee_bps_hz, 4), "uploaded": False,
                                 "verified": False}
        self.replans.append(entry)
        if k >= self.plan_model.slots - 1:
            entry["error"] = "too few slots left to re-plan"
            m._note("AIS: too few slots left to re-plan; the mission flies on")
            return
        _, ps = self._waypoints()
        t0 = time.perf_counter()
        try:
            rp, exp, old_seq, joined, schedule = _remainder(self, live, ps, k)
        except (UavplanError, ValueError) as exc:
            entry["error"] = f"re-plan failed: {exc}"
            m._note(f"AIS: re-plan failed ({exc}); the mission flies on")
            return
        timing = timing_of(m.scenario, m.params, m.options, m.air, joined, schedule)
        whole = whole_on_the_ground(self, live, rp, entry) if upload else None
        if whole is not None:              # still on the ground, time to spare: the whole service, transit and all
            joined, schedule, timing, rp, exp = whole
            k = entry["from_slot"] = 0
            old_seq = int(exp.waypoint_seqs[0])
        short = battery_short(m, timing[1], entry)
        entry.update(replan_s=round(time.perf_counter() - t0, 3), guarantee_bps_hz=round(rp.guarantee_bps_hz, 4),
                     old_guarantee_live_bps_hz=round(rp.old_guarantee_bps_hz, 4), from_seq=old_seq,
                     items=len(joined.items), export_warnings=list(exp.warnings))
        head = _said(entry, rp, whole=whole is not None)
        if short:
            entry["error"] = short
            m._note(f"AIS: {head}; NOT uploaded: {short}; the mission flies on")
            return
        if not upload:
            m._note(f"AIS: advice: {head}; fly --replan uploads it")
            return
        m._note(f"AIS: {head}; uploading " + ("while the vehicle flies AUTO" if m.vehicle.armed else "on the ground"))
        if not upload_joined(self, joined, entry):
            return
        old_lead_s = m.lead_s
        m._adopt(joined, schedule, live_model, timing)
        if m.t_launch_s is not None:           # the service start kept: a new transit moves the launch
            m.t_launch_s += old_lead_s - m.lead_s
        self.plans.append((k, rp.waypoints_m.copy(), rp.guarantee_bps_hz))
        self.waypoints_m = np.vstack([ps[:k], rp.waypoints_m])
        self.plan_model, self.plan_scenario = live_model, live
        self.guarantee_bps_hz = rp.guarantee_bps_hz
        self._departed = False
        self.joined = (joined, schedule, rp)

    def status(self) -> str:
        """For fly's status line: where the ship is against the plan's forecast (its last report)."""
        row = self.track[-1] if self.track else None
        if row is None:
            return "  ship: no AIS report yet"
        age = self.monitor.utc_now_s() - row["utc"]
        if row.get("deviation_m") is None:
            return f"  ship: last report {age:.0f} s ago"
        return f"  ship {row['deviation_m']:.0f} m off the forecast ({age:.0f} s ago)"

    def report(self) -> dict:
        return {"source": self.source.url, "mmsi": self.settings.mmsi, "replan": self.settings.replan,
                "reports": len(self.ships.reports.get(self.settings.mmsi, [])), "lines": self.ships.lines,
                "dropped": len(self.ships.dropped), "guarantee_bps_hz": self.guarantee_bps_hz,
                "guarantee_source": self.guarantee_note or "result.json", "warm_up_s": self.warm_up_s}


def warm_up(ship: "LiveShip") -> float | None:
    """The envelope and one re-plan of the plan itself (from its first timed waypoint, its export too), made
    and thrown away before the flight is followed: the first re-plan in flight then costs what the later ones
    do — not the envelope's probe flights of a cold cache, nor the solver's and the exporter's first calls.  The
    wall seconds it took (fly.json ``ais.warm_up_s``); None when it could not be made (the first re-plan then
    pays)."""
    m = ship.monitor
    t0 = time.perf_counter()
    try:
        if ship.envelope is None:
            ship.envelope = flight_envelope(ship.plan_scenario, m.params)
        if len(m.timed) == ship.plan_model.slots + 1 and ship.plan_model.slots > 2:
            _, ps = ship._waypoints()
            live = ship.plan_scenario   # the plan's own ship, on a clock (a live scenario's is UTC)
            if live.start_unix_s is None:
                live = live.replace(**{"time.start_utc": "2026-01-01T00:00:00Z"})
            rp = replan_remainder(ship.plan_scenario, live, m.params, ps, 1,
                                  ship.plan_scenario.uav.energy_budget_j, envelope=ship.envelope,
                                  old_model=ship.plan_model)
            make_export(read_result(rp.doc), flavour=m.mission.flavour, speed_policy="clamp", params=m.params,
                        launch_heading_deg=m.options.launch_heading_deg)
    except (UavplanError, ValueError):
        return None
    ship.warm_up_s = round(time.perf_counter() - t0, 3)
    return ship.warm_up_s


def _remainder(ship: "LiveShip", live, ps: np.ndarray, k: int):
    """The service from timed waypoint ``k`` planned again for the live ship, exported and joined to the mission on
    the vehicle: (re-plan, export, the seq it starts from, the joined mission, its schedule)."""
    m = ship.monitor
    if ship.envelope is None:
        ship.envelope = flight_envelope(ship.plan_scenario, m.params)
    rp = replan_remainder(ship.plan_scenario, live, m.params, ps, k, ship._energy_left_j(k), envelope=ship.envelope,
                          old_model=ship.plan_model)
    exp = _export_as_flown(m, read_result(rp.doc))
    old_seq = m.timed[k]
    joined, schedule = join_remainder(m.mission, m.schedule, old_seq, exp, k * ship.plan_model.slot_s)
    return rp, exp, old_seq, joined, schedule


def _export_as_flown(m, result):
    """A re-plan exported as the mission on the vehicle is: its autopilot, its altitude frame, its launch heading."""
    alt_mode = "amsl" if all(it.frame == 0 for it in m.mission.items if it.command == 16) else "relative"
    return make_export(result, flavour=m.mission.flavour, altitude_mode=alt_mode, speed_policy="clamp",
                       params=m.params, launch_heading_deg=m.options.launch_heading_deg)


def _said(entry: dict, rp, *, whole: bool) -> str:
    """What a re-plan is said as: where it starts, how long it took, what it and the old plan guarantee."""
    took = f"in {entry['replan_s'] * 1000:.0f} ms: guarantee {rp.guarantee_bps_hz:.2f} bit/s/Hz"
    if whole:
        return (f"re-plan of the whole service on the ground {took} (from timed waypoint 1 "
                f"{entry['remainder_bps_hz']:.2f}, the old plan now {rp.old_guarantee_bps_hz:.2f}); the launch moved "
                f"{entry['launch_moved_s']:+.1f} s")
    return (f"re-plan from timed waypoint {entry['from_slot']} (seq {entry['from_seq']}) {took} (the rest of the old "
            f"plan now {rp.old_guarantee_bps_hz:.2f})")


WHOLE_MARGIN_S = 60.0
"""Vehicle seconds a whole re-plan on the ground must leave before its (new) launch: the upload, its read-back and
the arming."""


@dataclass
class _Whole:
    """A whole service planned again, in a re-plan's terms (:class:`uavplan.optimise.replan.Replan`'s fields read)."""

    guarantee_bps_hz: float
    old_guarantee_bps_hz: float
    waypoints_m: np.ndarray


def whole_on_the_ground(ship: "LiveShip", live, remainder, entry: dict):
    """On the ground before the launch, the whole service planned again for the live ship — its first waypoint and
    the transit to it too, the service start kept (a relief still takes over as planned), the launch moved by the new
    transit — when that leaves :data:`WHOLE_MARGIN_S` before the launch, the battery holds it with its reserve, and
    its guarantee beats the re-plan from the second timed waypoint (``remainder``, a
    :class:`uavplan.optimise.replan.Replan`): (mission, schedule, timing, re-plan, export), else None (``entry`` says
    why)."""
    m = ship.monitor
    if m.vehicle.armed or m.t_launch_s is None:
        return None
    remainder_bps_hz = remainder.guarantee_bps_hz
    entry["remainder_bps_hz"] = round(remainder_bps_hz, 4)
    try:
        result = read_result(plan_scenario(live, params=m.params).doc)
        exp = _export_as_flown(m, result)
    except (UavplanError, ValueError) as exc:
        entry["whole"] = f"not planned: {exc}"
        return None
    timing = timing_of(m.scenario, m.params, m.options, m.air, exp.mission, exp.schedule)
    tm, watch = timing
    launch_s = m.t_launch_s + m.lead_s - tm.lead_s
    guarantee = float(result.min_rate_bps_hz)
    entry.update(whole_bps_hz=round(guarantee, 4), launch_moved_s=round(m.lead_s - tm.lead_s, 3))   # + later
    if launch_s < m._now_precise() + WHOLE_MARGIN_S:
        entry["whole"] = f"not used: its launch would be {m._now_precise() + WHOLE_MARGIN_S - launch_s:.0f} s too soon"
    elif float(watch.plan_mah[-1]) > watch.capacity_mah - watch.reserve_mah:
        entry["whole"] = (f"not used: it draws {float(watch.plan_mah[-1]):.0f} mAh, over the "
                          f"{watch.capacity_mah - watch.reserve_mah:.0f} mAh above the reserve")
    elif guarantee <= remainder_bps_hz + 1e-3:
        entry["whole"] = "not used: no better than the re-plan from the second timed waypoint"
    else:
        entry["whole"] = "used"
        rp = _Whole(guarantee, remainder.old_guarantee_bps_hz, np.asarray(result.waypoints_m, dtype=float))
        return exp.mission, exp.schedule, timing, rp, exp
    return None


def battery_short(m, watch, entry: dict) -> str:
    """Why the battery cannot fly the joined mission home with its reserve ("" when it can, or before the
    vehicle reports its charge): the charge drawn since arming plus what the rest of the new mission draws from
    here, at the draw measured against the plan so far."""
    used = m.battery.summary.get("consumed_mah")
    if used is None or m.t_arm_s is None:
        return ""
    t = m._now_precise() - m.t_arm_s
    ratio = m.battery.watch.drain_ratio_at(t, against_plan=True)
    rest = (float(watch.plan_mah[-1]) - watch.planned_at(t)) * ratio
    margin = watch.capacity_mah - watch.reserve_mah - used - rest
    entry["battery_margin_mah"] = round(margin, 1)
    if margin >= 0.0:
        return ""
    return (f"battery: {used:.0f} mAh drawn and {rest:.0f} mAh for the rest of the re-planned flight leave "
            f"{-margin:.0f} mAh less than the {watch.reserve_mah:.0f} mAh reserve")


def upload_joined(ship: "LiveShip", joined, entry: dict) -> bool:
    """The joined mission onto the vehicle flying AUTO, verified by read-back; what the vehicle said meanwhile read
    on the old mission's terms; True when it is on the vehicle (``entry`` records how it went)."""
    m = ship.monitor
    t0 = time.perf_counter()
    try:
        report = upload_and_verify(joined, m.link, settings=ship.transfer, wait_s=5.0,
                                   target_system=m.target.system, target_component=m.target.component)
    except (UploadError, InfeasibleError) as exc:
        entry["error"] = f"upload failed: {exc}"
        entry["restored"] = restore_mission(m, m.mission, ship.transfer)
        m._note(f"AIS: the re-planned mission was NOT uploaded ({exc}); " + (
            "the old mission keeps flying (read back equal)" if entry["restored"] else
            "the vehicle's mission could not be read back equal to the old one either: its items after "
            f"seq {entry.get('from_seq')} may be a mix of old and new — check it in a ground station"))
        return False
    upload_s = time.perf_counter() - t0
    while m.link.backlog:            # what the vehicle said meanwhile, read on the old mission's terms
        m._receive(0.0)
    t_on = m.mission_time_s(m._now_precise())
    if t_on is not None:
        ship._busy_vehicle_s = max(t_on - entry["detected_t_s"], 0.0)
    entry.update(uploaded=True, verified=bool(report.get("verified")), upload_s=round(upload_s, 3),
                 on_vehicle_t_s=None if t_on is None else round(t_on, 3), on_vehicle_utc=round(m.utc_now_s(), 3))
    if not entry["verified"]:
        entry["error"] = "the read-back differs"
        m._note("AIS: the vehicle's read-back of the re-planned mission differs; the old plan's clock stays")
        return False
    then = "the vehicle flies on in AUTO" if m.vehicle.armed else "the vehicle arms with it at the launch"
    m._note(f"AIS: the re-planned mission is on the vehicle ({report['items']} items, verified by read-back, "
            f"{entry['upload_s']:.2f} s); {then}")
    return True


def restore_mission(m, old, transfer) -> bool:
    """After a failed upload: is the old mission on the vehicle? (an upload that failed half-way has truncated it
    and replaced some items, as ArduPilot stores them as they arrive) — read back, and uploaded again if not."""
    try:
        back = download_mission(m.link, m.target, settings=transfer)
        if not compare_missions(old.wire_items(), back, skip_first=old.flavour == "ardupilot"):
            return True
        upload_and_verify(old, m.link, settings=transfer, wait_s=5.0, target_system=m.target.system,
                          target_component=m.target.component)
        return True
    except (UploadError, InfeasibleError):
        return False
